//! What the supervisor reports: a [`Record`] for everything it does, in the order it does it,
//! and one status line per finished episode.
//!
//! The process plumbing hands every record to an [`Observer`]; [`Console`] (the default) prints
//! episode status lines on stdout and logs the rest through `tracing`; tests collect records and
//! assert on their order.

use std::collections::BTreeMap;
use std::time::Duration;

pub use super::input::{EpisodeStatus, Stall};
use super::policy::{Exit, Outcome, Reason};
use crate::params::Episodes;
use crate::wire::Actor;

/// One thing the supervisor did or saw.
#[derive(Clone, Debug, PartialEq)]
pub enum Record {
    /// Spawned `actor` as process `pid`.
    Spawned {
        /// Which.
        actor: Actor,
        /// Its process id.
        pid: Option<u32>,
    },
    /// `actor`'s process `pid` sent its first heartbeat `after` its spawn: it is up
    /// (subscribed and publishing).
    Ready {
        /// Which.
        actor: Actor,
        /// Its process id.
        pid: u32,
        /// Spawn to first heartbeat.
        after: Duration,
    },
    /// Could not spawn `actor`.
    SpawnFailed {
        /// Which.
        actor: Actor,
        /// Why.
        error: String,
    },
    /// `actor`'s process ended.
    Exited {
        /// Which.
        actor: Actor,
        /// How.
        exit: Exit,
        /// The last error line it wrote (`robrl: error: ...`, without the prefix), if any.
        error: Option<String>,
    },
    /// The heartbeat of `actor`'s process `pid` is overdue.
    HeartbeatMissed {
        /// Which.
        actor: Actor,
        /// Its process.
        pid: u32,
    },
    /// `actor` (the learner) made no progress within the bound.
    NoProgress {
        /// Which.
        actor: Actor,
        /// Where it stood and for how long.
        stall: Stall,
    },
    /// `actor` will be spawned again after `after`.
    RestartScheduled {
        /// Which.
        actor: Actor,
        /// The backoff.
        after: Duration,
    },
    /// The before-respawn hook ran for `actor`.
    BeforeRespawn {
        /// Which.
        actor: Actor,
    },
    /// The before-respawn hook failed for `actor` (it is respawned anyway).
    HookFailed {
        /// Which.
        actor: Actor,
        /// Why.
        error: String,
    },
    /// Stopping began; the live actors will be stopped in `order`.
    Stopping {
        /// Stopping order.
        order: Vec<Actor>,
    },
    /// Sent SIGTERM to `actor`.
    Terminating {
        /// Which.
        actor: Actor,
    },
    /// Sent SIGKILL to `actor`.
    Killing {
        /// Which.
        actor: Actor,
    },
    /// Gave up.
    Escalated {
        /// Why.
        reason: Reason,
    },
    /// An episode finished.
    EpisodeDone {
        /// The learner's report.
        status: EpisodeStatus,
        /// Restarts scheduled so far in the run.
        restarts: u32,
    },
    /// Every actor is gone.
    Finished {
        /// How the run ended.
        outcome: Outcome,
    },
}

/// Receives every record, `at` the time since the supervisor started.
pub trait Observer: Send {
    /// One record.
    fn record(&mut self, at: Duration, record: &Record);

    /// One input of the monitor, `at` the time it reached the supervisor's loop (before the
    /// supervisor acts on it). Most observers need only the records.
    fn input(&mut self, at: Duration, input: &super::input::Input) {
        let _ = (at, input);
    }
}

/// The status line of a finished episode.
pub fn status_line(status: &EpisodeStatus, episodes: Episodes, restarts: u32) -> String {
    let of = match episodes {
        Episodes::Count(n) => format!("/{n}"),
        Episodes::Unbounded => " (unbounded run)".to_owned(),
    };
    format!(
        "episode {}{of}: return {:.2}, {} steps, {} planner simulations, {} deadline miss(es), {restarts} restart(s)",
        status.episode + 1,
        status.ret,
        status.steps,
        status.simulations,
        status.deadline_misses
    )
}

/// Episode status lines on stdout, everything else through `tracing`.
///
/// Levels: what goes as planned (spawns, a clean exit, the stop sequence) is INFO; every exit
/// that is not is one WARN line with its cause (the signal's name or the exit status, and the
/// actor's last error line) and what follows from it: `restarting` (with the backoff) or
/// `exited, not restarted` (an escalation, logged next at ERROR, stops the run).
#[derive(Clone, Debug)]
pub struct Console {
    /// Episodes of the run (the denominator of status lines).
    pub episodes: Episodes,
    /// The pid of each actor's last spawned process.
    pids: BTreeMap<Actor, u32>,
    /// The run is being stopped (exits are expected).
    stopping: bool,
    /// An unexpected exit, logged with the decision the next record brings.
    unexplained: Option<Unexplained>,
}

/// An unexpected exit waiting for its decision.
#[derive(Clone, Debug)]
struct Unexplained {
    actor: Actor,
    pid: u32,
    cause: String,
    error: Option<String>,
}

impl Console {
    /// A console for a run of `episodes` episodes.
    pub fn new(episodes: Episodes) -> Self {
        Self {
            episodes,
            pids: BTreeMap::new(),
            stopping: false,
            unexplained: None,
        }
    }

