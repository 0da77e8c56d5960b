//! The supervisor of `robrl up`: starts the actors as processes, restarts a crashed one
//! (one-for-one, with backoff and a restart-intensity limit), escalates beyond the limit, and
//! stops everything in reverse start order on SIGTERM/SIGINT.
//!
//! Supervision decisions are data: [`policy`] is a pure function from events to decisions, with
//! injected time and no processes; [`process`] is the tokio plumbing that spawns, reaps and
//! signals children and executes the decisions; [`monitor`] turns what the actors publish
//! (heartbeats, plan requests, episode summaries) into the supervisor's [`Input`]s and holds the
//! pure rules that judge them (the per-process hang rule and the no-progress rule, fed by
//! [`process`] with every spawn); [`observe`] is what it reports; [`input`] is the plain data
//! they pass each other; [`permanent`] and [`storage`] classify the failures no restart mends
//! (damaged stored data, exit 65; a full or unwritable store, exit 74). As a service:
//! [`status`] folds records and inputs into what `robrl status` shows ([`status_table`] its table), [`notify`] is systemd's
//! protocol and the pure rules of when to ping the watchdog, [`service`] is the observer that
//! drives both, [`control`] the Unix socket that serves the status and takes `robrl stop`, and
//! [`wiring`] sets them up for [`crate::up`].
//!
//! [`crate::up`] wires it as (sketch):
//! ```ignore
//! let (inputs_tx, inputs_rx) = tokio::sync::mpsc::unbounded_channel();
//! let monitor = spawn_monitor(prefix, inputs_tx, quit);
//! let supervisor = Supervisor::from_config(&config, ActorCommand::current_exe(&resolved)?)
//!     .with_hook(cleanup);                                // iceoryx2 dead-node cleanup
//! let outcome = supervisor.run(inputs_rx, stop_signals()?).await;
//! ```

pub mod control;
pub mod events;
pub mod input;
pub mod monitor;
pub mod notify;
pub mod observe;
pub mod orphans;
pub mod permanent;
pub mod policy;
pub mod process;
pub mod service;
pub mod status;
pub mod status_table;
pub mod stderr;
pub mod storage;
pub mod wiring;

pub use input::{EpisodeStatus, Input, Stall};
pub use monitor::{HeartbeatWatch, ProgressWatch, overdue, spawn_monitor};
pub use observe::{Console, Observer, Record, status_line};
pub use policy::{Decision, Event, Exit, Outcome, Policy, Reason};
pub use process::{
    ActorCommand, BeforeRespawn, CommandBuilder, Ending, HookError, NoCleanup, StopSignal,
    Supervisor, stop_signal, stop_signals,
};
