//! `robrl experiment`: learning curves of agents on the simulated domains.
//!
//! The experiment runs the same actor cores as the on-robot runtime, in one process. It writes
//! `results.json` (one per agent), prints a per-episode table and draws `learning-curve.png`.

pub mod output;
pub mod run;
pub mod spec;

pub use run::{Progress, Silent, run_experiment};
pub use spec::{AgentKind, ExperimentSpec, UsageError};
