//! The supervisor's ears: turns what the actors publish (heartbeats, plan requests, episode
//! summaries) into [`Input`]s of the supervisor, and the pure rules that judge them.
//!
//! Both rules are pure, with injected time (a [`Duration`] since the supervisor started, as in
//! [`super::policy`]), and run inside the supervisor, which knows when it spawned which process:
//! - [`HeartbeatWatch`] watches **processes**, not names: the watch of an actor starts when the
//!   supervisor spawns it ([`HeartbeatWatch::spawned`], with the child's pid), a beat counts only
//!   when it comes from that pid (a beat of an earlier process of the same actor is ignored and
//!   counted), and the actor is reported hung when more than `timeout` passed (strictly) since
//!   its last counted beat, or since its spawn if it never beat. A silence is reported once; a
//!   replacement is never reported for its predecessor's silence, because its spawn replaces the
//!   predecessor's entry. An actor's exit ends its watch.
//! - [`ProgressWatch`] watches the learner's progress: the highest `(episode, step)` of its plan
//!   requests (one per journaled step; a re-request of a step already seen is no progress). When
//!   more than `bound` passed since the last progress, or since the learner's spawn, while the
//!   learner runs, the run is stalled ([`Stall`]), reported once until the next progress or the
//!   next spawn of the learner. The supervisor then restarts the learner like a hung actor (its
//!   exit counts as a crash, under the same restart-intensity rule).
//!
//! [`watch`] is the loop over any [`Transport`] (tested in-process), [`spawn_monitor`] runs it on
//! its own thread over iceoryx2 for `robrl up`. Guarantees of the loop:
//! - every [`Heartbeat`] becomes one [`Input::Heartbeat`], every [`PlanRequest`] one
//!   [`Input::Progress`] and every [`EpisodeDone`] one [`Input::EpisodeDone`], in arrival order
//!   per stream;
//! - the monitor subscribes to every control stream and drains the ones it does not read, so
//!   the control services exist (and keep their last sample for late subscribers) while actors
//!   come and go;
//! - the loop wakes at least every [`POLL`], so `quit` is checked even when nothing arrives.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use tokio::sync::mpsc;

use super::input::{EpisodeStatus, Input, Stall};
use crate::transport::iceoryx2::Iceoryx2Transport;
use crate::transport::{Transport, TransportError};
use crate::wire::{Actor, EpisodeDone, Heartbeat, PayloadKind, PlanRequest, RunPrefix, Stream};

/// The longest the monitor waits before it looks at the quit flag again.
pub const POLL: Duration = Duration::from_millis(200);

/// The process of an actor being watched.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Watched {
    /// Its process id.
    pub pid: u32,
    /// Its last counted beat, or its spawn.
    pub last: Duration,
    /// When it was spawned.
    pub spawned: Duration,
    /// A beat of it was counted (it is up: subscribed and publishing).
    pub ready: bool,
}

/// The watched actors whose last beat (or spawn) is more than `timeout` before `now`, in actor
/// order, with the pid that went silent.
pub fn overdue(
    watched: &BTreeMap<Actor, Watched>,
    now: Duration,
    timeout: Duration,
) -> Vec<(Actor, u32)> {
    watched
        .iter()
        .filter(|&(_, w)| now.saturating_sub(w.last) > timeout)
        .map(|(&actor, w)| (actor, w.pid))
        .collect()
}

/// What a beat was.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Beat {
    /// The first beat of the watched process of its actor: counted, and the process is up
    /// `after` its spawn.
    First {
        /// Spawn to first beat.
        after: Duration,
    },
    /// A later beat of the watched process of its actor: counted.
    Counted,
    /// From another process (an earlier one of the actor, or one not spawned by this
    /// supervisor), or from an actor not watched (exited, or already reported hung): ignored.
    Ignored,
}

/// The current process of every actor the supervisor spawned and that is not (yet) reported
/// hung; see the module's rule.
#[derive(Clone, Debug)]
pub struct HeartbeatWatch {
    timeout: Duration,
    watched: BTreeMap<Actor, Watched>,
    ignored: u64,
}

impl HeartbeatWatch {
    /// A watch of no process yet.
    pub fn new(timeout: Duration) -> Self {
        Self {
            timeout,
            watched: BTreeMap::new(),
            ignored: 0,
        }
    }

    /// The supervisor spawned `actor` as `pid` at `now`: its watch starts (replacing any earlier
    /// process of the actor).
    pub fn spawned(&mut self, actor: Actor, pid: u32, now: Duration) {
        self.watched.insert(
            actor,
            Watched {
                pid,
                last: now,
                spawned: now,
                ready: false,
            },
        );
    }

    /// `actor`'s process ended: its watch ends.
    pub fn exited(&mut self, actor: Actor) {
        self.watched.remove(&actor);
    }

    /// A heartbeat of `actor` from `pid` arrived at `now`.
    pub fn beat(&mut self, actor: Actor, pid: u32, now: Duration) -> Beat {
        match self.watched.get_mut(&actor) {
            Some(w) if w.pid == pid => {
                w.last = w.last.max(now);
                if std::mem::replace(&mut w.ready, true) {
                    Beat::Counted
                } else {
                    Beat::First {
                        after: now.saturating_sub(w.spawned),
                    }
                }
            }
            _ => {
                self.ignored = self.ignored.saturating_add(1);
                Beat::Ignored
            }
        }
    }

