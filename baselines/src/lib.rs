//! # robrl-baselines
//!
//! The paper's model-free baselines, run by `robrl experiment --agent drqn,rppo` beside the
//! Bayesian agents: a deep recurrent Q-network ([`drqn`]) and recurrent PPO ([`rppo`]). Both
//! are [`robrl_actors::agent::Agent`]s, see exactly what the Bayesian agent sees (the domain's
//! observation features and the previous action, never the hidden state, [`encoding`]), get the
//! same discount and 20-step episodes, and learn at each episode's end from the whole episode.
//!
//! Guarantees:
//! - **A run is a pure function of its seed.** Every draw (network initialisation, replay
//!   batches, exploration, policy sampling) comes from a generator seeded by robrl's
//!   `(run seed, episode, step, purpose)` scheme ([`robrl_actors::seed`]); candle's own
//!   generator is never used ([`net::seed_params`] overwrites every parameter). The networks
//!   run on candle's CPU backend, whose kernels for these small tensors are sequential
//!   (matrix products partition their output, never a sum), so a rerun is bitwise identical.
//! - The networks, their gradients and the optimiser are candle-nn's (`GRU`, `Linear`,
//!   `AdamW`); this crate only wires them. Hyper-parameters and their sources:
//!   `docs/baselines.md`.
//! - A failed tensor operation is a typed [`BaselineError`] in the fallible cores; the
//!   [`robrl_actors::agent::Agent`] methods, which cannot fail, panic with it (it would be a
//!   shape bug in this crate, never bad input).

pub mod batch;
pub mod drqn;
pub mod encoding;
pub mod net;
pub mod rppo;

/// Why a baseline's network computation failed (a shape or dtype bug, never bad input).
#[derive(Debug, thiserror::Error)]
pub enum BaselineError {
    /// A tensor operation failed.
    #[error("network computation failed: {0}")]
    Tensor(#[from] candle_core::Error),
}

pub use drqn::{DrqnAgent, DrqnSettings};
pub use rppo::{RppoAgent, RppoSettings};
