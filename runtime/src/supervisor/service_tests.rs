use super::*;
use crate::supervisor::input::EpisodeStatus;
use crate::supervisor::status::RunInfo;
use crate::wire::Actor;
use std::os::unix::net::UnixDatagram;

#[test]
fn preparing_says_the_start_and_the_end_of_a_training_at_once_and_epochs_throttled() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let path = dir.path().join("notify");
    let listener = UnixDatagram::bind(&path).expect("bound");
    let notifier = Notifier::to(super::super::notify::NotifyAddress::Path(path));
    let run = RunInfo {
        out: "/out".into(),
        domain: "otd".into(),
        seed: 0,
        episodes: Some(2),
    };
    let shared = SharedStatus::new(StatusModel::new(run, &[Actor::World], 0), Instant::now());
    let preparing = Preparing::new(shared.clone(), notifier);
    preparing.started(2, 10);
    for _ in 0..40 {
        preparing.epoch();
    }
    preparing.ready("trained");
    let sent = received(&listener);
    let extend = "\nEXTEND_TIMEOUT_USEC=30000000";
    assert_eq!(
        sent,
        [
            format!(
                "STATUS=preparing the prior: a cached one, or 2 member(s) x 10 epoch(s) to train{extend}"
            ),
            format!("STATUS=prior trained{extend}"),
        ],
        "epochs within 5 s of the start are held back"
    );
    assert_eq!(
        shared.snapshot(None).preparing.as_deref(),
        Some("prior trained")
    );
}

#[test]
fn training_lines_count_members_and_epochs() {
    assert_eq!(
        training_line(6, 150, 0),
        "training the prior: member 1/6, epoch 0/150"
    );
    assert_eq!(
        training_line(6, 150, 301),
        "training the prior: member 2/6, epoch 0/150"
    );
    assert_eq!(
        training_line(6, 150, 1799),
        "training the prior: member 6/6, epoch 149/150"
    );
    assert_eq!(
        training_line(6, 150, 1800),
        "training the prior: member 6/6, epoch 150/150"
    );
}

/// Everything an observer sent, one datagram per entry.
fn received(listener: &UnixDatagram) -> Vec<String> {
    listener.set_nonblocking(true).expect("non-blocking");
    let mut buf = [0; 4096];
    let mut all = Vec::new();
    while let Ok(n) = listener.recv(&mut buf) {
        all.push(String::from_utf8_lossy(&buf[..n]).into_owned());
    }
    all
}

struct Nothing;
impl Observer for Nothing {
    fn record(&mut self, _: Duration, _: &Record) {}
}

#[test]
fn the_sequence_is_starting_ready_status_and_stopping_last() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let path = dir.path().join("notify");
    let listener = UnixDatagram::bind(&path).expect("bound");
    let notifier = Notifier::to(super::super::notify::NotifyAddress::Path(path));
    let run = RunInfo {
        out: "/out".into(),
        domain: "otd".into(),
        seed: 0,
        episodes: Some(2),
    };
    let shared = SharedStatus::new(
        StatusModel::new(run, &[Actor::World, Actor::Learner], 0),
        Instant::now(),
    );
    let watchdog = Some((Duration::from_secs(1), Duration::from_secs(3)));
    let mut o = ServiceObserver::new(Nothing, shared.clone(), notifier, watchdog, Some(12));
    let ms = Duration::from_millis;
    for (i, actor) in [Actor::World, Actor::Learner].into_iter().enumerate() {
        let pid = i as u32 + 1;
        o.record(
            ms(0),
            &Record::Spawned {
                actor,
                pid: Some(pid),
            },
        );
        o.input(ms(100), &Input::Heartbeat { actor, pid });
        o.record(
            ms(100),
            &Record::Ready {
                actor,
                pid,
                after: ms(100),
            },
        );
    }
    o.input(
        ms(200),
        &Input::Progress {
            episode: 0,
            step: 0,
        },
    );
    let done = |episode| Record::EpisodeDone {
        status: EpisodeStatus {
            episode,
            steps: 3,
            ret: 1.0,
            simulations: 1,
            deadline_misses: 1,
            belief_digest: 5,
            last: false,
        },
        restarts: 0,
    };
    o.input(
        ms(1500),
        &Input::Progress {
            episode: 1,
            step: 0,
        },
    );
    o.record(ms(1500), &done(0));
    o.record(
        ms(1600),
        &Record::RestartScheduled {
            actor: Actor::World,
            after: ms(10),
        },
    );
    o.input(
        ms(2700),
        &Input::Heartbeat {
            actor: Actor::Learner,
            pid: 2,
        },
    );
    o.record(ms(3000), &Record::Stopping { order: vec![] });
    o.input(
        ms(4500),
        &Input::Heartbeat {
            actor: Actor::Learner,
            pid: 2,
        },
    );
    let sent = received(&listener);
    let first = &sent[0];
    assert!(
        first.starts_with(
            "STATUS=starting: 0/2 actor(s) up; the learner loads its belief (replaying up to 12"
        ) && first.contains("EXTEND_TIMEOUT_USEC=30000000"),
        "{sent:#?}"
    );
    let ready = sent
        .iter()
        .position(|m| m.starts_with("READY=1"))
        .expect("READY=1");
    assert!(
        sent[ready].contains("STATUS=episode 1/2 step 0"),
        "{sent:#?}"
    );
    assert!(
        sent.contains(&"STATUS=episode 2/2 step 0, 0 restart(s), 1 deadline miss(es)".to_owned()),
        "{sent:#?}"
    );
    // The restart 100 ms later is held back, then goes out with the next input.
    assert!(
        sent.contains(&"STATUS=episode 2/2 step 0, 1 restart(s), 1 deadline miss(es)".to_owned()),
        "{sent:#?}"
    );
    assert_eq!(
        sent.last().map(String::as_str),
        Some("STOPPING=1\nSTATUS=stopping: episode 2/2 step 0, 1 restart(s), 1 deadline miss(es)")
    );
    let pings = sent.iter().filter(|m| *m == "WATCHDOG=1").count();
    assert_eq!(pings, 3, "at 0 (first), 1500 and 2700: {sent:#?}");
    assert!(shared.snapshot(None).ready);
}

#[test]
fn without_systemd_the_status_is_still_folded() {
    let run = RunInfo {
        out: "/out".into(),
        domain: "otd".into(),
        seed: 0,
        episodes: None,
    };
    let shared = SharedStatus::new(StatusModel::new(run, &[Actor::World], 0), Instant::now());
    let mut o = ServiceObserver::new(Nothing, shared.clone(), None, None, None);
    o.record(
        Duration::ZERO,
        &Record::Spawned {
            actor: Actor::World,
            pid: Some(4),
        },
    );
    assert_eq!(shared.snapshot(None).actors[0].pid, Some(4));
}
