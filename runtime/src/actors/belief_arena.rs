//! The belief's layout rule, in one place: how the learner's [`Belief`] is laid out as a weight
//! arena ([`crate::wire::arena`]) and how the planner reads it back in place.
//!
//! The rule: a set of networks is [`NET_ROLES`] — the transition network, then the
//! observation network ([`NETS_PER_SET`] networks); particles sharing their networks
//! (copy-on-write in the learner) share one set, listed once in first-use order.
//!
//! Guarantees:
//! - [`BeliefLayout::of`] borrows the belief's weights (no copy before the arena): the
//!   transport lays them out straight into the outgoing sample.
//! - [`RunNets::read`] validates a received arena once (structure, then this run's network
//!   shapes and state length) with a typed [`BeliefArenaError`]; the [`ArenaBelief`] it
//!   returns then never indexes out of bounds and never meets a network of another shape.

use robrl_actors::learner::mlp::{MlpRef, MlpShape};
use robrl_actors::learner::prior::{PriorEnsemble, PriorHeader};
use robrl_actors::learner::{Belief, BeliefView, NetsRef};
use robrl_domains::FeatureVec;

use crate::transport::BeliefSample;
use crate::wire::{ArenaError, ArenaInput, ArenaShape, ArenaView};

/// Networks per set.
pub const NETS_PER_SET: usize = 2;

/// What each network of a set is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NetRole {
    /// The transition network (`T_h`).
    Transition,
    /// The observation network (`O_h`).
    Observation,
}

/// Every role, in arena order: net `n` of a set is `NET_ROLES[n]`.
pub const NET_ROLES: [NetRole; NETS_PER_SET] = [NetRole::Transition, NetRole::Observation];

impl NetRole {
    /// Its index within a set.
    pub const fn index(self) -> usize {
        match self {
            NetRole::Transition => 0,
            NetRole::Observation => 1,
        }
    }

    /// Its parameters in `nets`.
    pub fn params(self, nets: NetsRef<'_>) -> &[f32] {
        match self {
            NetRole::Transition => nets.transition.params(),
            NetRole::Observation => nets.observation.params(),
        }
    }

    /// Its shape in a prior's header.
    pub fn shape(self, header: &PriorHeader) -> &MlpShape {
        match self {
            NetRole::Transition => &header.transition_shape,
            NetRole::Observation => &header.observation_shape,
        }
    }
}

impl std::fmt::Display for NetRole {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            NetRole::Transition => "transition",
            NetRole::Observation => "observation",
        })
    }
}

/// A belief arena that cannot be laid out, or is not a belief of this run's networks.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BeliefArenaError {
    /// The arena itself is malformed (or too large to lay out).
    #[error("belief arena")]
    Arena(#[from] ArenaError),
    /// Sets of another number of networks.
    #[error("{found} networks per set, expected {NETS_PER_SET}")]
    NetsPerSet {
        /// Found.
        found: usize,
    },
    /// A network of another size than this run's.
    #[error("the {role} network has {found} parameters, expected {expected}")]
    NetParams {
        /// Which network.
        role: NetRole,
        /// Found.
        found: usize,
        /// This run's.
        expected: usize,
    },
    /// States of another length than this run's.
    #[error("states of {found} features, expected {expected}")]
    StateLen {
        /// Found.
        found: usize,
        /// This run's.
        expected: usize,
    },
}

/// A belief laid out for the arena, borrowing the belief's weights.
#[derive(Debug)]
pub struct BeliefLayout<'a> {
    nets: Vec<&'a [f32]>,
    particle_sets: Vec<u32>,
    state_len: usize,
    states: Vec<u16>,
}

