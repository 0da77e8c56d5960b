use super::*;
use crate::logging::capture::json_of;
use crate::supervisor::policy::Reason;

/// The JSON lines a console writes for `records` (pids: world 100, planner 101).
fn logged(records: &[Record]) -> Vec<serde_json::Value> {
    json_of(|| {
        let mut console = Console::new(Episodes::Count(5));
        let spawned = [(Actor::World, 100), (Actor::Planner, 101)];
        for (actor, pid) in spawned {
            let spawn = Record::Spawned {
                actor,
                pid: Some(pid),
            };
            console.record(Duration::ZERO, &spawn);
        }
        for record in records {
            console.record(Duration::from_secs(1), record);
        }
    })
    .into_iter()
    .skip(2)
    .collect()
}

fn exited(actor: Actor, exit: Exit, error: Option<&str>) -> Record {
    Record::Exited {
        actor,
        exit,
        error: error.map(str::to_owned),
    }
}

#[test]
fn a_crash_and_its_restart_are_one_warn_line_with_the_cause() {
    let lines = logged(&[
        exited(Actor::Planner, Exit::Signal(9), None),
        Record::RestartScheduled {
            actor: Actor::Planner,
            after: Duration::from_millis(250),
        },
    ]);
    assert_eq!(lines.len(), 1, "{lines:?}");
    let line = &lines[0];
    assert_eq!(line["level"], "WARN");
    assert_eq!(line["message"], "restarting");
    assert_eq!(line["actor"], "planner");
    assert_eq!(line["pid"], 101);
    assert_eq!(line["cause"], "killed by SIGKILL");
    assert_eq!(line["after"], "250ms");
}

#[test]
fn the_last_error_line_goes_with_the_cause() {
    let lines = logged(&[
        exited(
            Actor::World,
            Exit::Code(1),
            Some("the world actor: bad frame"),
        ),
        Record::RestartScheduled {
            actor: Actor::World,
            after: Duration::from_millis(500),
        },
    ]);
    assert_eq!(lines.len(), 1, "{lines:?}");
    assert_eq!(lines[0]["cause"], "exit status 1");
    assert_eq!(lines[0]["error"], "the world actor: bad frame");
    assert_eq!(lines[0]["pid"], 100);
}

#[test]
fn an_exit_no_restart_mends_is_a_warn_line_then_the_escalation() {
    let reason = Reason::Permanent {
        actor: Actor::World,
    };
    let lines = logged(&[
        exited(Actor::World, Exit::Code(65), Some("journal damaged")),
        Record::Escalated { reason },
    ]);
    let levels: Vec<&str> = lines.iter().filter_map(|l| l["level"].as_str()).collect();
    assert_eq!(levels, ["WARN", "ERROR"], "{lines:?}");
    assert_eq!(lines[0]["message"], "exited, not restarted");
    assert_eq!(lines[0]["cause"], "exit status 65 (damaged stored data)");
    assert_eq!(lines[0]["error"], "journal damaged");
}

#[test]
fn a_clean_exit_and_the_stop_sequence_stay_info() {
    let lines = logged(&[
        exited(Actor::World, Exit::Code(0), None),
        Record::Stopping {
            order: vec![Actor::Planner],
        },
        Record::Terminating {
            actor: Actor::Planner,
        },
        exited(Actor::Planner, Exit::Code(143), None),
    ]);
    assert!(lines.iter().all(|l| l["level"] == "INFO"), "{lines:?}");
    assert_eq!(lines.len(), 4);
    assert_eq!(lines[0]["message"], "exited");
    assert_eq!(lines[3]["cause"], "exit status 143 (stopped by SIGTERM)");
}

#[test]
fn a_crash_while_stopping_is_a_warning_at_once() {
    let lines = logged(&[
        Record::Stopping {
            order: vec![Actor::Planner],
        },
        exited(Actor::World, Exit::Signal(11), Some("oops")),
    ]);
    assert_eq!(lines.len(), 2, "{lines:?}");
    assert_eq!(lines[1]["level"], "WARN");
    assert_eq!(lines[1]["cause"], "killed by SIGSEGV");
}

#[test]
fn signals_are_named_and_unknown_ones_numbered() {
    assert_eq!(signal_name(9), Some("SIGKILL"));
    assert_eq!(signal_name(15), Some("SIGTERM"));
    assert_eq!(signal_name(6), Some("SIGABRT"));
    assert_eq!(signal_name(31), Some("SIGSYS"));
    assert_eq!(signal_name(0), None);
    assert_eq!(signal_name(40), None);
    assert_eq!(cause(Exit::Signal(40)), "killed by signal 40");
    assert_eq!(
        cause(Exit::Code(74)),
        "exit status 74 (a full or unwritable store)"
    );
    assert_eq!(cause(Exit::Lost), "status lost");
}

#[test]
fn status_lines_count_episodes_from_one() {
    let status = EpisodeStatus {
        episode: 2,
        steps: 14,
        ret: -12.5,
        simulations: 14336,
        deadline_misses: 0,
        belief_digest: 0,
        last: false,
    };
    assert_eq!(
        status_line(&status, Episodes::Count(5), 1),
        "episode 3/5: return -12.50, 14 steps, 14336 planner simulations, 0 deadline miss(es), 1 restart(s)"
    );
}
