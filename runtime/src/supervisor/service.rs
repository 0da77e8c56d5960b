//! `robrl up` as a service: the [`ServiceObserver`] that folds everything the supervisor does
//! and hears into the shared [`ServiceStatus`] (served by [`super::control`]) and tells systemd
//! about it ([`super::notify`]), and [`Preparing`], which reports the prior's training.
//!
//! Guarantees (with `$NOTIFY_SOCKET` set):
//! - while preparing, `STATUS=preparing the prior: ...` at once, then
//!   `STATUS=training the prior: member i/n, epoch e/E` lines at most every
//!   [`STARTING_PERIOD`], each with `EXTEND_TIMEOUT_USEC=` [`EXTEND_TIMEOUT`], so a long first
//!   training does not hit `TimeoutStartSec`; the same while the actors start and the learner
//!   loads its belief (the journal's replay);
//! - `READY=1` once, when the status model says ready (every actor up, the learner's first plan
//!   request: [`super::status`]);
//! - then `STATUS=episode E/N step S, R restart(s), D deadline miss(es)` on every episode end
//!   and restart, at most once per [`STATUS_PERIOD`] (a line held back goes out with the next
//!   input after the period);
//! - `WATCHDOG=1` from the supervisor's main loop (this observer is called only from it), at
//!   the interval of [`super::notify::WatchdogGate`], only while the monitor's inputs come;
//! - `STOPPING=1` on the first of stopping, escalation and the end, and nothing after it.
//!
//! Every record and input reaches the wrapped observer first, unchanged.

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use super::input::Input;
use super::notify::{Notifier, Throttle, WatchdogGate};
use super::observe::{Observer, Record};
use super::status::{ServiceStatus, StatusModel};

/// The least time between two `STATUS=` lines while the run goes.
pub const STATUS_PERIOD: Duration = Duration::from_secs(1);
/// The least time between two `STATUS=` lines while preparing and starting.
pub const STARTING_PERIOD: Duration = Duration::from_secs(5);
/// How much each preparing and starting line extends systemd's start timeout.
pub const EXTEND_TIMEOUT: Duration = Duration::from_secs(30);

/// The status model shared by the supervisor (writer) and the control endpoint (reader).
#[derive(Clone, Debug)]
pub struct SharedStatus {
    inner: Arc<Mutex<Shared>>,
}

#[derive(Debug)]
struct Shared {
    model: StatusModel,
    /// When `robrl up` started.
    started: Instant,
    /// The supervisor's time 0 (its first record or input).
    origin: Option<Instant>,
}

impl SharedStatus {
    /// Shares `model`; `started`: when `robrl up` started.
    pub fn new(model: StatusModel, started: Instant) -> Self {
        Self {
            inner: Arc::new(Mutex::new(Shared {
                model,
                started,
                origin: None,
            })),
        }
    }

    fn lock(&self) -> MutexGuard<'_, Shared> {
        // A panic while updating leaves a model that is still a model: serve it.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Changes the model.
    pub fn update<R>(&self, change: impl FnOnce(&mut StatusModel) -> R) -> R {
        change(&mut self.lock().model)
    }

    fn stamp(&self, at: Duration) {
        let mut shared = self.lock();
        if shared.origin.is_none() {
            shared.origin = Some(Instant::now().checked_sub(at).unwrap_or_else(Instant::now));
        }
    }

    /// The status now, with the newest snapshot's coverage.
    pub fn snapshot(&self, snapshot_records: Option<u64>) -> ServiceStatus {
        let shared = self.lock();
        let now = shared
            .origin
            .map_or(Duration::ZERO, |origin| origin.elapsed());
        shared.model.view(
            now,
            std::process::id(),
            shared.started.elapsed(),
            snapshot_records,
        )
    }
}

/// systemd's side of the observer.
struct Notify {
    notifier: Notifier,
    watchdog: Option<WatchdogGate>,
    status: Throttle,
    starting: Throttle,
    replay: Option<u64>,
    ready_sent: bool,
    stopping_sent: bool,
}

/// The line of a run that goes: `episode E/N step S, R restart(s), D deadline miss(es)`.
pub fn running_line(model: &StatusModel) -> String {
    let position = match model.position() {
        Some((episode, step)) => match model.run().episodes {
            Some(n) => format!("episode {}/{n} step {step}", episode + 1),
            None => format!("episode {} step {step}", episode + 1),
        },
        None => "no step yet".to_owned(),
    };
    let (restarts, misses) = model.counts();
    format!("{position}, {restarts} restart(s), {misses} deadline miss(es)")
}

/// The line while the actors start and the learner loads its belief.
fn starting_line(model: &StatusModel, replay: Option<u64>) -> String {
    let (up, all) = model.up();
    let belief = match replay {
        Some(steps) if steps > 0 => {
            format!("the learner loads its belief (replaying up to {steps} journaled step(s))")
        }
        _ => "the learner loads its belief".to_owned(),
    };
    format!("starting: {up}/{all} actor(s) up; {belief}")
}

/// The supervisor's observer as a service; see the module.
pub struct ServiceObserver<O> {
    inner: O,
    shared: SharedStatus,
    notify: Option<Notify>,
}

impl<O: Observer> ServiceObserver<O> {
    /// Folds into `shared`, notifies through `notifier` (none: no systemd), pings the watchdog
    /// every `watchdog.0` while the monitor showed life within `watchdog.1`; `replay`: journaled
    /// steps the learner may replay at start. Everything reaches `inner` first.
    pub fn new(
        inner: O,
        shared: SharedStatus,
        notifier: Option<Notifier>,
        watchdog: Option<(Duration, Duration)>,
        replay: Option<u64>,
    ) -> Self {
        shared.update(StatusModel::supervising);
        let notify = notifier.map(|notifier| Notify {
            notifier,
            watchdog: watchdog
                .map(|(interval, bound)| WatchdogGate::new(interval, bound, Duration::ZERO)),
            status: Throttle::new(STATUS_PERIOD),
            starting: Throttle::new(STARTING_PERIOD),
            replay,
            ready_sent: false,
            stopping_sent: false,
        });
        Self {
            inner,
            shared,
            notify,
        }
    }

