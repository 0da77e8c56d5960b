//! Table tests of the pure watches, and the loop over the in-process transport.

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
    let timeout = ms(100);
    /// (watched as (actor, pid, last beat in ms), now in ms, overdue)
    type Row = (&'static [(Actor, u32, u64)], u64, &'static [(Actor, u32)]);
    let table: &[Row] = &[
        (&[], 1_000, &[]),
        (&[(W, 7, 0)], 100, &[]),
        (&[(W, 7, 0)], 101, &[(W, 7)]),
        (&[(W, 7, 0), (C, 8, 50)], 120, &[(W, 7)]),
        (&[(W, 7, 0), (C, 8, 50)], 151, &[(W, 7), (C, 8)]),
        (&[(L, 9, 10), (W, 7, 200)], 250, &[(L, 9)]),
        // A beat "after" now (a clock read late) is never overdue.
        (&[(C, 8, 500)], 300, &[]),
    ];
    for &(watched, now, want) in table {
        let watched: BTreeMap<Actor, Watched> = watched
            .iter()
            .map(|&(a, pid, at)| {
                let w = Watched {
                    pid,
                    last: ms(at),
                    spawned: ms(0),
                    ready: true,
                };
                (a, w)
            })
            .collect();
        assert_eq!(
            overdue(&watched, ms(now), timeout),
            want,
            "{watched:?} at {now}"
        );
    }
}

