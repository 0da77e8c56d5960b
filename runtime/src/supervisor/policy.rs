//! The supervisor's decisions as a pure function: `(state, now, event) -> decisions`.
//!
//! No processes, no clocks: time is the `now` passed in (a [`Duration`] since the supervisor
//! started), so every rule is table-tested. Guarantees:
//! - **one-for-one**: a crash affects only the crashed actor, restarted after a backoff;
//! - **restart intensity**: an actor that crashes when it was already restarted
//!   `max_restarts` times within `window` is not restarted: the policy escalates, stops
//!   everything and ends with [`Outcome::Failed`] (a non-zero exit, for systemd);
//! - **backoff**: `backoff_initial * 2^k`, capped at `backoff_max`, where `k` counts the crashes
//!   since the actor was last up for `stable`;
//! - **a finished run**: an actor exiting with status 0 on its own (not killed as hung) ends the
//!   run: everything else is stopped and the outcome is [`Outcome::Completed`]; a learner that
//!   reported the last episode ([`Event::RunReported`]) is sent SIGTERM, on which it exits
//!   with status 0 (it waits for that, so its last report is never lost with its publisher);
//! - **backoff reset**: an actor's crash streak (the exponent `k`) goes back to 0 when the
//!   process that crashed had come up ([`Event::Ready`]: its first heartbeat, so it had
//!   subscribed and published) and was not killed as hung, or had been running for at least
//!   `stable` (measured from its spawn to its exit). So a process killed while working is
//!   replaced after `backoff_initial` however often it happens, while one that dies before it
//!   comes up (a start-up crash loop) or hangs doubles the next delay.
//!   Restart intensity is separate: it counts restarts within `window`, however long each
//!   process lived;
//! - **permanent failures**: an actor exiting with [`PERMANENT_EXIT`] (65: its stored data is
//!   damaged, [`super::permanent`]) is not restarted: the policy escalates at once
//!   ([`Reason::Permanent`]);
//! - **storage failures**: an actor exiting with [`STORAGE_EXIT`] (74: a full disk or an
//!   unwritable store, [`super::storage`]) is not restarted either: the run stops at once
//!   ([`Reason::Storage`]), the stored data as it was;
//! - **hangs**: a missed heartbeat kills the actor; its exit then counts as a crash;
//! - **no progress**: a learner that made no progress within the bound is killed the same way
//!   ([`Event::NoProgress`]); its exit counts as a crash (so repeated stalls escalate under the
//!   restart-intensity rule);
//! - **stopping** is sequential in reverse start order: SIGTERM one actor, wait for its exit, and
//!   SIGKILL it if it is still there after `grace`; then the next. Actors waiting for a restart
//!   are not restarted once stopping began. Stopping ends with [`Decision::Exit`].

use std::collections::VecDeque;
use std::fmt;
use std::time::Duration;

use super::permanent::PERMANENT_EXIT;
use super::storage::STORAGE_EXIT;
use crate::config::SupervisorSettings;
use crate::wire::Actor;

/// How a child ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Exit {
    /// Exited with this status.
    Code(i32),
    /// Killed by this signal.
    Signal(i32),
    /// Could not be started (the spawn itself failed).
    SpawnFailed,
    /// Its status could not be collected.
    Lost,
}

impl fmt::Display for Exit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Exit::Code(code) => write!(f, "exit status {code}"),
            Exit::Signal(signal) => write!(f, "signal {signal}"),
            Exit::SpawnFailed => f.write_str("spawn failed"),
            Exit::Lost => f.write_str("status lost"),
        }
    }
}

/// What happened.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Event {
    /// An actor's process was spawned.
    Started {
        /// Which.
        actor: Actor,
    },
    /// An actor's process ended (or could not be spawned: [`Exit::SpawnFailed`]).
    ChildExited {
        /// Which.
        actor: Actor,
        /// How.
        exit: Exit,
    },
    /// An actor's current process sent its first heartbeat: it is up.
    Ready {
        /// Which.
        actor: Actor,
    },
    /// An actor's heartbeat is overdue.
    HeartbeatMissed {
        /// Which.
        actor: Actor,
    },
    /// An actor (the learner) made no progress within the bound.
    NoProgress {
        /// Which.
        actor: Actor,
    },
    /// `actor` (the learner) reported the run's last episode and waits to be told to go: it
    /// exits with status 0 on SIGTERM, so its report is sure to have reached the supervisor
    /// before its publisher is gone.
    RunReported {
        /// Which.
        actor: Actor,
    },
    /// SIGTERM or SIGINT reached the supervisor.
    StopRequested,
    /// Time passed (due at [`Policy::next_deadline`]).
    Tick,
}