impl<'a> BeliefLayout<'a> {
    /// The layout of `belief`: its distinct sets' networks in [`NET_ROLES`] order, each
    /// particle's set and state.
    pub fn of(belief: &'a Belief) -> Self {
        let particles = belief.particles();
        let state_len = particles.first().map_or(0, |p| p.features.len());
        // The belief's store holds its sets once each, in first-use order: the arena's order.
        let store = belief.sets();
        let nets = (0..store.len() as u32)
            .flat_map(|set| {
                let set = store.nets(set);
                NET_ROLES.map(|role| role.params(set))
            })
            .collect();
        let particle_sets = particles.iter().map(|p| p.set).collect();
        let mut states = Vec::with_capacity(particles.len() * state_len);
        for particle in particles {
            states.extend_from_slice(particle.features.as_slice());
        }
        Self {
            nets,
            particle_sets,
            state_len,
            states,
        }
    }

    /// What the transport lays out for step `(episode, step)` of run `run`.
    pub fn input(&self, run: u64, episode: u32, step: u32) -> ArenaInput<'_> {
        ArenaInput {
            run,
            episode,
            step,
            nets_per_set: NETS_PER_SET,
            nets: &self.nets,
            particle_sets: &self.particle_sets,
            state_len: self.state_len,
            states: &self.states,
        }
    }
}

/// This run's networks and states: what a belief arena must hold to be planned on.
#[derive(Clone, Debug, PartialEq)]
pub struct RunNets {
    shapes: [MlpShape; NETS_PER_SET],
    state_len: usize,
}

impl RunNets {
    /// The networks of `prior` with states of `state_len` features.
    pub fn of(prior: &PriorEnsemble, state_len: usize) -> Self {
        Self {
            shapes: NET_ROLES.map(|role| role.shape(&prior.header).clone()),
            state_len,
        }
    }

    /// Floats of the largest arena of `particles` particles: every particle with its own set.
    pub fn max_floats(&self, particles: usize) -> Result<usize, BeliefArenaError> {
        let params = self.shapes.each_ref().map(MlpShape::num_params);
        Ok(ArenaShape::new(&params, particles, particles, self.state_len)?.floats()?)
    }

    /// Validates `sample` once (its structure, not the digest of a delivered sample, see
    /// [`crate::wire::arena::read_arena_structure`]; then this run's networks) and borrows it.
    pub fn read<'a, B: BeliefSample>(
        &'a self,
        sample: &'a B,
    ) -> Result<ArenaBelief<'a>, BeliefArenaError> {
        let view = sample.view_structure()?;
        let shape = view.shape();
        if shape.nets_per_set != NETS_PER_SET {
            return Err(BeliefArenaError::NetsPerSet {
                found: shape.nets_per_set,
            });
        }
        for role in NET_ROLES {
            let expected = self.shapes[role.index()].num_params();
            let found = shape.net_params[role.index()];
            if found != expected {
                return Err(BeliefArenaError::NetParams {
                    role,
                    found,
                    expected,
                });
            }
        }
        if shape.state_len != self.state_len {
            return Err(BeliefArenaError::StateLen {
                found: shape.state_len,
                expected: self.state_len,
            });
        }
        Ok(ArenaBelief {
            view,
            shapes: &self.shapes,
        })
    }
}

/// Floats of the largest belief arena of a run of `prior` with `particles` particles and
/// states of `state_len` features (what `/dev/shm` must hold per belief sample).
pub fn max_arena_floats(
    prior: &PriorEnsemble,
    particles: usize,
    state_len: usize,
) -> Result<usize, BeliefArenaError> {
    RunNets::of(prior, state_len).max_floats(particles)
}

/// A checked belief arena seen as a [`BeliefView`]: particles and their sets' networks in place.
#[derive(Clone, Copy, Debug)]
pub struct ArenaBelief<'a> {
    view: ArenaView<'a>,
    shapes: &'a [MlpShape; NETS_PER_SET],
}

impl ArenaBelief<'_> {
    /// The network of `role` of set `set`, in place.
    fn net(&self, set: u32, role: NetRole) -> MlpRef<'_> {
        let params = self.view.net(set as usize, role.index()).unwrap_or(&[]);
        // The shapes are a loaded prior's (validated) and `RunNets::read` checked the lengths.
        MlpRef::of_valid(&self.shapes[role.index()], params)
    }
}