    /// Logs the unexpected exit waiting for its decision: `record`, the one that follows it.
    /// Returns whether `record` was that decision (a restart) and is logged with it.
    fn explain(&mut self, t: f64, record: &Record) -> bool {
        let Some(exit) = self.unexplained.take() else {
            return false;
        };
        let Unexplained {
            actor, pid, cause, ..
        } = &exit;
        let error = exit.error.as_deref().unwrap_or("");
        match record {
            Record::RestartScheduled { actor: next, after } if next == actor => {
                tracing::warn!(t, %actor, pid, after = ?after, cause, error, "restarting");
                true
            }
            _ => {
                tracing::warn!(t, %actor, pid, cause, error, "exited, not restarted");
                false
            }
        }
    }

    fn exited(&mut self, t: f64, actor: Actor, exit: Exit, error: Option<&str>) {
        let pid = self.pids.get(&actor).copied().unwrap_or(0);
        let cause = cause(exit);
        let planned = if self.stopping {
            matches!(
                exit,
                Exit::Code(0) | Exit::Code(STOPPED_EXIT) | Exit::Signal(SIGTERM | SIGKILL)
            )
        } else {
            exit == Exit::Code(0)
        };
        if planned {
            tracing::info!(t, %actor, pid, cause, "exited");
        } else if self.stopping {
            let error = error.unwrap_or("");
            tracing::warn!(t, %actor, pid, cause, error, "exited while the run stops");
        } else {
            self.unexplained = Some(Unexplained {
                actor,
                pid,
                cause,
                error: error.map(str::to_owned),
            });
        }
    }
}

/// The exit status of an actor stopped by SIGTERM (`main`'s: 128 + 15).
const STOPPED_EXIT: i32 = 143;
/// SIGTERM's number.
const SIGTERM: i32 = nix::sys::signal::Signal::SIGTERM as i32;
/// SIGKILL's number.
const SIGKILL: i32 = nix::sys::signal::Signal::SIGKILL as i32;

/// The name of signal `number` on Linux (`SIGKILL`), if it has one.
pub fn signal_name(number: i32) -> Option<&'static str> {
    nix::sys::signal::Signal::try_from(number)
        .ok()
        .map(nix::sys::signal::Signal::as_str)
}

/// Why a process ended, in words: `killed by SIGKILL`, `exit status 65 (damaged stored data)`.
pub fn cause(exit: Exit) -> String {
    use super::permanent::PERMANENT_EXIT;
    use super::storage::STORAGE_EXIT;
    match exit {
        Exit::Signal(number) => match signal_name(number) {
            Some(name) => format!("killed by {name}"),
            None => format!("killed by signal {number}"),
        },
        Exit::Code(PERMANENT_EXIT) => format!("{exit} (damaged stored data)"),
        Exit::Code(STORAGE_EXIT) => format!("{exit} (a full or unwritable store)"),
        Exit::Code(STOPPED_EXIT) => format!("{exit} (stopped by SIGTERM)"),
        Exit::Code(_) | Exit::SpawnFailed | Exit::Lost => exit.to_string(),
    }
}

impl Observer for Console {
    fn record(&mut self, at: Duration, record: &Record) {
        let t = at.as_secs_f64();
        if self.explain(t, record) {
            return;
        }
        match record {
            Record::EpisodeDone { status, restarts } => {
                use std::io::Write;
                let line = status_line(status, self.episodes, *restarts);
                // A closed stdout must not stop the run.
                let _ = writeln!(std::io::stdout().lock(), "{line}");
            }
            Record::Spawned { actor, pid } => {
                if let Some(pid) = pid {
                    self.pids.insert(*actor, *pid);
                }
                tracing::info!(t, %actor, pid = pid.unwrap_or(0), "spawned");
            }
            Record::Ready { actor, pid, after } => {
                tracing::info!(t, %actor, pid, after_ms = after.as_millis() as u64, "up");
            }
            Record::SpawnFailed { actor, error } => {
                tracing::warn!(t, %actor, %error, "spawn failed");
            }
            Record::Exited { actor, exit, error } => {
                self.exited(t, *actor, *exit, error.as_deref());
            }
            Record::HeartbeatMissed { actor, pid } => {
                tracing::warn!(t, %actor, pid, "heartbeat missed: killing it");
            }
            Record::NoProgress { actor, stall } => {
                let at = stall.at.map_or_else(
                    || "none".to_owned(),
                    |(e, s)| format!("episode {e} step {s}"),
                );
                tracing::warn!(
                    t,
                    %actor,
                    last_request = %at,
                    silent_ms = stall.silent.as_millis() as u64,
                    "no progress within the bound while every heartbeat is fine: restarting it"
                );
            }
            Record::RestartScheduled { actor, after } => {
                // Not after an unexpected exit (that line is the exit's): a spawn that failed.
                tracing::warn!(t, %actor, after = ?after, "restarting");
            }
            Record::BeforeRespawn { actor } => tracing::debug!(t, %actor, "before respawn"),
            Record::HookFailed { actor, error } => {
                tracing::warn!(t, %actor, %error, "before-respawn hook failed");
            }
            Record::Stopping { order } => {
                self.stopping = true;
                let order: Vec<&str> = order.iter().map(|a| a.name()).collect();
                tracing::info!(t, order = order.join(","), "stopping");
            }
            Record::Terminating { actor } => tracing::info!(t, %actor, "SIGTERM"),
            Record::Killing { actor } => tracing::warn!(t, %actor, "SIGKILL"),
            Record::Escalated { reason } => tracing::error!(t, %reason, "escalating"),
            Record::Finished { outcome } => tracing::info!(t, ?outcome, "finished"),
        }
    }
}

#[cfg(test)]
#[path = "observe_tests.rs"]
mod tests;
