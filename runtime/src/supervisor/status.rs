//! What `robrl status` shows: the [`ServiceStatus`] of a running `robrl up`, and the pure fold
//! ([`StatusModel`]) that builds it from the supervisor's [`Record`]s and the monitor's
//! [`Input`]s.
//!
//! Guarantees:
//! - The model is a pure function of what it was fed, each item stamped with the supervisor's
//!   time (a [`Duration`] since its start, as in [`super::policy`]); [`StatusModel::view`] at a
//!   given time is pure too, so uptimes are tested without a clock.
//! - Actors are listed in start order, each with the pid of its current process (none while it
//!   is between processes), its state (`starting` from its spawn to its first heartbeat, `up`,
//!   `restarting` while a restart is scheduled, `stopped`), the uptime of its current process
//!   and the restarts scheduled for it by this supervisor.
//! - Episodes and steps are counted from 0, as on the wire; `episodes_done` starts at what the
//!   journal taken up held; returns are the last [`RECENT_RETURNS`] reported in this
//!   supervisor's life; deadline misses are the sum over those episodes.
//! - The service is `ready` once every actor of the start list was up at the same time and the
//!   learner asked for its first plan (its belief is loaded: prior, snapshot and journal
//!   replay done); it stays ready through later restarts.

use std::collections::{BTreeMap, VecDeque};
use std::path::PathBuf;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use super::input::Input;
use super::observe::Record;
use crate::wire::Actor;

/// Returns kept in the status.
pub const RECENT_RETURNS: usize = 10;

/// The state of one actor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ActorState {
    /// Spawned, no heartbeat yet.
    Starting,
    /// Its current process has sent a heartbeat.
    Up,
    /// Its process ended and a restart is scheduled.
    Restarting,
    /// Not running and not to be restarted (stopping, a finished run, never started).
    Stopped,
}

/// One actor's row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActorStatus {
    /// Its name.
    pub name: String,
    /// Its current process.
    pub pid: Option<u32>,
    /// Its state.
    pub state: ActorState,
    /// Seconds since its current process was spawned (none between processes).
    pub uptime_s: Option<f64>,
    /// Restarts scheduled for it.
    pub restarts: u32,
}

/// What the run is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// Its output directory (absolute).
    pub out: PathBuf,
    /// Its domain (`otd`, `std`).
    pub domain: String,
    /// Its seed.
    pub seed: u64,
    /// Its episodes (`None`: without an end).
    pub episodes: Option<u64>,
}

/// Where the service is in its life.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// Training or loading the prior, checking the store.
    Preparing,
    /// Actors starting, the belief loading.
    Starting,
    /// Ready (`READY=1`).
    Running,
    /// Stopping the actors.
    Stopping,
    /// Every actor gone.
    Finished,
}

/// The supervisor itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SupervisorStatus {
    /// Its pid.
    pub pid: u32,
    /// Seconds since `robrl up` started.
    pub uptime_s: f64,
}

/// The whole status of a running `robrl up` (the JSON of `robrl status --json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ServiceStatus {
    /// The supervisor.
    pub supervisor: SupervisorStatus,
    /// The run.
    pub run: RunInfo,
    /// Where it is.
    pub phase: Phase,
    /// What it is doing while preparing (the prior's training).
    pub preparing: Option<String>,
    /// Every actor was up and the belief loaded (see the module).
    pub ready: bool,
    /// The actors, in start order.
    pub actors: Vec<ActorStatus>,
    /// The episode being played (from 0), from the learner's last plan request.
    pub episode: Option<u32>,
    /// The step within it (from 0).
    pub step: Option<u32>,
    /// Episodes finished.
    pub episodes_done: u64,
    /// Discounted returns of the last episodes (oldest first).
    pub recent_returns: Vec<f64>,
    /// Planner deadline misses over the episodes finished under this supervisor.
    pub deadline_misses: u64,
    /// Restarts scheduled by this supervisor.
    pub restarts: u32,
    /// The belief's digest after the last finished episode (16 hex digits, as in
    /// results.json).
    pub belief_digest: Option<String>,
    /// Journal records covered by the newest belief snapshot on disk (its generation).
    pub snapshot_records: Option<u64>,
    /// The last escalation, in words.
    pub last_escalation: Option<String>,
}

/// One actor, as the model keeps it.
#[derive(Clone, Copy, Debug)]
struct Row {
    pid: Option<u32>,
    state: ActorState,
    since: Option<Duration>,
    restarts: u32,
}

/// The fold of records and inputs into a [`ServiceStatus`]; see the module.
#[derive(Clone, Debug)]
pub struct StatusModel {
    run: RunInfo,
    order: Vec<Actor>,
    rows: BTreeMap<Actor, Row>,
    phase: Phase,
    preparing: Option<String>,
    ready: bool,
    at: Option<(u32, u32)>,
    episodes_done: u64,
    returns: VecDeque<f64>,
    deadline_misses: u64,
    restarts: u32,
    digest: Option<u64>,
    escalation: Option<String>,
}

impl StatusModel {
    /// The status of `run` before anything started: `start` in start order, `episodes_done`
    /// taken up from the journal.
    pub fn new(run: RunInfo, start: &[Actor], episodes_done: u64) -> Self {
        let stopped = Row {
            pid: None,
            state: ActorState::Stopped,
            since: None,
            restarts: 0,
        };
        Self {
            run,
            order: start.to_vec(),
            rows: start.iter().map(|&a| (a, stopped)).collect(),
            phase: Phase::Preparing,
            preparing: None,
            ready: false,
            at: None,
            episodes_done,
            returns: VecDeque::new(),
            deadline_misses: 0,
            restarts: 0,
            digest: None,
            escalation: None,
        }
    }