    fn notify(&mut self, at: Duration, record: Option<&Record>, life: bool) {
        let Some(n) = self.notify.as_mut() else {
            return;
        };
        if n.stopping_sent {
            return;
        }
        if matches!(
            record,
            Some(Record::Stopping { .. } | Record::Escalated { .. } | Record::Finished { .. })
        ) {
            let line = self.shared.update(|m| running_line(m));
            n.notifier
                .send(&format!("STOPPING=1\nSTATUS=stopping: {line}"));
            n.stopping_sent = true;
            return;
        }
        let (ready, line) = self.shared.update(|m| {
            let line = if m.ready() {
                running_line(m)
            } else {
                starting_line(m, n.replay)
            };
            (m.ready(), line)
        });
        if !n.ready_sent {
            if ready {
                n.notifier.send(&format!("READY=1\nSTATUS={line}"));
                n.ready_sent = true;
            } else if let Some(line) = n.starting.offer(at, line) {
                n.notifier.send(&format!(
                    "STATUS={line}\nEXTEND_TIMEOUT_USEC={}",
                    EXTEND_TIMEOUT.as_micros()
                ));
            }
        } else if matches!(
            record,
            Some(Record::EpisodeDone { .. } | Record::RestartScheduled { .. })
        ) {
            if let Some(line) = n.status.offer(at, line) {
                n.notifier.send(&format!("STATUS={line}"));
            }
        } else if let Some(line) = n.status.flush(at) {
            n.notifier.send(&format!("STATUS={line}"));
        }
        if let Some(gate) = n.watchdog.as_mut() {
            if life {
                gate.life(at);
            }
            if gate.ping(at) {
                n.notifier.send("WATCHDOG=1");
            }
        }
    }
}

impl<O: Observer> Observer for ServiceObserver<O> {
    fn record(&mut self, at: Duration, record: &Record) {
        self.inner.record(at, record);
        self.shared.stamp(at);
        self.shared.update(|m| m.record(at, record));
        self.notify(at, Some(record), false);
    }

    fn input(&mut self, at: Duration, input: &Input) {
        self.inner.input(at, input);
        self.shared.stamp(at);
        self.shared.update(|m| m.input(input));
        self.notify(at, None, true);
    }
}

/// Reports the prior's training (before the supervisor starts) into the status and to
/// systemd; see the module. Shared by the training threads.
pub struct Preparing {
    shared: SharedStatus,
    notifier: Option<Notifier>,
    started: Instant,
    state: Mutex<Training>,
}

#[derive(Debug)]
struct Training {
    members: u64,
    epochs: u64,
    done: u64,
    throttle: Throttle,
}

/// `training the prior: member i/n, epoch e/E` after `done` of `members * 2 * epochs` network
/// epochs (each member trains a transition and an observation network); members that train in
/// parallel are counted as if one after the other.
pub fn training_line(members: u64, epochs: u64, done: u64) -> String {
    let per_member = 2 * epochs.max(1);
    let member = (done / per_member + 1).min(members.max(1));
    let epoch = if done >= members * per_member {
        epochs
    } else {
        (done % per_member) / 2
    };
    format!("training the prior: member {member}/{members}, epoch {epoch}/{epochs}")
}

impl Preparing {
    /// Reports into `shared` and through `notifier`.
    pub fn new(shared: SharedStatus, notifier: Option<Notifier>) -> Self {
        Self {
            shared,
            notifier,
            started: Instant::now(),
            state: Mutex::new(Training {
                members: 0,
                epochs: 0,
                done: 0,
                throttle: Throttle::new(STARTING_PERIOD),
            }),
        }
    }

    /// Says `what` (status and systemd, extending the start timeout), throttled unless `force`.
    fn say(&self, training: &mut Training, what: String, force: bool) {
        self.shared.update(|m| m.preparing(Some(what.clone())));
        let now = self.started.elapsed();
        let line = if force {
            Some(training.throttle.force(now, what))
        } else {
            training.throttle.offer(now, what)
        };
        if let (Some(notifier), Some(line)) = (&self.notifier, line) {
            notifier.send(&format!(
                "STATUS={line}\nEXTEND_TIMEOUT_USEC={}",
                EXTEND_TIMEOUT.as_micros()
            ));
        }
    }

    fn training(&self) -> MutexGuard<'_, Training> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Training of `members` members of `epochs` epochs per network begins (or the cache is
    /// looked at).
    pub fn started(&self, members: u64, epochs: u64) {
        let mut training = self.training();
        training.members = members;
        training.epochs = epochs;
        let line = format!(
            "preparing the prior: a cached one, or {members} member(s) x {epochs} epoch(s) to train"
        );
        self.say(&mut training, line, true);
    }

    /// One more network epoch.
    pub fn epoch(&self) {
        let mut training = self.training();
        training.done += 1;
        let line = training_line(training.members, training.epochs, training.done);
        self.say(&mut training, line, false);
    }

    /// The prior is ready (`how`: trained, cached).
    pub fn ready(&self, how: &str) {
        let mut training = self.training();
        self.say(&mut training, format!("prior {how}"), true);
    }
}

#[cfg(test)]
#[path = "service_tests.rs"]
mod tests;