/// Why the supervisor gives up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reason {
    /// `actor` crashed again after `restarts` restarts within `window`.
    RestartIntensity {
        /// Which.
        actor: Actor,
        /// Restarts within the window.
        restarts: u32,
        /// The window.
        window: Duration,
        /// The last crash.
        exit: Exit,
    },
    /// `actor` exited with [`PERMANENT_EXIT`]: its stored data is damaged.
    Permanent {
        /// Which.
        actor: Actor,
    },
    /// `actor` exited with [`STORAGE_EXIT`]: it cannot write its stored data (a full disk, a
    /// read-only or unwritable store).
    Storage {
        /// Which.
        actor: Actor,
    },
}

impl fmt::Display for Reason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Reason::RestartIntensity {
                actor,
                restarts,
                window,
                exit,
            } => write!(
                f,
                "{actor} crashed ({exit}) after {restarts} restart(s) within {} s",
                window.as_secs()
            ),
            Reason::Permanent { actor } => write!(
                f,
                "{actor} cannot run: its stored data is damaged (exit status {PERMANENT_EXIT}; its error line says which file)"
            ),
            Reason::Storage { actor } => write!(
                f,
                "{actor} cannot write its stored data: a full disk or an unwritable store (exit status {STORAGE_EXIT}; its error line says which file); free space or make it writable and run the same command again"
            ),
        }
    }
}

/// How the run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// An actor finished the run (exit status 0).
    Completed {
        /// The actor that finished.
        by: Actor,
    },
    /// Stopped on request.
    Stopped,
    /// Escalated.
    Failed(Reason),
}

impl Outcome {
    /// The supervisor's exit status: 0; when it escalated, 65 for damaged stored data, 74 for
    /// a full or unwritable store ([`STORAGE_EXIT`]), else 1. (`robrl up` stopped by a signal
    /// exits with 128 + the signal's number: [`crate::up::UpReport::exit_code`].)
    pub fn exit_code(&self) -> u8 {
        match self {
            Outcome::Completed { .. } | Outcome::Stopped => 0,
            Outcome::Failed(Reason::Permanent { .. }) => PERMANENT_EXIT as u8,
            Outcome::Failed(Reason::Storage { .. }) => STORAGE_EXIT as u8,
            Outcome::Failed(Reason::RestartIntensity { .. }) => 1,
        }
    }
}

/// What to do.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Decision {
    /// Spawn `actor` again once `after` has passed.
    Restart {
        /// Which.
        actor: Actor,
        /// The backoff.
        after: Duration,
    },
    /// Give up: the stop sequence follows, and the supervisor exits non-zero.
    Escalate {
        /// Why.
        reason: Reason,
    },
    /// Nothing to do.
    Ignore,
    /// Stopping begins: cancel pending restarts; `order` (reverse start order of the live actors)
    /// is the order in which they will be terminated.
    StopAll {
        /// The live actors, in stopping order.
        order: Vec<Actor>,
    },
    /// Send SIGTERM to `actor`.
    Terminate {
        /// Which.
        actor: Actor,
    },
    /// Send SIGKILL to `actor` (hung, or still there after the grace period).
    Kill {
        /// Which.
        actor: Actor,
    },
    /// Every actor is gone: the supervisor returns `outcome`.
    Exit {
        /// How the run ended.
        outcome: Outcome,
    },
}

/// Where an actor's process is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Life {
    /// Not spawned yet (the initial start is pending).
    NotStarted,
    /// Running since; `ready` once its first heartbeat came.
    Running { since: Duration, ready: bool },
    /// Killed for a missed heartbeat; its exit is a crash.
    Hung { since: Duration },
    /// Crashed; a restart is pending.
    Backoff,
    /// Gone for good.
    Exited,
}

impl Life {
    fn is_alive(self) -> bool {
        matches!(self, Life::Running { .. } | Life::Hung { .. })
    }
}

/// One supervised actor.
#[derive(Clone, Debug)]
struct Slot {
    actor: Actor,
    life: Life,
    /// When it was restarted, within the window (older entries are pruned lazily).
    restarts: VecDeque<Duration>,
    /// Crashes since it was last up for `stable`: the backoff exponent.
    streak: u32,
}

/// The actor being terminated during stopping.
#[derive(Clone, Copy, Debug)]
struct Current {
    actor: Actor,
    since: Duration,
    killed: bool,
}

#[derive(Clone, Debug)]
enum Phase {
    Supervising,
    Stopping {
        queue: VecDeque<Actor>,
        current: Option<Current>,
        outcome: Outcome,
    },
    Done(Outcome),
}