    /// What preparing is doing now (`None` when it is done).
    pub fn preparing(&mut self, what: Option<String>) {
        self.preparing = what;
    }

    /// The supervisor started its actors.
    pub fn supervising(&mut self) {
        self.preparing = None;
        if self.phase == Phase::Preparing {
            self.phase = Phase::Starting;
        }
    }

    /// Ready (see the module); latched.
    pub fn ready(&self) -> bool {
        self.ready
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Actors up now, and actors of the start list.
    pub fn up(&self) -> (usize, usize) {
        let up = self
            .rows
            .values()
            .filter(|r| r.state == ActorState::Up)
            .count();
        (up, self.order.len())
    }

    /// The learner's last plan request `(episode, step)`, if any.
    pub fn position(&self) -> Option<(u32, u32)> {
        self.at
    }

    /// The run.
    pub fn run(&self) -> &RunInfo {
        &self.run
    }

    /// Restarts so far, deadline misses so far.
    pub fn counts(&self) -> (u32, u64) {
        (self.restarts, self.deadline_misses)
    }

    fn row(&mut self, actor: Actor) -> &mut Row {
        self.rows.entry(actor).or_insert(Row {
            pid: None,
            state: ActorState::Stopped,
            since: None,
            restarts: 0,
        })
    }

    /// One record of the supervisor, `at` its time.
    pub fn record(&mut self, at: Duration, record: &Record) {
        match record {
            Record::Spawned { actor, pid } => {
                let row = self.row(*actor);
                row.pid = *pid;
                row.state = ActorState::Starting;
                row.since = Some(at);
            }
            Record::Ready { actor, pid, .. } => {
                let row = self.row(*actor);
                if row.pid == Some(*pid) {
                    row.state = ActorState::Up;
                }
            }
            Record::SpawnFailed { actor, .. } | Record::Exited { actor, .. } => {
                let row = self.row(*actor);
                row.pid = None;
                row.since = None;
                row.state = ActorState::Stopped;
            }
            Record::RestartScheduled { actor, .. } => {
                let row = self.row(*actor);
                row.restarts = row.restarts.saturating_add(1);
                row.state = ActorState::Restarting;
                self.restarts = self.restarts.saturating_add(1);
            }
            Record::Stopping { .. } => self.phase = Phase::Stopping,
            Record::Escalated { reason } => self.escalation = Some(reason.to_string()),
            Record::EpisodeDone { status, .. } => {
                self.episodes_done = self.episodes_done.max(status.episode.saturating_add(1));
                if self.returns.len() == RECENT_RETURNS {
                    self.returns.pop_front();
                }
                self.returns.push_back(status.ret);
                self.deadline_misses = self
                    .deadline_misses
                    .saturating_add(u64::from(status.deadline_misses));
                self.digest = Some(status.belief_digest);
            }
            Record::Finished { .. } => self.phase = Phase::Finished,
            Record::HeartbeatMissed { .. }
            | Record::NoProgress { .. }
            | Record::BeforeRespawn { .. }
            | Record::HookFailed { .. }
            | Record::Terminating { .. }
            | Record::Killing { .. } => {}
        }
        self.judge_ready();
    }

    /// One input of the monitor.
    pub fn input(&mut self, input: &Input) {
        if let Input::Progress { episode, step } = *input {
            self.at = Some((episode, step));
            self.judge_ready();
        }
    }

    fn judge_ready(&mut self) {
        let all_up = self.up().0 == self.order.len();
        if !self.ready && self.at.is_some() && all_up && self.phase == Phase::Starting {
            self.ready = true;
            self.phase = Phase::Running;
        }
    }

    /// The status at `now` (supervisor time), for supervisor `pid` up for `uptime`, with the
    /// newest snapshot's coverage.
    pub fn view(
        &self,
        now: Duration,
        pid: u32,
        uptime: Duration,
        snapshot_records: Option<u64>,
    ) -> ServiceStatus {
        let actors = self
            .order
            .iter()
            .map(|&actor| {
                let row = self.rows.get(&actor).copied().unwrap_or(Row {
                    pid: None,
                    state: ActorState::Stopped,
                    since: None,
                    restarts: 0,
                });
                ActorStatus {
                    name: actor.name().to_owned(),
                    pid: row.pid,
                    state: row.state,
                    uptime_s: row.since.map(|s| millis(now.saturating_sub(s))),
                    restarts: row.restarts,
                }
            })
            .collect();
        ServiceStatus {
            supervisor: SupervisorStatus {
                pid,
                uptime_s: millis(uptime),
            },
            run: self.run.clone(),
            phase: self.phase,
            preparing: self.preparing.clone(),
            ready: self.ready,
            actors,
            episode: self.at.map(|(e, _)| e),
            step: self.at.map(|(_, s)| s),
            episodes_done: self.episodes_done,
            recent_returns: self.returns.iter().copied().collect(),
            deadline_misses: self.deadline_misses,
            restarts: self.restarts,
            belief_digest: self.digest.map(|d| format!("{d:016x}")),
            snapshot_records,
            last_escalation: self.escalation.clone(),
        }
    }
}

/// Seconds, to the millisecond.
fn millis(d: Duration) -> f64 {
    d.as_millis() as f64 / 1000.0
}

pub use super::status_table::render;

#[cfg(test)]
#[path = "status_tests.rs"]
mod tests;
