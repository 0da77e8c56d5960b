//! The belief's layout rule, in one place: how the learner's [`Belief`] is laid out as a weight
//! arena ([`crate::wire::arena`]) and how the planner reads it back in place.
//!
//! The rule: a set of networks is [`NET_ROLES`] — the transition network, then the
//! observation network ([`NETS_PER_SET`] networks); particles sharing their networks
//! (copy-on-write in the learner) share one set, listed once in first-use order.
//!
//! Guarantees:
//! - [`BeliefLayout::of`] borrows the belief's weights (no copy before the arena): when its
//!   sets live in a shared slot ([`crate::transport::shared_sets`]) the arena names the slot and
//!   its generation and carries only the particle table; otherwise the transport lays the sets
//!   out straight into the outgoing sample.
//! - [`RunNets::read`] validates a received arena once (structure, then this run's network
//!   shapes and state length, then for slot sets that the slot is mapped, large enough and
//!   still of the generation the arena names) with a typed [`BeliefArenaError`]; the
//!   [`ArenaBelief`] it returns then never indexes out of bounds and never meets a network of
//!   another shape. [`ArenaBelief::still_current`] tells after planning whether the slot was
//!   written meanwhile (the plan is then thrown away).

use robrl_actors::learner::mlp::{MlpRef, MlpShape};
use robrl_actors::learner::prior::{PriorEnsemble, PriorHeader};
use robrl_actors::learner::{Belief, BeliefView, NetsRef};
use robrl_domains::FeatureVec;

use crate::transport::BeliefSample;
use crate::transport::shared_sets::{SlotError, SlotMaps, SlotReader};
use crate::wire::{ArenaError, ArenaInput, ArenaSets, ArenaShape, ArenaView, SlotSets};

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
    /// The shared slot the arena names cannot be mapped.
    #[error(transparent)]
    Slot(#[from] SlotError),
    /// The shared slot no longer holds the sets the arena names (the learner wrote it since).
    #[error("belief slot {slot} is at generation {found}, the belief was completed in {expected}")]
    Stale {
        /// The slot.
        slot: u32,
        /// The slot's generation now.
        found: u64,
        /// The arena's.
        expected: u64,
    },
}

/// A belief laid out for the arena, borrowing the belief's weights (or naming their slot).
#[derive(Debug)]
pub struct BeliefLayout<'a> {
    sets: LaidSets<'a>,
    particle_sets: Vec<u32>,
    particle_members: Vec<u16>,
    state_len: usize,
    states: Vec<u16>,
}

#[derive(Debug)]
enum LaidSets<'a> {
    Inline(Vec<&'a [f32]>),
    Slot {
        at: SlotSets,
        sets: usize,
        net_params: [usize; NETS_PER_SET],
    },
}

impl<'a> BeliefLayout<'a> {
    /// The layout of `belief`: each particle's set and state, and its distinct sets' networks
    /// in [`NET_ROLES`] order, or the shared slot they lie in.
    pub fn of(belief: &'a Belief) -> Self {
        let particles = belief.particles();
        let state_len = particles.first().map_or(0, |p| p.features.len());
        // The belief's store holds its sets once each, in first-use order: the arena's order.
        let store = belief.sets();
        let sets = match store.shared() {
            Some(shared) => {
                let layout = store.layout();
                LaidSets::Slot {
                    at: SlotSets {
                        slot: shared.slot,
                        generation: shared.generation,
                    },
                    sets: store.len(),
                    net_params: [
                        layout.transition().num_params(),
                        layout.observation().num_params(),
                    ],
                }
            }
            None => LaidSets::Inline(
                (0..store.len() as u32)
                    .flat_map(|set| {
                        let set = store.nets(set);
                        NET_ROLES.map(|role| role.params(set))
                    })
                    .collect(),
            ),
        };
        let particle_sets = particles.iter().map(|p| p.set).collect();
        let particle_members = particles.iter().map(|p| p.member).collect();
        let mut states = Vec::with_capacity(particles.len() * state_len);
        for particle in particles {
            states.extend_from_slice(particle.features.as_slice());
        }
        Self {
            sets,
            particle_sets,
            particle_members,
            state_len,
            states,
        }
    }

    /// `true` when the sets stay in their shared slot (the arena carries the table only).
    pub fn in_slot(&self) -> bool {
        matches!(self.sets, LaidSets::Slot { .. })
    }