/// The decision core: restart history, backoff and the stop sequence of every actor.
#[derive(Clone, Debug)]
pub struct Policy {
    settings: SupervisorSettings,
    slots: Vec<Slot>,
    phase: Phase,
}

impl Policy {
    /// A policy for `start` (the start order; duplicates are ignored) under `settings`.
    pub fn new(settings: &SupervisorSettings, start: &[Actor]) -> Self {
        let mut slots: Vec<Slot> = Vec::with_capacity(start.len());
        for &actor in start {
            if !slots.iter().any(|s| s.actor == actor) {
                slots.push(Slot {
                    actor,
                    life: Life::NotStarted,
                    restarts: VecDeque::new(),
                    streak: 0,
                });
            }
        }
        Self {
            settings: settings.clone(),
            slots,
            phase: Phase::Supervising,
        }
    }

    /// The actors in start order.
    pub fn start_order(&self) -> Vec<Actor> {
        self.slots.iter().map(|s| s.actor).collect()
    }

    /// When a [`Event::Tick`] can next make a difference (the grace deadline while stopping).
    pub fn next_deadline(&self) -> Option<Duration> {
        match &self.phase {
            Phase::Stopping {
                current: Some(c), ..
            } if !c.killed => Some(c.since + self.settings.grace),
            _ => None,
        }
    }

    /// The outcome, once [`Decision::Exit`] was decided.
    pub fn outcome(&self) -> Option<Outcome> {
        match self.phase {
            Phase::Done(outcome) => Some(outcome),
            _ => None,
        }
    }

    /// Decides what to do about `event` at `now`. Never empty: "nothing" is `[Ignore]`.
    pub fn decide(&mut self, now: Duration, event: Event) -> Vec<Decision> {
        let decisions = match event {
            Event::Started { actor } => self.started(now, actor),
            Event::Ready { actor } => {
                if let Some(Slot {
                    life: Life::Running { ready, .. },
                    ..
                }) = self.slot(actor)
                {
                    *ready = true;
                }
                Vec::new()
            }
            Event::ChildExited { actor, exit } => self.exited(now, actor, exit),
            Event::HeartbeatMissed { actor } => self.hung(actor),
            Event::NoProgress { actor } => match self.phase {
                Phase::Supervising => self.hung(actor),
                _ => Vec::new(),
            },
            Event::RunReported { actor } => {
                let supervising = matches!(self.phase, Phase::Supervising);
                let running =
                    matches!(self.slot(actor).map(|s| s.life), Some(Life::Running { .. }));
                if supervising && running {
                    vec![Decision::Terminate { actor }]
                } else {
                    Vec::new()
                }
            }
            Event::StopRequested => match self.phase {
                Phase::Supervising => self.begin_stopping(now, Outcome::Stopped, Vec::new()),
                _ => Vec::new(),
            },
            Event::Tick => self.tick(now),
        };
        if decisions.is_empty() {
            vec![Decision::Ignore]
        } else {
            decisions
        }
    }

    fn slot(&mut self, actor: Actor) -> Option<&mut Slot> {
        self.slots.iter_mut().find(|s| s.actor == actor)
    }

    fn started(&mut self, now: Duration, actor: Actor) -> Vec<Decision> {
        let Some(slot) = self.slot(actor) else {
            return Vec::new();
        };
        slot.life = Life::Running {
            since: now,
            ready: false,
        };
        match &mut self.phase {
            Phase::Supervising => Vec::new(),
            // Not expected (pending restarts are cancelled by StopAll), but a process that
            // appears during stopping is stopped too, next.
            Phase::Stopping { queue, .. } => {
                queue.push_front(actor);
                self.advance_if_idle(now)
            }
            Phase::Done(_) => Vec::new(),
        }
    }

