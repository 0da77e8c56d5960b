//! The supervisor's ears: turns what the actors publish (heartbeats, episode summaries) into
//! [`Input`]s of the supervisor.
//!
//! The hang rule is pure: [`overdue`] is a function of the last heartbeat of every actor and
//! `now`; [`HeartbeatWatch`] keeps those beats and reports each silence once. [`watch`] is the
//! loop over any [`Transport`] (tested in-process), [`spawn_monitor`] runs it on its own thread
//! over iceoryx2 for `robrl up`.
//!
//! Guarantees:
//! - an actor is reported hung ([`Input::HeartbeatMissed`]) when more than `timeout` passed
//!   since its last heartbeat (strictly more); it is then forgotten until it beats again, so a
//!   silence is reported once, and an actor that never beat is never reported;
//! - every [`EpisodeDone`] becomes one [`Input::EpisodeDone`], in arrival order;
//! - the monitor subscribes to every control stream and drains the ones it does not read, so
//!   the control services exist (and keep their last sample for late subscribers) while actors
//!   come and go;
//! - the loop wakes at least every [`POLL`], so `quit` and the hang rule are checked even when
//!   nothing arrives.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use tokio::sync::mpsc;

use super::observe::EpisodeStatus;
use super::process::Input;
use crate::transport::iceoryx2::Iceoryx2Transport;
use crate::transport::{Transport, TransportError};
use crate::wire::{Actor, EpisodeDone, Heartbeat, PayloadKind, RunPrefix, Stream};

/// The longest the monitor waits before it looks at the clock and the quit flag again.
pub const POLL: Duration = Duration::from_millis(200);

/// The actors whose last heartbeat is more than `timeout` before `now`, in actor order.
pub fn overdue(
    last_beats: &BTreeMap<Actor, Instant>,
    now: Instant,
    timeout: Duration,
) -> Vec<Actor> {
    last_beats
        .iter()
        .filter(|&(_, &at)| now.saturating_duration_since(at) > timeout)
        .map(|(&actor, _)| actor)
        .collect()
}

/// The last heartbeat of every actor that is not (yet) reported hung.
#[derive(Clone, Debug)]
pub struct HeartbeatWatch {
    timeout: Duration,
    last_beats: BTreeMap<Actor, Instant>,
}

impl HeartbeatWatch {
    /// A watch with nothing heard yet.
    pub fn new(timeout: Duration) -> Self {
        Self {
            timeout,
            last_beats: BTreeMap::new(),
        }
    }

    /// `actor` beat at `now`.
    pub fn beat(&mut self, actor: Actor, now: Instant) {
        self.last_beats.insert(actor, now);
    }

    /// The actors hung at `now` ([`overdue`]); they are forgotten until they beat again.
    pub fn hung(&mut self, now: Instant) -> Vec<Actor> {
        let hung = overdue(&self.last_beats, now, self.timeout);
        for actor in &hung {
            self.last_beats.remove(actor);
        }
        hung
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
    }
}

/// Listens on `t` until `quit` is set, sending the supervisor its inputs. A closed `inputs`
/// channel (the supervisor is gone) is not an error: the loop runs on until `quit`.
pub fn watch<T: Transport>(
    t: &mut T,
    timeout: Duration,
    inputs: &mpsc::UnboundedSender<Input>,
    quit: &AtomicBool,
) -> Result<(), TransportError> {
    for stream in Stream::ALL
        .into_iter()
        .filter(|s| s.payload() == PayloadKind::Bytes)
    {
        t.subscribe(stream)?;
    }
    let mut beats = HeartbeatWatch::new(timeout);
    while !quit.load(Ordering::Relaxed) {
        let wake = t.wait(POLL)?;
        let mut heard = Vec::new();
        t.receive(|h: Heartbeat| heard.push(h.actor))?;
        let now = Instant::now();
        for actor in heard {
            beats.beat(actor, now);
        }
        t.receive(|e: EpisodeDone| {
            let _ = inputs.send(Input::EpisodeDone(episode_status(&e)));
        })?;
        for stream in wake.streams() {
            if !matches!(stream, Stream::Heartbeat | Stream::EpisodeDone) {
                t.receive_bytes(stream, |_| {})?;
            }
        }
        for actor in beats.hung(Instant::now()) {
            let _ = inputs.send(Input::HeartbeatMissed(actor));
        }
    }
    Ok(())
}