    /// What the transport lays out for step `(episode, step)` of run `run`.
    pub fn input(&self, run: u64, episode: u32, step: u32) -> ArenaInput<'_> {
        let sets = match &self.sets {
            LaidSets::Inline(nets) => ArenaSets::Inline(nets),
            LaidSets::Slot {
                at,
                sets,
                net_params,
            } => ArenaSets::Slot {
                at: *at,
                sets: *sets,
                net_params,
            },
        };
        ArenaInput {
            run,
            episode,
            step,
            nets_per_set: NETS_PER_SET,
            sets,
            particle_sets: &self.particle_sets,
            particle_members: &self.particle_members,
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
    /// [`crate::wire::arena::read_arena_structure`]; then this run's networks; then, for sets
    /// in a shared slot, the slot in `slots`) and borrows it.
    pub fn read<'a, B: BeliefSample>(
        &'a self,
        sample: &'a B,
        slots: &'a mut SlotMaps,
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
        let (view, slot) = match view.slot() {
            None => (view, None),
            Some(at) => {
                let need = shape.layout()?.sets_len;
                let reader: &'a SlotReader = slots.slot(at.slot, need)?;
                let found = reader.generation();
                if found != at.generation {
                    return Err(BeliefArenaError::Stale {
                        slot: at.slot,
                        found,
                        expected: at.generation,
                    });
                }
                (view.with_slot_sets(reader.floats())?, Some((reader, at)))
            }
        };
        Ok(ArenaBelief {
            view,
            shapes: &self.shapes,
            slot,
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
    /// The shared slot its sets are read from, and the generation they must stay at.
    slot: Option<(&'a SlotReader, SlotSets)>,
}

impl ArenaBelief<'_> {
    /// `Ok` when the sets are inline or their slot still holds the generation it was read at:
    /// a plan made on it was made on the belief the arena names. Else the slot's generation
    /// now.
    pub fn still_current(&self) -> Result<(), BeliefArenaError> {
        match self.slot {
            Some((reader, at)) if reader.generation() != at.generation => {
                Err(BeliefArenaError::Stale {
                    slot: at.slot,
                    found: reader.generation(),
                    expected: at.generation,
                })
            }
            _ => Ok(()),
        }
    }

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
    use crate::transport::shared_sets::SlotMaps;

    fn no_slots() -> SlotMaps {
        SlotMaps::new(crate::wire::RunPrefix::unique("noslots").expect("valid"))
    }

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
        let mut slots = no_slots();
        let view = nets.read(&arena, &mut slots).expect("fits this run");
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
                sets: ArenaSets::Inline(nets),
                particle_sets: &[0],
                particle_members: &[0],
                state_len: states.len(),
                states,
            }
        }
        let both: [&[f32]; 2] = [&transition, &observation];
        let one: [&[f32]; 1] = [&transition];
        let arena = OwnedBelief::lay_out(&input(&both, 2, &states)).expect("lays out");
        assert_eq!(
            nets.read(&arena, &mut no_slots()).map(|_| ()),
            Err(BeliefArenaError::NetParams {
                role: NetRole::Transition,
                found: expected + 1,
                expected,
            })
        );
        let arena = OwnedBelief::lay_out(&input(&one, 1, &states)).expect("lays out");
        assert_eq!(
            nets.read(&arena, &mut no_slots()).map(|_| ()),
            Err(BeliefArenaError::NetsPerSet { found: 1 })
        );
        let mut tampered = OwnedBelief::lay_out(&input(&both, 2, &states)).expect("lays out");
        tampered.header_mut().magic = 0;
        assert!(matches!(
            nets.read(&tampered, &mut no_slots()),
            Err(BeliefArenaError::Arena(_))
        ));
    }

    #[test]
    fn a_belief_in_the_shared_slots_is_read_there_and_a_slot_written_since_is_stale() {
        use crate::transport::shared_sets::{SlotWriter, slot_path};
        let prefix = crate::wire::RunPrefix::unique("slotread").expect("valid");
        let mut core = belief();
        let heap = BeliefLayout::of(core.belief());
        assert!(!heap.in_slot());
        let inline = OwnedBelief::lay_out(&heap.input(9, 0, 0)).expect("lays out");
        let floats = 8 * core.belief().sets().layout().stride();
        let open = |slot| Box::new(SlotWriter::open(&prefix, slot, floats).expect("opens"));
        core.adopt_memory(open(0), open(1))
            .expect("room for P sets");
        let layout = BeliefLayout::of(core.belief());
        assert!(layout.in_slot());
        let arena = OwnedBelief::lay_out(&layout.input(9, 0, 0)).expect("lays out");
        assert!(
            arena.payload().len() * 10 < inline.payload().len(),
            "the table only: {} floats against {}",
            arena.payload().len(),
            inline.payload().len()
        );
        let domain = Otd::with_order([0, 1, 2]);
        let nets = RunNets::of(tiny_prior(), domain.state_schema().len());
        let mut slots = SlotMaps::new(prefix.clone());
        {
            let view = nets.read(&arena, &mut slots).expect("fits this run");
            for (i, p) in core.belief().particles().iter().enumerate() {
                assert_eq!(view.state(i), p.features);
                let (set, own) = (view.nets(view.set_of(i)), core.belief().nets_of(i));
                assert_eq!(set.transition.params(), own.transition.params());
                assert_eq!(set.observation.params(), own.observation.params());
            }
            assert_eq!(view.still_current(), Ok(()));
            // The learner writes slot 0 again (a late planner's worst case).
            let mut writer = SlotWriter::open(&prefix, 0, floats).expect("opens");
            robrl_actors::learner::SetMemory::begin_write(&mut writer);
            assert!(matches!(
                view.still_current(),
                Err(BeliefArenaError::Stale { slot: 0, .. })
            ));
        }
        assert!(matches!(
            nets.read(&arena, &mut slots).map(|_| ()),
            Err(BeliefArenaError::Stale { slot: 0, .. })
        ));
        for slot in 0..2 {
            let _ = std::fs::remove_file(slot_path(&prefix, slot));
        }
    }
}