    fn exited(&mut self, now: Duration, actor: Actor, exit: Exit) -> Vec<Decision> {
        let settings = self.settings.clone();
        let supervising = matches!(self.phase, Phase::Supervising);
        let Some(slot) = self.slot(actor) else {
            return Vec::new();
        };
        let spawn_was_pending = matches!(slot.life, Life::NotStarted | Life::Backoff);
        let expected = slot.life.is_alive() || (exit == Exit::SpawnFailed && spawn_was_pending);
        if !expected {
            return Vec::new();
        }
        if !supervising {
            slot.life = Life::Exited;
            return self.advance_after_exit(now, actor);
        }
        let (hung, since, ready) = match slot.life {
            Life::Running { since, ready } => (false, Some(since), ready),
            Life::Hung { since } => (true, Some(since), false),
            _ => (false, None, false),
        };
        if exit == Exit::Code(0) && !hung {
            slot.life = Life::Exited;
            return self.begin_stopping(now, Outcome::Completed { by: actor }, Vec::new());
        }
        let no_restart_mends = match exit {
            Exit::Code(PERMANENT_EXIT) => Some(Reason::Permanent { actor }),
            Exit::Code(STORAGE_EXIT) => Some(Reason::Storage { actor }),
            _ => None,
        };
        if let (Some(reason), false) = (no_restart_mends, hung) {
            slot.life = Life::Exited;
            let first = vec![Decision::Escalate { reason }];
            return self.begin_stopping(now, Outcome::Failed(reason), first);
        }
        if ready || since.is_some_and(|since| now.saturating_sub(since) >= settings.stable) {
            slot.streak = 0;
        }
        while slot
            .restarts
            .front()
            .is_some_and(|&t| now.saturating_sub(t) >= settings.window)
        {
            slot.restarts.pop_front();
        }
        let restarts = u32::try_from(slot.restarts.len()).unwrap_or(u32::MAX);
        if restarts >= settings.max_restarts {
            slot.life = Life::Exited;
            let reason = Reason::RestartIntensity {
                actor,
                restarts,
                window: settings.window,
                exit,
            };
            let first = vec![Decision::Escalate { reason }];
            return self.begin_stopping(now, Outcome::Failed(reason), first);
        }
        let factor = 1u32.checked_shl(slot.streak).unwrap_or(u32::MAX);
        let after = settings
            .backoff_initial
            .saturating_mul(factor)
            .min(settings.backoff_max);
        slot.streak = slot.streak.saturating_add(1);
        slot.restarts.push_back(now);
        slot.life = Life::Backoff;
        vec![Decision::Restart { actor, after }]
    }

    fn hung(&mut self, actor: Actor) -> Vec<Decision> {
        if matches!(self.phase, Phase::Supervising) {
            return match self.slot(actor) {
                Some(slot) => match slot.life {
                    Life::Running { since, .. } => {
                        slot.life = Life::Hung { since };
                        vec![Decision::Kill { actor }]
                    }
                    _ => Vec::new(),
                },
                None => Vec::new(),
            };
        }
        match &mut self.phase {
            Phase::Stopping {
                current: Some(c), ..
            } if c.actor == actor && !c.killed => {
                c.killed = true;
                vec![Decision::Kill { actor }]
            }
            _ => Vec::new(),
        }
    }

    fn tick(&mut self, now: Duration) -> Vec<Decision> {
        let grace = self.settings.grace;
        match &mut self.phase {
            Phase::Stopping {
                current: Some(c), ..
            } if !c.killed && now >= c.since + grace => {
                c.killed = true;
                vec![Decision::Kill { actor: c.actor }]
            }
            _ => Vec::new(),
        }
    }

    /// Enters stopping: the live actors in reverse start order, one at a time.
    fn begin_stopping(
        &mut self,
        now: Duration,
        outcome: Outcome,
        mut decisions: Vec<Decision>,
    ) -> Vec<Decision> {
        let order: Vec<Actor> = self
            .slots
            .iter()
            .rev()
            .filter(|s| s.life.is_alive())
            .map(|s| s.actor)
            .collect();
        for slot in &mut self.slots {
            if !slot.life.is_alive() {
                slot.life = Life::Exited;
            }
        }
        self.phase = Phase::Stopping {
            queue: order.iter().copied().collect(),
            current: None,
            outcome,
        };
        decisions.push(Decision::StopAll { order });
        decisions.extend(self.advance_if_idle(now));
        decisions
    }

    fn advance_after_exit(&mut self, now: Duration, actor: Actor) -> Vec<Decision> {
        match &mut self.phase {
            Phase::Stopping { current, queue, .. } => {
                queue.retain(|&a| a != actor);
                if current.is_some_and(|c| c.actor == actor) {
                    *current = None;
                }
                self.advance_if_idle(now)
            }
            _ => Vec::new(),
        }
    }

    /// Terminates the next live actor if none is being terminated; exits when none is left.
    fn advance_if_idle(&mut self, now: Duration) -> Vec<Decision> {
        let Phase::Stopping {
            queue,
            current,
            outcome,
        } = &mut self.phase
        else {
            return Vec::new();
        };
        if current.is_some() {
            return Vec::new();
        }
        while let Some(actor) = queue.pop_front() {
            let alive = self
                .slots
                .iter()
                .any(|s| s.actor == actor && s.life.is_alive());
            if alive {
                *current = Some(Current {
                    actor,
                    since: now,
                    killed: false,
                });
                return vec![Decision::Terminate { actor }];
            }
        }
        let outcome = *outcome;
        self.phase = Phase::Done(outcome);
        vec![Decision::Exit { outcome }]
    }
}

#[cfg(test)]
#[path = "policy_tests.rs"]
mod tests;
