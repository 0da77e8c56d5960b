//! How the learner's belief is laid out as a weight arena ([`crate::wire::arena`]) and read
//! back by the planner: one set of networks is [`NET_ROLES`], the transition network then the
//! observation network.

use robrl_actors::learner::prior::PriorEnsemble;

use crate::wire::{ArenaError, ArenaShape};

/// The networks of one set, in arena order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NetRole {
    /// The transition network.
    Transition = 0,
    /// The observation network.
    Observation = 1,
}

/// Every role, in arena order: net `n` of a set is `NET_ROLES[n]`.
pub const NET_ROLES: [NetRole; NETS_PER_SET] = [NetRole::Transition, NetRole::Observation];

/// Networks per set.
pub const NETS_PER_SET: usize = 2;

/// A belief arena that cannot be laid out or read as a belief of this run.
#[derive(Debug, thiserror::Error)]
pub enum BeliefArenaError {
    /// The arena itself is malformed or too large.
    #[error("belief arena")]
    Arena(#[from] ArenaError),
}

/// Floats of the largest belief arena of a run: every particle with its own networks.
pub fn max_arena_floats(
    prior: &PriorEnsemble,
    particles: usize,
    state_len: usize,
) -> Result<usize, BeliefArenaError> {
    let params = [
        prior.header.transition_shape.num_params(),
        prior.header.observation_shape.num_params(),
    ];
    Ok(ArenaShape::new(&params, particles, particles, state_len)?.floats()?)
}
