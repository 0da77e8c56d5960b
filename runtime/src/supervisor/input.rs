//! What the supervisor's parts tell each other: the [`Input`]s the monitor hands the process
//! plumbing, a finished episode's [`EpisodeStatus`], a learner's [`Stall`]. Plain data, so
//! `monitor`, `process` and `observe` all import it and none of them imports another for it.

use std::time::Duration;

use crate::wire::Actor;

/// What the rest of the runtime (the [`super::monitor`]) tells the supervisor while it runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Input {
    /// A heartbeat of `actor`'s process `pid`.
    Heartbeat {
        /// Which actor.
        actor: Actor,
        /// Which process.
        pid: u32,
    },
    /// The learner requested the plan of `(episode, step)` (its progress).
    Progress {
        /// The episode.
        episode: u32,
        /// The step within it.
        step: u32,
    },
    /// The learner finished an episode.
    EpisodeDone(EpisodeStatus),
}

/// A finished episode, as reported by the learner.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeStatus {
    /// The episode, from 0.
    pub episode: u64,
    /// Steps taken.
    pub steps: u64,
    /// The discounted return.
    pub ret: f64,
    /// Planner simulations over the episode.
    pub simulations: u64,
    /// Planning steps whose action came after the deadline.
    pub deadline_misses: u32,
    /// The belief's digest after the episode.
    pub belief_digest: u64,
    /// The run is complete with this episode.
    pub last: bool,
}

/// A learner that made no progress within the bound.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stall {
    /// The last `(episode, step)` requested, if any since the supervisor started.
    pub at: Option<(u32, u32)>,
    /// How long nothing moved (since the last progress or the learner's spawn).
    pub silent: Duration,
}
