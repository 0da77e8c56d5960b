//! `robrl experiment`: learning curves of agents on the simulated domains.
//!
//! The experiment runs the same actor cores as the on-robot runtime, in one process. It writes
//! `results.json` (one per agent), prints a per-episode table and draws `learning-curve.png`.
//!
//! Guarantees: a run is a pure function of its seed and budget (see [`run`]); every failure is
//! a typed error ([`UsageError`] for bad arguments, [`ExperimentError`] while running,
//! [`OutputError`] while writing) that keeps its source.

pub mod output;
pub mod run;
pub mod spec;

pub use output::OutputError;
pub use run::{ExperimentError, Progress, Silent, run_experiment};
pub use spec::{AgentKind, ExperimentSpec, UsageError};
