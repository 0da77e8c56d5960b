//! Table tests of the policy: each scenario is a sequence of `(time, event, decisions)` rows.

use std::time::Duration;

use super::*;
use Actor::{Controller as C, Learner as L, World as W};
use Decision::{Ignore, Kill, StopAll, Terminate};
use Event::{HeartbeatMissed, NoProgress, StopRequested, Tick};

/// max 2 restarts in 10 s, backoff 100 ms doubling to 400 ms, stable after 5 s, grace 1 s.
fn settings() -> SupervisorSettings {
    SupervisorSettings {
        max_restarts: 2,
        window: Duration::from_secs(10),
        backoff_initial: ms(100),
        backoff_max: ms(400),
        stable: Duration::from_secs(5),
        heartbeat_timeout: Duration::from_secs(3),
        progress_timeout: Duration::from_secs(60),
        grace: Duration::from_secs(1),
    }
}

fn ms(ms: u64) -> Duration {
    Duration::from_millis(ms)
}

fn started(actor: Actor) -> Event {
    Event::Started { actor }
}

fn ready(actor: Actor) -> Event {
    Event::Ready { actor }
}

fn exited(actor: Actor, exit: Exit) -> Event {
    Event::ChildExited { actor, exit }
}

fn crash(actor: Actor) -> Event {
    exited(actor, Exit::Code(3))
}

fn restart(actor: Actor, after_ms: u64) -> Decision {
    Decision::Restart {
        actor,
        after: ms(after_ms),
    }
}

fn exit(outcome: Outcome) -> Decision {
    Decision::Exit { outcome }
}

fn intensity(actor: Actor, restarts: u32, exit: Exit) -> Reason {
    Reason::RestartIntensity {
        actor,
        restarts,
        window: Duration::from_secs(10),
        exit,
    }
}

type Row = (u64, Event, Vec<Decision>);

struct Scenario {
    name: &'static str,
    settings: SupervisorSettings,
    start: Vec<Actor>,
    rows: Vec<Row>,
}

fn scenario(name: &'static str, start: &[Actor], rows: Vec<Row>) -> Scenario {
    Scenario {
        name,
        settings: settings(),
        start: start.to_vec(),
        rows,
    }
}

fn run(scenario: &Scenario) {
    let mut policy = Policy::new(&scenario.settings, &scenario.start);
    for (i, (at, event, expected)) in scenario.rows.iter().enumerate() {
        let got = policy.decide(ms(*at), *event);
        assert_eq!(
            &got, expected,
            "scenario '{}', row {i}: {event:?} at {at} ms",
            scenario.name
        );
    }
}

