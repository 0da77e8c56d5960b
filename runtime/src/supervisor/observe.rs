//! What the supervisor reports: a [`Record`] for everything it does, in the order it does it,
//! and one status line per finished episode.
//!
//! The process plumbing hands every record to an [`Observer`]; [`Console`] (the default) prints
//! episode status lines on stdout and logs the rest through `tracing`; tests collect records and
//! assert on their order.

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
#[derive(Clone, Copy, Debug)]
pub struct Console {
    /// Episodes of the run (the denominator of status lines).
    pub episodes: Episodes,
}

impl Observer for Console {
    fn record(&mut self, at: Duration, record: &Record) {
        let t = at.as_secs_f64();
        match record {
            Record::EpisodeDone { status, restarts } => {
                use std::io::Write;
                let line = status_line(status, self.episodes, *restarts);
                // A closed stdout must not stop the run.
                let _ = writeln!(std::io::stdout().lock(), "{line}");
            }
            Record::Spawned { actor, pid } => {
                tracing::info!(t, %actor, pid = pid.unwrap_or(0), "spawned");
            }
            Record::Ready { actor, pid, after } => {
                tracing::info!(t, %actor, pid, after_ms = after.as_millis() as u64, "up");
            }
            Record::SpawnFailed { actor, error } => {
                tracing::warn!(t, %actor, %error, "spawn failed");
            }
            Record::Exited { actor, exit } => tracing::info!(t, %actor, %exit, "exited"),
            Record::HeartbeatMissed { actor, pid } => {
                tracing::warn!(t, %actor, pid, "heartbeat missed");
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
                tracing::warn!(t, %actor, after_ms = after.as_millis() as u64, "restarting");
            }
            Record::BeforeRespawn { actor } => tracing::debug!(t, %actor, "before respawn"),
            Record::HookFailed { actor, error } => {
                tracing::warn!(t, %actor, %error, "before-respawn hook failed");
            }
            Record::Stopping { order } => {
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
mod tests {
    use super::*;

    #[test]
    fn status_lines_count_episodes_from_one() {
        let status = EpisodeStatus {
            episode: 2,
            steps: 14,
            ret: -12.5,
            simulations: 14336,
            deadline_misses: 0,
            belief_digest: 0,
        };
        assert_eq!(
            status_line(&status, Episodes::Count(5), 1),
            "episode 3/5: return -12.50, 14 steps, 14336 planner simulations, 0 deadline miss(es), 1 restart(s)"
        );
    }
}