impl BeliefView for ArenaBelief<'_> {
    fn particles(&self) -> usize {
        self.view.particles()
    }

    /// Called once per simulation (the root sample): fills the features in place, no allocation.
    fn state(&self, particle: usize) -> FeatureVec {
        let mut features = FeatureVec::zeros(self.view.shape().state_len);
        if let Some(values) = self.view.particle_state(particle) {
            for (i, v) in values.enumerate() {
                features.set(i, v);
            }
        }
        features
    }

    fn set_of(&self, particle: usize) -> u32 {
        self.view.particle_set(particle).unwrap_or(0) as u32
    }

    fn nets(&self, set: u32) -> NetsRef<'_> {
        NetsRef {
            transition: self.net(set, NetRole::Transition),
            observation: self.net(set, NetRole::Observation),
        }
    }
}

#[cfg(test)]
mod tests {
    use robrl_actors::learner::BeliefSettings;
    use robrl_actors::learner::online::LearnerCore;
    use robrl_domains::{FactoredPomdp, Otd};

    use super::*;
    use crate::actors::harness::{OwnedBelief, tiny_prior};

    fn belief() -> LearnerCore<Otd> {
        let settings = BeliefSettings {
            particles: 8,
            ..BeliefSettings::default()
        };
        LearnerCore::new(Otd::with_order([0, 1, 2]), tiny_prior(), settings, 3, 1)
    }

    #[test]
    fn a_laid_out_belief_reads_back_as_the_same_particles_and_networks() {
        let core = belief();
        let layout = BeliefLayout::of(core.belief());
        let arena = OwnedBelief::lay_out(&layout.input(9, 0, 0)).expect("lays out");
        let domain = Otd::with_order([0, 1, 2]);
        let nets = RunNets::of(tiny_prior(), domain.state_schema().len());
        let view = nets.read(&arena).expect("fits this run");
        let particles = core.belief().particles();
        assert_eq!(view.particles(), particles.len());
        for (i, p) in particles.iter().enumerate() {
            assert_eq!(view.state(i), p.features);
            let (set, own) = (view.nets(view.set_of(i)), core.belief().nets_of(i));
            assert_eq!(set.transition.params(), own.transition.params());
            assert_eq!(set.observation.params(), own.observation.params());
        }
    }

    #[test]
    fn an_arena_of_other_networks_is_refused_with_the_role_that_differs() {
        let domain = Otd::with_order([0, 1, 2]);
        let nets = RunNets::of(tiny_prior(), domain.state_schema().len());
        let expected = tiny_prior().header.transition_shape.num_params();
        let transition = vec![0.0; expected + 1];
        let observation = vec![0.0; 3];
        let states = vec![0u16; domain.state_schema().len()];
        fn input<'a>(nets: &'a [&'a [f32]], per_set: usize, states: &'a [u16]) -> ArenaInput<'a> {
            ArenaInput {
                run: 1,
                episode: 0,
                step: 0,
                nets_per_set: per_set,
                nets,
                particle_sets: &[0],
                state_len: states.len(),
                states,
            }
        }
        let both: [&[f32]; 2] = [&transition, &observation];
        let one: [&[f32]; 1] = [&transition];
        let arena = OwnedBelief::lay_out(&input(&both, 2, &states)).expect("lays out");
        assert_eq!(
            nets.read(&arena).map(|_| ()),
            Err(BeliefArenaError::NetParams {
                role: NetRole::Transition,
                found: expected + 1,
                expected,
            })
        );
        let arena = OwnedBelief::lay_out(&input(&one, 1, &states)).expect("lays out");
        assert_eq!(
            nets.read(&arena).map(|_| ()),
            Err(BeliefArenaError::NetsPerSet { found: 1 })
        );
        let mut tampered = OwnedBelief::lay_out(&input(&both, 2, &states)).expect("lays out");
        tampered.header_mut().magic = 0;
        assert!(matches!(
            nets.read(&tampered),
            Err(BeliefArenaError::Arena(_))
        ));
    }
}
