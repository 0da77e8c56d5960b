use super::*;
use crate::supervisor::input::EpisodeStatus;
use crate::supervisor::policy::{Exit, Reason};
use Actor::{Learner, Planner, World};

fn s(secs: u64) -> Duration {
    Duration::from_secs(secs)
}

fn model() -> StatusModel {
    let run = RunInfo {
        out: "/var/lib/robrl/out".into(),
        domain: "otd".into(),
        seed: 3,
        episodes: Some(5),
    };
    StatusModel::new(run, &[World, Planner, Learner], 1)
}

fn start_all(m: &mut StatusModel) {
    m.supervising();
    for (i, actor) in [World, Planner, Learner].into_iter().enumerate() {
        let pid = 100 + i as u32;
        m.record(
            s(0),
            &Record::Spawned {
                actor,
                pid: Some(pid),
            },
        );
        m.record(
            s(1),
            &Record::Ready {
                actor,
                pid,
                after: s(1),
            },
        );
    }
}

fn episode(episode: u64, ret: f64, misses: u32) -> Record {
    Record::EpisodeDone {
        status: EpisodeStatus {
            episode,
            steps: 10,
            ret,
            simulations: 100,
            deadline_misses: misses,
            belief_digest: 0xabc + episode,
            last: false,
        },
        restarts: 0,
    }
}

#[test]
fn ready_needs_every_actor_up_and_the_first_plan_request() {
    let mut m = model();
    assert_eq!(m.phase(), Phase::Preparing);
    start_all(&mut m);
    assert!(!m.ready(), "no plan request yet: the belief may still load");
    assert_eq!(m.phase(), Phase::Starting);
    m.input(&Input::Progress {
        episode: 1,
        step: 0,
    });
    assert!(m.ready());
    assert_eq!(m.phase(), Phase::Running);
    // A restart later does not make it unready.
    m.record(
        s(5),
        &Record::Exited {
            actor: Planner,
            exit: Exit::Signal(9),
            error: None,
        },
    );
    assert!(m.ready());
}

#[test]
fn a_plan_request_before_the_last_actor_is_up_waits_for_it() {
    let mut m = model();
    m.supervising();
    m.record(
        s(0),
        &Record::Spawned {
            actor: World,
            pid: Some(1),
        },
    );
    m.input(&Input::Progress {
        episode: 0,
        step: 0,
    });
    assert!(!m.ready());
}

#[test]
fn a_restart_shows_in_the_row_and_the_total_with_uptime_of_the_new_process() {
    let mut m = model();
    start_all(&mut m);
    m.record(
        s(10),
        &Record::Exited {
            actor: Planner,
            exit: Exit::Signal(9),
            error: None,
        },
    );
    let view = m.view(s(10), 7, s(12), None);
    assert_eq!(view.actors[1].state, ActorState::Stopped);
    assert_eq!(view.actors[1].pid, None);
    m.record(
        s(10),
        &Record::RestartScheduled {
            actor: Planner,
            after: s(1),
        },
    );
    let view = m.view(s(10), 7, s(12), None);
    assert_eq!(
        (view.actors[1].state, view.actors[1].restarts, view.restarts),
        (ActorState::Restarting, 1, 1)
    );
    m.record(
        s(11),
        &Record::Spawned {
            actor: Planner,
            pid: Some(555),
        },
    );
    let view = m.view(s(15), 7, s(17), None);
    let planner = &view.actors[1];
    assert_eq!(planner.name, "planner");
    assert_eq!(
        (planner.pid, planner.state, planner.uptime_s),
        (Some(555), ActorState::Starting, Some(4.0))
    );
    assert_eq!(
        view.actors[0].uptime_s,
        Some(15.0),
        "the world is untouched"
    );
    assert_eq!(view.actors[0].restarts, 0);
}

#[test]
fn a_heartbeat_of_an_earlier_process_does_not_mark_the_new_one_up() {
    let mut m = model();
    start_all(&mut m);
    m.record(
        s(3),
        &Record::Spawned {
            actor: World,
            pid: Some(900),
        },
    );
    m.record(
        s(3),
        &Record::Ready {
            actor: World,
            pid: 100,
            after: s(0),
        },
    );
    assert_eq!(
        m.view(s(3), 1, s(3), None).actors[0].state,
        ActorState::Starting
    );
}

#[test]
fn episodes_keep_the_last_ten_returns_the_sum_of_misses_and_the_last_digest() {
    let mut m = model();
    start_all(&mut m);
    for e in 1..=12 {
        m.record(s(e), &episode(e, e as f64, 1));
    }
    let view = m.view(s(20), 1, s(20), Some(42));
    assert_eq!(
        view.recent_returns,
        (3..=12).map(|e| e as f64).collect::<Vec<_>>()
    );
    assert_eq!(view.deadline_misses, 12);
    assert_eq!(view.episodes_done, 13);
    assert_eq!(view.belief_digest.as_deref(), Some("0000000000000ac8"));
    assert_eq!(view.snapshot_records, Some(42));
}

#[test]
fn episodes_done_starts_at_the_journal_taken_up() {
    let m = model();
    assert_eq!(m.view(s(0), 1, s(0), None).episodes_done, 1);
}

#[test]
fn escalation_stopping_and_finish_show_in_the_phase() {
    let mut m = model();
    start_all(&mut m);
    let reason = Reason::Storage { actor: Learner };
    m.record(s(4), &Record::Escalated { reason });
    m.record(
        s(4),
        &Record::Stopping {
            order: vec![Learner, Planner, World],
        },
    );
    let view = m.view(s(4), 1, s(4), None);
    assert_eq!(view.phase, Phase::Stopping);
    assert_eq!(view.last_escalation, Some(reason.to_string()));
    m.record(
        s(5),
        &Record::Finished {
            outcome: crate::supervisor::Outcome::Failed(reason),
        },
    );
    assert_eq!(m.phase(), Phase::Finished);
}

#[test]
fn the_json_names_states_in_lowercase_and_reads_back() {
    let mut m = model();
    start_all(&mut m);
    m.input(&Input::Progress {
        episode: 2,
        step: 4,
    });
    let view = m.view(s(2), 9, s(3), None);
    let json = serde_json::to_value(&view).expect("serializes");
    assert_eq!(json["actors"][0]["state"], "up");
    assert_eq!(json["phase"], "running");
    assert_eq!(
        (json["episode"].as_u64(), json["step"].as_u64()),
        (Some(2), Some(4))
    );
    let back: ServiceStatus = serde_json::from_value(json).expect("reads back");
    assert_eq!(back, view);
    let table = render(&view);
    assert!(table.contains("episode 3 step 4"), "{table}");
    assert!(table.contains("planner"), "{table}");
    assert!(table.contains(", running, ready\n"), "{table}");
    assert!(table.contains("no belief snapshot yet"), "{table}");
}
