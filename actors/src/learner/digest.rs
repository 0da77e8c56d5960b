//! The digest of a belief: a 64-bit fingerprint of everything in a [`Belief`] that decides
//! what the learner does next, so two runs (in one process or across processes, with or
//! without crashes and restores) can be compared by one number.
//!
//! What goes in, in particle order (the order decides which particle a seeded draw picks, so
//! it is part of the belief): the particle count, then for each particle its state features
//! (count and values), its `initial` features (count and values), and its networks: for the
//! transition net, then the observation net, the shape (input, hidden, heads, dropout bits)
//! and every parameter's `f32` bit pattern in layout order. Nothing else: not the run id, not
//! a pointer, not whether two particles share one copy of their networks (sharing is an
//! implementation detail: equal weights give an equal digest however they are held).
//!
//! The hash is FNV-1a over 64-bit lanes of little-endian words (64-bit offset basis and
//! prime); a network set shared by several particles is hashed once (keyed by its set index,
//! a speed-up only: the value is that of hashing it again). Guarantees: a pure function of the
//! belief's contents; the same on every platform (no floating-point arithmetic, only bits);
//! independent of where the sets live (which store, which offsets, the padding between nets).

use robrl_domains::FeatureVec;

use super::belief::Belief;
use super::mlp::MlpRef;
use super::model::NetsRef;

const OFFSET_BASIS: u64 = 0xcbf2_9ce4_8422_2325;
const PRIME: u64 = 0x0000_0100_0000_01b3;

/// FNV-1a over 64-bit words.
#[derive(Clone, Copy, Debug)]
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Fnv(OFFSET_BASIS)
    }

    fn word(&mut self, word: u64) {
        self.0 = (self.0 ^ word).wrapping_mul(PRIME);
    }

    fn features(&mut self, features: &FeatureVec) {
        self.word(features.len() as u64);
        for &value in features.as_slice() {
            self.word(u64::from(value));
        }
    }

    fn net(&mut self, net: MlpRef<'_>) {
        let shape = net.shape();
        self.word(shape.input as u64);
        self.word(shape.hidden as u64);
        self.word(shape.heads.len() as u64);
        for &head in &shape.heads {
            self.word(head as u64);
        }
        self.word(u64::from(shape.dropout.to_bits()));
        let params = net.params();
        self.word(params.len() as u64);
        let mut pairs = params.chunks_exact(2);
        for pair in &mut pairs {
            self.word(u64::from(pair[0].to_bits()) | (u64::from(pair[1].to_bits()) << 32));
        }
        for last in pairs.remainder() {
            self.word(u64::from(last.to_bits()));
        }
    }
}

/// The digest of one network set (both nets).
fn nets_digest(nets: NetsRef<'_>) -> u64 {
    let mut h = Fnv::new();
    h.net(nets.transition);
    h.net(nets.observation);
    h.0
}

impl Belief {
    /// The belief's digest (see the module doc for what it covers).
    pub fn digest(&self) -> u64 {
        let store = self.sets();
        let mut sets: Vec<Option<u64>> = vec![None; store.len()];
        let mut h = Fnv::new();
        h.word(self.len() as u64);
        for particle in self.particles() {
            h.features(&particle.features);
            h.features(&particle.initial);
            let set = *sets[particle.set as usize]
                .get_or_insert_with(|| nets_digest(store.nets(particle.set)));
            h.word(set);
        }
        h.0
    }

    /// [`Self::digest`] as 16 lowercase hex digits (what results files carry).
    pub fn digest_hex(&self) -> String {
        format!("{:016x}", self.digest())
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;

    use super::super::belief::Particle;
    use super::super::mlp::{Mlp, MlpShape};
    use super::super::model::ParticleNets;
    use super::super::store::{SetLayout, SetStore};
    use super::*;

    fn nets(seed: u64) -> ParticleNets {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let shape = MlpShape {
            input: 3,
            hidden: 4,
            heads: vec![2, 3],
            dropout: 0.1,
        };
        ParticleNets {
            transition: Mlp::new(shape.clone(), &mut rng).expect("valid shape"),
            observation: Mlp::new(shape, &mut rng).expect("valid shape"),
        }
    }

    fn particle(state: &[u16], set: u32) -> Particle {
        Particle {
            features: FeatureVec::from_slice(state),
            initial: FeatureVec::from_slice(&[0, 0]),
            set,
            member: 0,
        }
    }

    /// A belief of `particles` over copies of `sets`.
    fn belief(particles: Vec<Particle>, sets: &[ParticleNets]) -> Belief {
        let layout = Arc::new(SetLayout::of(&sets[0]).expect("valid"));
        let store =
            SetStore::from_nets(layout, sets.iter().map(ParticleNets::view)).expect("same shapes");
        Belief::from_parts(particles, Arc::new(store)).expect("fits")
    }

    #[test]
    fn sharing_does_not_change_the_digest_but_every_part_of_a_particle_does() {
        let shared = belief(vec![particle(&[1, 2], 0), particle(&[1, 2], 0)], &[nets(1)]);
        let copies = belief(
            vec![particle(&[1, 2], 0), particle(&[1, 2], 1)],
            &[nets(1), nets(1)],
        );
        assert_eq!(shared.digest(), copies.digest());
        assert_eq!(shared.digest_hex().len(), 16);

        let state = belief(
            vec![particle(&[1, 2], 0), particle(&[1, 3], 1)],
            &[nets(1), nets(1)],
        );
        assert_ne!(state.digest(), shared.digest(), "a state feature");

        let mut moved = particle(&[1, 2], 1);
        moved.initial = FeatureVec::from_slice(&[0, 1]);
        let initial = belief(vec![particle(&[1, 2], 0), moved], &[nets(1), nets(1)]);
        assert_ne!(initial.digest(), shared.digest(), "an initial state");

        let mut weight = nets(1);
        let (shape, mut params) = weight.observation.clone().into_parts();
        let last = params.len() - 1;
        params[last] = f32::from_bits(params[last].to_bits() ^ 1);
        weight.observation = Mlp::from_parts(shape, params).expect("same shape");
        let weights = belief(
            vec![particle(&[1, 2], 0), particle(&[1, 2], 1)],
            &[nets(1), weight],
        );
        assert_ne!(
            weights.digest(),
            shared.digest(),
            "one bit of one parameter"
        );

        let order = belief(
            vec![particle(&[1, 3], 0), particle(&[1, 2], 1)],
            &[nets(1), nets(1)],
        );
        assert_ne!(order.digest(), state.digest(), "the particle order");
        let fewer = belief(vec![particle(&[1, 2], 0)], &[nets(1)]);
        assert_ne!(fewer.digest(), shared.digest(), "the particle count");
    }
}