#[test]
fn decision_table() {
    let roomy = SupervisorSettings {
        max_restarts: 10,
        ..settings()
    };
    let strict = SupervisorSettings {
        max_restarts: 0,
        ..settings()
    };
    let scenarios = vec![
        Scenario {
            settings: roomy.clone(),
            ..scenario(
                "backoff doubles per quick crash and is capped",
                &[W],
                vec![
                    (0, started(W), vec![Ignore]),
                    (10, crash(W), vec![restart(W, 100)]),
                    (110, started(W), vec![Ignore]),
                    (120, exited(W, Exit::Signal(9)), vec![restart(W, 200)]),
                    (320, started(W), vec![Ignore]),
                    (330, crash(W), vec![restart(W, 400)]),
                    (730, started(W), vec![Ignore]),
                    (740, crash(W), vec![restart(W, 400)]),
                ],
            )
        },
        Scenario {
            settings: roomy.clone(),
            ..scenario(
                "a process killed after it came up is replaced after the initial backoff every time; one killed before, or as hung, doubles it",
                &[L],
                vec![
                    (0, started(L), vec![Ignore]),
                    (50, ready(L), vec![Ignore]),
                    (300, exited(L, Exit::Signal(9)), vec![restart(L, 100)]),
                    (400, started(L), vec![Ignore]),
                    (450, ready(L), vec![Ignore]),
                    (600, exited(L, Exit::Signal(9)), vec![restart(L, 100)]),
                    (700, started(L), vec![Ignore]),
                    // Dies before its first heartbeat: a start-up crash, the streak grows.
                    (710, crash(L), vec![restart(L, 200)]),
                    (910, started(L), vec![Ignore]),
                    (920, crash(L), vec![restart(L, 400)]),
                    (1_320, started(L), vec![Ignore]),
                    (1_400, ready(L), vec![Ignore]),
                    (4_400, HeartbeatMissed { actor: L }, vec![Kill { actor: L }]),
                    // Came up, then hung: killed as hung, not reset.
                    (4_410, exited(L, Exit::Signal(9)), vec![restart(L, 400)]),
                    (4_810, started(L), vec![Ignore]),
                    (4_900, ready(L), vec![Ignore]),
                    (5_000, exited(L, Exit::Signal(9)), vec![restart(L, 100)]),
                ],
            )
        },
        scenario(
            "a third crash within the window escalates and stops the others",
            &[W, C, L],
            vec![
                (0, started(W), vec![Ignore]),
                (0, started(C), vec![Ignore]),
                (0, started(L), vec![Ignore]),
                (10, crash(C), vec![restart(C, 100)]),
                (110, started(C), vec![Ignore]),
                (120, crash(C), vec![restart(C, 200)]),
                (320, started(C), vec![Ignore]),
                (
                    330,
                    exited(C, Exit::Signal(11)),
                    vec![
                        Decision::Escalate {
                            reason: intensity(C, 2, Exit::Signal(11)),
                        },
                        StopAll { order: vec![L, W] },
                        Terminate { actor: L },
                    ],
                ),
                (340, exited(L, Exit::Code(0)), vec![Terminate { actor: W }]),
                (
                    350,
                    exited(W, Exit::Code(0)),
                    vec![exit(Outcome::Failed(intensity(C, 2, Exit::Signal(11))))],
                ),
            ],
        ),
        scenario(
            "crashes further apart than the window never escalate; stable runs reset backoff",
            &[W],
            vec![
                (0, started(W), vec![Ignore]),
                (6_000, crash(W), vec![restart(W, 100)]),
                (6_100, started(W), vec![Ignore]),
                (6_200, crash(W), vec![restart(W, 200)]),
                (6_400, started(W), vec![Ignore]),
                // Up 10 s: stable, and both earlier restarts have left the window.
                (16_400, crash(W), vec![restart(W, 100)]),
                (16_500, started(W), vec![Ignore]),
                (27_000, crash(W), vec![restart(W, 100)]),
            ],
        ),
        scenario(
            "the window counts restarts, not backoff: a stable actor still escalates",
            &[W],
            vec![
                (0, started(W), vec![Ignore]),
                (100, crash(W), vec![restart(W, 100)]),
                (200, started(W), vec![Ignore]),
                (5_300, crash(W), vec![restart(W, 100)]),
                (5_400, started(W), vec![Ignore]),
                (
                    9_000,
                    crash(W),
                    vec![
                        Decision::Escalate {
                            reason: intensity(W, 2, Exit::Code(3)),
                        },
                        StopAll { order: vec![] },
                        exit(Outcome::Failed(intensity(W, 2, Exit::Code(3)))),
                    ],
                ),
            ],
        ),
        Scenario {
            settings: strict,
            ..scenario(
                "max_restarts = 0: the first crash escalates",
                &[W],
                vec![
                    (0, started(W), vec![Ignore]),
                    (
                        5,
                        crash(W),
                        vec![
                            Decision::Escalate {
                                reason: intensity(W, 0, Exit::Code(3)),
                            },
                            StopAll { order: vec![] },
                            exit(Outcome::Failed(intensity(W, 0, Exit::Code(3)))),
                        ],
                    ),
                ],
            )
        },
        scenario(
            "stop: reverse start order, one at a time, SIGKILL after the grace period",
            &[W, C, L],
            vec![
                (0, started(W), vec![Ignore]),
                (0, started(C), vec![Ignore]),
                (0, started(L), vec![Ignore]),
                (
                    100,
                    StopRequested,
                    vec![
                        StopAll {
                            order: vec![L, C, W],
                        },
                        Terminate { actor: L },
                    ],
                ),
                (150, StopRequested, vec![Ignore]),
                (
                    200,
                    exited(L, Exit::Signal(15)),
                    vec![Terminate { actor: C }],
                ),
                (1_199, Tick, vec![Ignore]),
                (1_200, Tick, vec![Kill { actor: C }]),
                (1_300, Tick, vec![Ignore]),
                (
                    1_300,
                    exited(C, Exit::Signal(9)),
                    vec![Terminate { actor: W }],
                ),
                (
                    1_400,
                    exited(W, Exit::Code(0)),
                    vec![exit(Outcome::Stopped)],
                ),
            ],
        ),
        scenario(
            "an actor exiting 0 completes the run",
            &[W, C, L],
            vec![
                (0, started(W), vec![Ignore]),
                (0, started(C), vec![Ignore]),
                (0, started(L), vec![Ignore]),
                (
                    500,
                    exited(L, Exit::Code(0)),
                    vec![StopAll { order: vec![C, W] }, Terminate { actor: C }],
                ),
                (510, exited(C, Exit::Code(0)), vec![Terminate { actor: W }]),
                (
                    520,
                    exited(W, Exit::Code(0)),
                    vec![exit(Outcome::Completed { by: L })],
                ),
            ],
        ),
        scenario(
            "a learner that reported the last episode is told to go; its exit 0 completes the run",
            &[W, L],
            vec![
                (0, started(W), vec![Ignore]),
                (0, started(L), vec![Ignore]),
                (
                    500,
                    Event::RunReported { actor: L },
                    vec![Terminate { actor: L }],
                ),
                (
                    510,
                    exited(L, Exit::Code(0)),
                    vec![StopAll { order: vec![W] }, Terminate { actor: W }],
                ),
                (
                    520,
                    exited(W, Exit::Code(0)),
                    vec![exit(Outcome::Completed { by: L })],
                ),
            ],
        ),
        scenario(
            "a run report of an actor that is not running, or while stopping, is ignored",
            &[W, L],
            vec![
                (0, started(W), vec![Ignore]),
                (100, Event::RunReported { actor: L }, vec![Ignore]),
                (0, started(L), vec![Ignore]),
                (
                    200,
                    StopRequested,
                    vec![StopAll { order: vec![L, W] }, Terminate { actor: L }],
                ),
                (300, Event::RunReported { actor: L }, vec![Ignore]),
            ],
        ),
        scenario(
            "a missed heartbeat kills; the exit is a crash even with status 0",
            &[W, C],
            vec![
                (0, started(W), vec![Ignore]),
                (0, started(C), vec![Ignore]),
                (100, HeartbeatMissed { actor: C }, vec![Kill { actor: C }]),
                (110, HeartbeatMissed { actor: C }, vec![Ignore]),
                (120, exited(C, Exit::Signal(9)), vec![restart(C, 100)]),
                (130, HeartbeatMissed { actor: C }, vec![Ignore]),
                (220, started(C), vec![Ignore]),
                (300, HeartbeatMissed { actor: C }, vec![Kill { actor: C }]),
                (310, exited(C, Exit::Code(0)), vec![restart(C, 200)]),
            ],
        ),
        scenario(
            "damaged stored data (exit 65) escalates at once, without a restart",
            &[W, L],
            vec![
                (0, started(W), vec![Ignore]),
                (0, started(L), vec![Ignore]),
                (
                    50,
                    exited(L, Exit::Code(65)),
                    vec![
                        Decision::Escalate {
                            reason: Reason::Permanent { actor: L },
                        },
                        StopAll { order: vec![W] },
                        Terminate { actor: W },
                    ],
                ),
                (
                    60,
                    exited(W, Exit::Signal(15)),
                    vec![exit(Outcome::Failed(Reason::Permanent { actor: L }))],
                ),
            ],
        ),
        scenario(
            "a full or unwritable store (exit 74) stops the run at once, without a restart",
            &[W, C, L],
            vec![
                (0, started(W), vec![Ignore]),
                (0, started(C), vec![Ignore]),
                (0, started(L), vec![Ignore]),
                (
                    40,
                    exited(L, Exit::Code(74)),
                    vec![
                        Decision::Escalate {
                            reason: Reason::Storage { actor: L },
                        },
                        StopAll { order: vec![C, W] },
                        Terminate { actor: C },
                    ],
                ),
                (
                    45,
                    exited(C, Exit::Signal(15)),
                    vec![Terminate { actor: W }],
                ),
                (
                    50,
                    exited(W, Exit::Code(143)),
                    vec![exit(Outcome::Failed(Reason::Storage { actor: L }))],
                ),
            ],
        ),
        scenario(
            "a storage exit of an actor killed as hung is a crash: it is restarted",
            &[W],
            vec![
                (0, started(W), vec![Ignore]),
                (100, HeartbeatMissed { actor: W }, vec![Kill { actor: W }]),
                (110, exited(W, Exit::Code(74)), vec![restart(W, 100)]),
            ],
        ),
        scenario(
            "no progress kills the learner; repeated stalls escalate as crashes",
            &[W, L],
            vec![
                (0, started(W), vec![Ignore]),
                (0, started(L), vec![Ignore]),
                (60_001, NoProgress { actor: L }, vec![Kill { actor: L }]),
                (60_002, NoProgress { actor: L }, vec![Ignore]),
                (60_010, exited(L, Exit::Signal(9)), vec![restart(L, 100)]),
                (60_020, NoProgress { actor: L }, vec![Ignore]),
                (60_110, started(L), vec![Ignore]),
                (61_000, NoProgress { actor: L }, vec![Kill { actor: L }]),
                (61_010, exited(L, Exit::Signal(9)), vec![restart(L, 200)]),
                (61_210, started(L), vec![Ignore]),
                (62_000, NoProgress { actor: L }, vec![Kill { actor: L }]),
                (
                    62_010,
                    exited(L, Exit::Signal(9)),
                    vec![
                        Decision::Escalate {
                            reason: intensity(L, 2, Exit::Signal(9)),
                        },
                        StopAll { order: vec![W] },
                        Terminate { actor: W },
                    ],
                ),
                (62_020, NoProgress { actor: L }, vec![Ignore]),
            ],
        ),
        scenario(
            "stopping skips actors in backoff and actors that died meanwhile",
            &[W, C, L],
            vec![
                (0, started(W), vec![Ignore]),
                (0, started(C), vec![Ignore]),
                (0, started(L), vec![Ignore]),
                (10, crash(W), vec![restart(W, 100)]),
                (
                    20,
                    StopRequested,
                    vec![StopAll { order: vec![L, C] }, Terminate { actor: L }],
                ),
                (30, crash(C), vec![Ignore]),
                (40, exited(L, Exit::Code(0)), vec![exit(Outcome::Stopped)]),
                (50, crash(C), vec![Ignore]),
                (60, Tick, vec![Ignore]),
            ],
        ),
        scenario(
            "a missed heartbeat of the actor being terminated kills it at once",
            &[W, C],
            vec![
                (0, started(W), vec![Ignore]),
                (0, started(C), vec![Ignore]),
                (
                    10,
                    StopRequested,
                    vec![StopAll { order: vec![C, W] }, Terminate { actor: C }],
                ),
                (20, HeartbeatMissed { actor: W }, vec![Ignore]),
                (30, HeartbeatMissed { actor: C }, vec![Kill { actor: C }]),
                (2_000, Tick, vec![Ignore]),
                (
                    2_010,
                    exited(C, Exit::Signal(9)),
                    vec![Terminate { actor: W }],
                ),
                (3_010, Tick, vec![Kill { actor: W }]),
                (
                    3_020,
                    exited(W, Exit::Signal(9)),
                    vec![exit(Outcome::Stopped)],
                ),
            ],
        ),
        scenario(
            "spawn failures count as crashes",
            &[W],
            vec![
                (0, exited(W, Exit::SpawnFailed), vec![restart(W, 100)]),
                (100, exited(W, Exit::SpawnFailed), vec![restart(W, 200)]),
                (
                    300,
                    exited(W, Exit::SpawnFailed),
                    vec![
                        Decision::Escalate {
                            reason: intensity(W, 2, Exit::SpawnFailed),
                        },
                        StopAll { order: vec![] },
                        exit(Outcome::Failed(intensity(W, 2, Exit::SpawnFailed))),
                    ],
                ),
            ],
        ),
        scenario(
            "spurious events are ignored",
            &[W],
            vec![
                (0, crash(W), vec![Ignore]),
                (0, HeartbeatMissed { actor: W }, vec![Ignore]),
                (0, started(L), vec![Ignore]),
                (0, crash(L), vec![Ignore]),
                (0, Tick, vec![Ignore]),
                (0, started(W), vec![Ignore]),
                (10, crash(W), vec![restart(W, 100)]),
                (20, crash(W), vec![Ignore]),
            ],
        ),
        scenario(
            "stop before anything started exits at once",
            &[W, C],
            vec![
                (
                    0,
                    StopRequested,
                    vec![StopAll { order: vec![] }, exit(Outcome::Stopped)],
                ),
                (1, StopRequested, vec![Ignore]),
                (2, crash(W), vec![Ignore]),
            ],
        ),
        scenario(
            "a process appearing during stopping is stopped next",
            &[W, C],
            vec![
                (0, started(W), vec![Ignore]),
                (0, started(C), vec![Ignore]),
                (10, crash(W), vec![restart(W, 100)]),
                (
                    20,
                    StopRequested,
                    vec![StopAll { order: vec![C] }, Terminate { actor: C }],
                ),
                (30, started(W), vec![Ignore]),
                (
                    40,
                    exited(C, Exit::Signal(15)),
                    vec![Terminate { actor: W }],
                ),
                (
                    50,
                    exited(W, Exit::Signal(15)),
                    vec![exit(Outcome::Stopped)],
                ),
            ],
        ),
    ];
    for s in &scenarios {
        run(s);
    }
}