    /// Beats ignored so far.
    pub fn ignored(&self) -> u64 {
        self.ignored
    }

    /// The process watched for `actor`, if any.
    pub fn current(&self, actor: Actor) -> Option<Watched> {
        self.watched.get(&actor).copied()
    }

    /// When [`Self::hung`] can next report something.
    pub fn next_due(&self) -> Option<Duration> {
        self.watched
            .values()
            .map(|w| w.last + self.timeout + Duration::from_millis(1))
            .min()
    }

    /// The actors hung at `now` ([`overdue`]), with their silent pid; they are no longer watched
    /// (until their next spawn).
    pub fn hung(&mut self, now: Duration) -> Vec<(Actor, u32)> {
        let hung = overdue(&self.watched, now, self.timeout);
        for (actor, _) in &hung {
            self.watched.remove(actor);
        }
        hung
    }
}

/// The learner's progress; see the module's rule.
#[derive(Clone, Debug)]
pub struct ProgressWatch {
    bound: Duration,
    /// The highest `(episode, step)` requested so far.
    high: Option<(u32, u32)>,
    /// Since when nothing moved, while the learner runs and no stall is reported.
    armed: Option<Duration>,
}

impl ProgressWatch {
    /// A watch of no learner yet.
    pub fn new(bound: Duration) -> Self {
        Self {
            bound,
            high: None,
            armed: None,
        }
    }

    /// The learner was spawned at `now`: it has `bound` from now to make progress.
    pub fn spawned(&mut self, now: Duration) {
        self.armed = Some(now);
    }

    /// The learner's process ended: nothing to watch until its next spawn.
    pub fn exited(&mut self) {
        self.armed = None;
    }

    /// The learner requested `(episode, step)` at `now`. Returns whether that is progress.
    pub fn requested(&mut self, key: (u32, u32), now: Duration) -> bool {
        if self.high.is_some_and(|high| key <= high) {
            return false;
        }
        self.high = Some(key);
        if self.armed.is_some() {
            self.armed = Some(now);
        }
        true
    }

    /// When [`Self::stalled`] can next report.
    pub fn next_due(&self) -> Option<Duration> {
        self.armed
            .map(|since| since + self.bound + Duration::from_millis(1))
    }

    /// The stall at `now`, if more than `bound` passed without progress; reported once.
    pub fn stalled(&mut self, now: Duration) -> Option<Stall> {
        let since = self.armed?;
        let silent = now.saturating_sub(since);
        if silent <= self.bound {
            return None;
        }
        self.armed = None;
        Some(Stall {
            at: self.high,
            silent,
        })
    }
}

/// The supervisor's view of a learner's episode summary.
pub fn episode_status(done: &EpisodeDone) -> EpisodeStatus {
    EpisodeStatus {
        episode: u64::from(done.episode),
        steps: u64::from(done.steps),
        ret: done.ret,
        simulations: done.simulations,
        deadline_misses: done.deadline_misses,
        belief_digest: done.belief_digest,
        last: done.last,
    }
}

/// Listens on `t` until `quit` is set, sending the supervisor its inputs. A closed `inputs`
/// channel (the supervisor is gone) is not an error: the loop runs on until `quit`.
pub fn watch<T: Transport>(
    t: &mut T,
    inputs: &mpsc::UnboundedSender<Input>,
    quit: &AtomicBool,
) -> Result<(), TransportError> {
    for stream in Stream::ALL
        .into_iter()
        .filter(|s| s.payload() == PayloadKind::Bytes)
    {
        t.subscribe(stream)?;
    }
    while !quit.load(Ordering::Relaxed) {
        let wake = t.wait(POLL)?;
        t.receive(|h: Heartbeat| {
            let _ = inputs.send(Input::Heartbeat {
                actor: h.actor,
                pid: h.pid,
            });
        })?;
        t.receive(|p: PlanRequest| {
            let _ = inputs.send(Input::Progress {
                episode: p.episode,
                step: p.step,
            });
        })?;
        t.receive(|e: EpisodeDone| {
            let _ = inputs.send(Input::EpisodeDone(episode_status(&e)));
        })?;
        for stream in wake.streams() {
            if !matches!(
                stream,
                Stream::Heartbeat | Stream::EpisodeDone | Stream::PlanRequest
            ) {
                t.receive_bytes(stream, |_| {})?;
            }
        }
    }
    Ok(())
}

/// Runs [`watch`] on a thread of its own over an iceoryx2 endpoint named `supervisor` of the
/// run `prefix` (created on that thread: iceoryx2 ports are `!Send`), until `quit` is set. A
/// failure of the transport is logged and ends the thread.
pub fn spawn_monitor(
    prefix: RunPrefix,
    inputs: mpsc::UnboundedSender<Input>,
    quit: Arc<AtomicBool>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let watched = Iceoryx2Transport::open(&prefix, "supervisor")
            .and_then(|mut t| watch(&mut t, &inputs, &quit));
        if let Err(e) = watched {
            tracing::error!(error = %e, "the supervisor's monitor stopped");
        }
    })
}

#[cfg(test)]
#[path = "monitor_tests.rs"]
mod tests;