/// Runs [`watch`] on a thread of its own over an iceoryx2 endpoint named `supervisor` of the
/// run `prefix` (created on that thread: iceoryx2 ports are `!Send`), until `quit` is set. A
/// failure of the transport is logged and ends the thread.
pub fn spawn_monitor(
    prefix: RunPrefix,
    timeout: Duration,
    inputs: mpsc::UnboundedSender<Input>,
    quit: Arc<AtomicBool>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let watched = Iceoryx2Transport::open(&prefix, "supervisor")
            .and_then(|mut t| watch(&mut t, timeout, &inputs, &quit));
        if let Err(e) = watched {
            tracing::error!(error = %e, "the supervisor's monitor stopped");
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport::inproc::InprocTransport;

    const W: Actor = Actor::World;
    const C: Actor = Actor::Controller;
    const L: Actor = Actor::Learner;

    fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    #[test]
    fn overdue_is_strictly_past_the_timeout() {
        let t0 = Instant::now();
        let timeout = ms(100);
        /// (last beats as offsets from t0 in ms, now as an offset, overdue)
        type Row = (&'static [(Actor, u64)], u64, &'static [Actor]);
        let table: &[Row] = &[
            (&[], 1_000, &[]),
            (&[(W, 0)], 100, &[]),
            (&[(W, 0)], 101, &[W]),
            (&[(W, 0), (C, 50)], 120, &[W]),
            (&[(W, 0), (C, 50)], 151, &[W, C]),
            (&[(L, 10), (W, 200)], 250, &[L]),
            // A beat "after" now (a clock read late) is never overdue.
            (&[(C, 500)], 300, &[]),
        ];
        for &(beats, now, want) in table {
            let last: BTreeMap<Actor, Instant> =
                beats.iter().map(|&(a, at)| (a, t0 + ms(at))).collect();
            assert_eq!(
                overdue(&last, t0 + ms(now), timeout),
                want,
                "{beats:?} at {now}"
            );
        }
    }

    #[test]
    fn a_silence_is_reported_once_until_the_actor_beats_again() {
        let t0 = Instant::now();
        let mut watch = HeartbeatWatch::new(ms(100));
        assert_eq!(
            watch.hung(t0 + ms(10_000)),
            vec![],
            "never beat: never hung"
        );
        watch.beat(W, t0);
        watch.beat(C, t0 + ms(80));
        assert_eq!(watch.hung(t0 + ms(150)), vec![W]);
        assert_eq!(watch.hung(t0 + ms(160)), vec![]);
        assert_eq!(watch.hung(t0 + ms(181)), vec![C]);
        watch.beat(W, t0 + ms(200));
        assert_eq!(watch.hung(t0 + ms(300)), vec![]);
        assert_eq!(watch.hung(t0 + ms(301)), vec![W]);
    }

    #[test]
    fn the_loop_forwards_episodes_and_reports_a_silent_actor() {
        let prefix = RunPrefix::unique("monitor").expect("valid");
        let mut actor = InprocTransport::open(&prefix).expect("opens");
        let (tx, mut rx) = mpsc::unbounded_channel();
        let quit = Arc::new(AtomicBool::new(false));
        let monitor = {
            let (prefix, quit) = (prefix.clone(), Arc::clone(&quit));
            std::thread::spawn(move || {
                let mut t = InprocTransport::open(&prefix)?;
                watch(&mut t, ms(300), &tx, &quit)
            })
        };
        let done = EpisodeDone {
            run: 1,
            episode: 2,
            steps: 9,
            ret: -12.5,
            simulations: 4096,
            deadline_misses: 1,
            last: false,
        };
        actor
            .send(&Heartbeat {
                actor: L,
                pid: 1,
                seq: 0,
            })
            .expect("sends");
        actor.send(&done).expect("sends");
        let first = rx.blocking_recv().expect("an input");
        assert_eq!(first, Input::EpisodeDone(episode_status(&done)));
        let second = rx.blocking_recv().expect("an input");
        assert_eq!(second, Input::HeartbeatMissed(L));
        quit.store(true, Ordering::Relaxed);
        monitor.join().expect("joins").expect("no transport error");
        assert!(rx.try_recv().is_err(), "a silence is reported once");
    }
}