#[test]
fn grace_deadline_is_announced_only_while_waiting_for_a_terminated_actor() {
    let mut policy = Policy::new(&settings(), &[W, C]);
    assert_eq!(policy.next_deadline(), None);
    policy.decide(ms(0), started(W));
    policy.decide(ms(0), started(C));
    assert_eq!(policy.next_deadline(), None);
    policy.decide(ms(500), StopRequested);
    assert_eq!(policy.next_deadline(), Some(ms(1_500)));
    policy.decide(ms(1_500), Tick);
    assert_eq!(
        policy.next_deadline(),
        None,
        "killed: nothing more to wait for"
    );
    policy.decide(ms(1_600), exited(C, Exit::Signal(9)));
    assert_eq!(policy.next_deadline(), Some(ms(2_600)));
    assert_eq!(policy.outcome(), None);
    policy.decide(ms(1_700), exited(W, Exit::Signal(15)));
    assert_eq!(policy.outcome(), Some(Outcome::Stopped));
}

#[test]
fn start_order_drops_duplicates() {
    let policy = Policy::new(&settings(), &[W, C, W, L]);
    assert_eq!(policy.start_order(), vec![W, C, L]);
}

#[test]
fn outcomes_map_to_exit_codes_and_reasons_read_well() {
    let reason = intensity(C, 2, Exit::Signal(11));
    assert_eq!(Outcome::Stopped.exit_code(), 0);
    assert_eq!(Outcome::Completed { by: L }.exit_code(), 0);
    assert_eq!(Outcome::Failed(reason).exit_code(), 1);
    assert_eq!(
        reason.to_string(),
        "controller crashed (signal 11) after 2 restart(s) within 10 s"
    );
    assert_eq!(
        Outcome::Failed(Reason::Permanent { actor: L }).exit_code(),
        65
    );
    let storage = Reason::Storage { actor: L };
    assert_eq!(Outcome::Failed(storage).exit_code(), 74);
    assert!(
        storage
            .to_string()
            .starts_with("learner cannot write its stored data"),
        "{storage}"
    );
}
