//! The supervisor of `robrl up`: starts the actors as processes, restarts a crashed one
//! (one-for-one, with backoff and a restart-intensity limit), escalates beyond the limit, and
//! stops everything in reverse start order on SIGTERM/SIGINT.
//!
//! Supervision decisions are data: [`policy`] is a pure function from events to decisions, with
//! injected time and no processes; [`process`] is the tokio plumbing that spawns, reaps and
//! signals children and executes the decisions; [`observe`] is what it reports.
//!
//! The lead wires it as (sketch):
//! ```ignore
//! let config = Config::load(path, &overrides)?;
//! std::fs::write(&resolved, config.to_toml()?)?;       // actors read the same config
//! let supervisor = Supervisor::from_config(&config, ActorCommand::current_exe(&resolved)?)
//!     .with_hook(|actor| cleanup_dead_nodes(actor));    // iceoryx2 dead-node cleanup
//! let outcome = supervisor.run(inputs_rx, stop_signals()?).await;
//! std::process::exit(outcome.exit_code().into());
//! ```

pub mod observe;
pub mod policy;
pub mod process;

pub use observe::{Console, EpisodeStatus, Observer, Record, status_line};
pub use policy::{Decision, Event, Exit, Outcome, Policy, Reason};
pub use process::{
    ActorCommand, BeforeRespawn, CommandBuilder, HookError, Input, NoCleanup, Supervisor,
    stop_signals,
};