/// One step of a heartbeat scenario.
#[derive(Clone, Copy, Debug)]
enum Step {
    Spawned(Actor, u32),
    Exited(Actor),
    Beat(Actor, u32, Beat),
    /// Hung at this time: exactly these.
    Hung(&'static [(Actor, u32)]),
}

#[test]
fn heartbeats_are_watched_per_process_from_its_spawn() {
    use Beat::{Counted, First, Ignored};
    const UP_20: Duration = Duration::from_millis(20);
    const UP_50: Duration = Duration::from_millis(50);
    const UP_90: Duration = Duration::from_millis(90);
    use Step::{Beat as B, Exited, Hung, Spawned};
    /// (what the table shows, [(at ms, step)], beats ignored at the end)
    type Row = (&'static str, &'static [(u64, Step)], u64);
    let table: &[Row] = &[
        (
            "a process that never beats is caught after the timeout from its spawn",
            &[
                (0, Spawned(W, 10)),
                (100, Hung(&[])),
                (101, Hung(&[(W, 10)])),
                (5_000, Hung(&[])),
            ],
            0,
        ),
        (
            "an unspawned actor's beat is ignored and never starts a watch",
            &[(0, B(W, 10, Ignored)), (1_000, Hung(&[]))],
            1,
        ),
        (
            "a fresh replacement is not killed for its predecessor's silence; its first beat tells how long it took to come up",
            &[
                (0, Spawned(C, 10)),
                (20, B(C, 10, First { after: UP_20 })),
                (90, Exited(C)),
                (115, Spawned(C, 11)),
                // The predecessor's last beat (20) is 101 ms old: no matter.
                (121, Hung(&[])),
                (215, Hung(&[])),
                (216, Hung(&[(C, 11)])),
            ],
            0,
        ),
        (
            "a replacement spawned while the old process still beats (no exit seen yet)",
            &[
                (0, Spawned(C, 10)),
                (50, Spawned(C, 11)),
                (60, B(C, 10, Ignored)),
                (140, B(C, 10, Ignored)),
                (151, Hung(&[(C, 11)])),
            ],
            2,
        ),
        (
            "counted beats keep the process alive; a silence is reported once",
            &[
                (0, Spawned(L, 10)),
                (90, B(L, 10, First { after: UP_90 })),
                (180, B(L, 10, Counted)),
                (280, Hung(&[])),
                (281, Hung(&[(L, 10)])),
                (290, B(L, 10, Ignored)),
                (500, Hung(&[])),
            ],
            1,
        ),
        (
            "an exited process is no longer watched",
            &[(0, Spawned(W, 10)), (50, Exited(W)), (1_000, Hung(&[]))],
            0,
        ),
        (
            "actors are independent",
            &[
                (0, Spawned(W, 10)),
                (10, Spawned(C, 11)),
                (60, B(C, 11, First { after: UP_50 })),
                (101, Hung(&[(W, 10)])),
                (161, Hung(&[(C, 11)])),
            ],
            0,
        ),
    ];
    for &(what, steps, ignored) in table {
        let mut watch = HeartbeatWatch::new(ms(100));
        for &(at, step) in steps {
            let now = ms(at);
            match step {
                Step::Spawned(actor, pid) => watch.spawned(actor, pid, now),
                Step::Exited(actor) => watch.exited(actor),
                Step::Beat(actor, pid, want) => {
                    assert_eq!(
                        watch.beat(actor, pid, now),
                        want,
                        "{what}: {step:?} at {at}"
                    );
                }
                Step::Hung(want) => {
                    if !want.is_empty() {
                        let due = watch.next_due().expect("something is due");
                        assert!(due <= now, "{what}: due {due:?} after {now:?}");
                    }
                    assert_eq!(watch.hung(now), want, "{what}: at {at}");
                }
            }
        }
        assert_eq!(watch.ignored(), ignored, "{what}: ignored beats");
    }
}

#[test]
fn no_progress_within_the_bound_is_a_stall_reported_once() {
    /// A step of a progress scenario.
    #[derive(Clone, Copy, Debug)]
    enum P {
        Spawned,
        Exited,
        /// Requested (episode, step); is it progress.
        Req(u32, u32, bool),
        /// Stalled at this time: with this last step and this silence (ms).
        Stalled(Option<((u32, u32), u64)>),
        /// Stalled with no step seen: this silence.
        StalledFresh(u64),
    }
    use P::{Exited, Req, Spawned, Stalled, StalledFresh};
    type Row = (&'static str, &'static [(u64, P)]);
    let table: &[Row] = &[
        (
            "steps moving: never stalled",
            &[
                (0, Spawned),
                (500, Req(0, 0, true)),
                (1_400, Req(0, 1, true)),
                (2_300, Req(1, 0, true)),
                (3_300, Stalled(None)),
            ],
        ),
        (
            "a learner that never requests is stalled after the bound from its spawn",
            &[
                (0, Spawned),
                (1_000, Stalled(None)),
                (1_001, StalledFresh(1_001)),
            ],
        ),
        (
            "re-requests of a step already seen are no progress; reported once",
            &[
                (0, Spawned),
                (100, Req(2, 3, true)),
                (600, Req(2, 3, false)),
                (1_000, Req(2, 2, false)),
                (1_100, Stalled(None)),
                (1_101, Stalled(Some(((2, 3), 1_001)))),
                (5_000, Stalled(None)),
            ],
        ),
        (
            "a restarted learner has the bound from its spawn",
            &[
                (0, Spawned),
                (100, Req(0, 4, true)),
                (1_101, Stalled(Some(((0, 4), 1_001)))),
                (1_150, Exited),
                (1_300, Spawned),
                (1_400, Req(0, 4, false)),
                (2_300, Stalled(None)),
                (2_301, Stalled(Some(((0, 4), 1_001)))),
            ],
        ),
        (
            "no learner running: no stall",
            &[(0, Req(0, 0, true)), (10_000, Stalled(None))],
        ),
    ];
    for &(what, steps) in table {
        let mut watch = ProgressWatch::new(ms(1_000));
        for &(at, step) in steps {
            let now = ms(at);
            match step {
                Spawned => watch.spawned(now),
                Exited => watch.exited(),
                Req(episode, s, want) => {
                    assert_eq!(watch.requested((episode, s), now), want, "{what}: {step:?}");
                }
                Stalled(want) => {
                    let want = want.map(|(at, silent)| Stall {
                        at: Some(at),
                        silent: ms(silent),
                    });
                    if want.is_some() {
                        assert!(watch.next_due().is_some_and(|due| due <= now), "{what}");
                    }
                    assert_eq!(watch.stalled(now), want, "{what}: at {at}");
                }
                StalledFresh(silent) => {
                    let want = Stall {
                        at: None,
                        silent: ms(silent),
                    };
                    assert_eq!(watch.stalled(now), Some(want), "{what}: at {at}");
                }
            }
        }
    }
}

#[test]
fn the_loop_forwards_beats_progress_and_episodes() {
    let prefix = RunPrefix::unique("monitor").expect("valid");
    let mut actor = InprocTransport::open(&prefix).expect("opens");
    let (tx, mut rx) = mpsc::unbounded_channel();
    let quit = Arc::new(AtomicBool::new(false));
    let monitor = {
        let (prefix, quit) = (prefix.clone(), Arc::clone(&quit));
        std::thread::spawn(move || {
            let mut t = InprocTransport::open(&prefix)?;
            watch(&mut t, &tx, &quit)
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
        belief_digest: 7,
    };
    let request = PlanRequest {
        run: 1,
        episode: 3,
        step: 0,
        steps_left: 9,
        belief_sent_ns: 0,
    };
    let beat = Heartbeat {
        actor: L,
        pid: 41,
        seq: 0,
    };
    // Sent one kind at a time, so the order of inputs is known.
    actor.send(&beat).expect("sends");
    assert_eq!(
        rx.blocking_recv(),
        Some(Input::Heartbeat { actor: L, pid: 41 })
    );
    actor.send(&done).expect("sends");
    assert_eq!(
        rx.blocking_recv(),
        Some(Input::EpisodeDone(episode_status(&done)))
    );
    actor.send(&request).expect("sends");
    assert_eq!(
        rx.blocking_recv(),
        Some(Input::Progress {
            episode: 3,
            step: 0
        })
    );
    quit.store(true, Ordering::Relaxed);
    monitor.join().expect("joins").expect("no transport error");
    assert!(rx.try_recv().is_err(), "nothing else");
}
