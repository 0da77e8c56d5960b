//! Misbehaving stand-in actors (`/bin/sh -c` scripts) under the real plumbing. The tests assert
//! what the supervisor did and in which order; timeouts only guard against a hang.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::sync::{mpsc, oneshot};
use tokio::task::JoinHandle;

use super::*;
use crate::supervisor::input::EpisodeStatus;
use crate::supervisor::policy::Reason;
use Actor::{Controller, Learner, World};

/// Failure guard only: far above any expected duration.
const GUARD: Duration = Duration::from_secs(60);

/// max 2 restarts in 60 s, backoff 50 ms doubling to 100 ms, grace 300 ms.
fn settings() -> SupervisorSettings {
    SupervisorSettings {
        max_restarts: 2,
        window: Duration::from_secs(60),
        backoff_initial: Duration::from_millis(50),
        backoff_max: Duration::from_millis(100),
        stable: Duration::from_secs(60),
        heartbeat_timeout: Duration::from_secs(5),
        progress_timeout: Duration::from_secs(60),
        grace: Duration::from_millis(300),
    }
}

type Journal = Arc<Mutex<Vec<(Duration, Record)>>>;

struct Recorder(Journal);

impl Observer for Recorder {
    fn record(&mut self, at: Duration, record: &Record) {
        self.0.lock().expect("journal").push((at, record.clone()));
    }
}

/// Stand-in actors: a shell script per actor.
fn scripts(scripts: &[(Actor, String)]) -> impl CommandBuilder + 'static {
    let scripts: BTreeMap<Actor, String> = scripts.iter().cloned().collect();
    move |actor: Actor| {
        let mut command = Command::new("/bin/sh");
        command
            .arg("-c")
            .arg(scripts.get(&actor).map_or("exit 0", String::as_str));
        command
    }
}

struct Harness {
    journal: Journal,
    hooks: Arc<Mutex<Vec<Actor>>>,
    inputs: mpsc::UnboundedSender<Input>,
    stop: Option<oneshot::Sender<()>>,
    task: JoinHandle<Outcome>,
}

fn start(
    settings: &SupervisorSettings,
    order: &[Actor],
    commands: impl CommandBuilder + 'static,
) -> Harness {
    let journal = Journal::default();
    let hooks = Arc::new(Mutex::new(Vec::new()));
    let calls = Arc::clone(&hooks);
    let supervisor = Supervisor::new(settings, order, commands)
        .with_observer(Recorder(Arc::clone(&journal)))
        .with_hook(move |actor: Actor| -> Result<(), HookError> {
            calls.lock().expect("hooks").push(actor);
            Ok(())
        });
    let (inputs, inputs_rx) = mpsc::unbounded_channel();
    let (stop, stop_rx) = oneshot::channel::<()>();
    let task = tokio::spawn(supervisor.run(inputs_rx, async move {
        let _ = stop_rx.await;
    }));
    Harness {
        journal,
        hooks,
        inputs,
        stop: Some(stop),
        task,
    }
}

impl Harness {
    fn stop(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
    }

    async fn outcome(self) -> (Outcome, Vec<(Duration, Record)>) {
        let outcome = tokio::time::timeout(GUARD, self.task)
            .await
            .expect("the supervisor finishes")
            .expect("no panic");
        let journal = self.journal.lock().expect("journal").clone();
        (outcome, journal)
    }

    async fn wait_record(&self, what: &str, matches: impl Fn(&Record) -> bool) {
        let found = tokio::time::timeout(GUARD, async {
            loop {
                if self
                    .journal
                    .lock()
                    .expect("journal")
                    .iter()
                    .any(|(_, r)| matches(r))
                {
                    return;
                }
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        })
        .await;
        assert!(found.is_ok(), "no record: {what}");
    }
}

async fn wait_file(path: &Path) {
    let found = tokio::time::timeout(GUARD, async {
        while !path.exists() {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    })
    .await;
    assert!(found.is_ok(), "{} never appeared", path.display());
}

/// A one-line summary of each record, for order assertions (a first heartbeat's `Ready`
/// left out: when it comes relative to the others depends on the actor's start-up time).
fn brief(journal: &[(Duration, Record)]) -> Vec<String> {
    journal
        .iter()
        .filter(|(_, record)| !matches!(record, Record::Ready { .. }))
        .map(|(_, record)| match record {
            Record::Ready { actor, .. } => format!("ready {actor}"),
            Record::Spawned { actor, .. } => format!("spawned {actor}"),
            Record::SpawnFailed { actor, .. } => format!("spawn failed {actor}"),
            Record::Exited { actor, exit, .. } => format!("exited {actor} {exit}"),
            Record::HeartbeatMissed { actor, .. } => format!("heartbeat missed {actor}"),
            Record::NoProgress { actor, .. } => format!("no progress {actor}"),
            Record::RestartScheduled { actor, after } => {
                format!("restart {actor} after {} ms", after.as_millis())
            }
            Record::BeforeRespawn { actor } => format!("hook {actor}"),
            Record::HookFailed { actor, .. } => format!("hook failed {actor}"),
            Record::Stopping { order } => format!(
                "stopping [{}]",
                order
                    .iter()
                    .map(|a| a.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            Record::Terminating { actor } => format!("SIGTERM {actor}"),
            Record::Killing { actor } => format!("SIGKILL {actor}"),
            Record::Escalated { .. } => "escalated".into(),
            Record::EpisodeDone { status, restarts } => {
                format!("episode {} restarts {restarts}", status.episode)
            }
            Record::Finished { outcome } => format!("finished {outcome:?}"),
        })
        .collect()
}

/// The time of the `n`-th record equal (in brief) to `what`.
fn time_of(journal: &[(Duration, Record)], what: &str, n: usize) -> Duration {
    let briefs = brief(journal);
    let ordered = journal
        .iter()
        .filter(|(_, record)| !matches!(record, Record::Ready { .. }));
    briefs
        .iter()
        .zip(ordered)
        .filter(|(b, _)| b.as_str() == what)
        .nth(n)
        .map(|(_, (at, _))| *at)
        .unwrap_or_else(|| panic!("no record '{what}' #{n} in {briefs:#?}"))
}

fn ready(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!("ready.{name}"))
}

/// Touches `ready.<name>` and then becomes `sleep 100` (same pid, default SIGTERM action).
fn sleeper(dir: &Path, name: &str) -> String {
    format!("touch '{}'; exec sleep 100", ready(dir, name).display())
}

fn tempdir() -> tempfile::TempDir {
    tempfile::tempdir().expect("tempdir")
}

#[tokio::test]
async fn a_crash_loop_is_restarted_with_backoff_then_escalated() {
    let dir = tempdir();
    let harness = start(
        &settings(),
        &[World, Controller],
        scripts(&[
            (World, "exit 3".into()),
            (Controller, sleeper(dir.path(), "c")),
        ]),
    );
    let hooks = Arc::clone(&harness.hooks);
    let (outcome, journal) = harness.outcome().await;
    assert_eq!(
        brief(&journal),
        [
            "spawned world",
            "spawned controller",
            "exited world exit status 3",
            "restart world after 50 ms",
            "hook world",
            "spawned world",
            "exited world exit status 3",
            "restart world after 100 ms",
            "hook world",
            "spawned world",
            "exited world exit status 3",
            "escalated",
            "stopping [controller]",
            "SIGTERM controller",
            "exited controller signal 15",
            "finished Failed(RestartIntensity { actor: World, restarts: 2, window: 60s, exit: Code(3) })",
        ]
    );
    // Backoff is a lower bound on the gap between an exit and the respawn.
    let exit1 = time_of(&journal, "exited world exit status 3", 0);
    let spawn2 = time_of(&journal, "spawned world", 1);
    let exit2 = time_of(&journal, "exited world exit status 3", 1);
    let spawn3 = time_of(&journal, "spawned world", 2);
    assert!(spawn2 - exit1 >= Duration::from_millis(50));
    assert!(spawn3 - exit2 >= Duration::from_millis(100));
    assert_eq!(*hooks.lock().expect("hooks"), [World, World]);
    assert_eq!(outcome.exit_code(), 1);
    assert!(matches!(
        outcome,
        Outcome::Failed(Reason::RestartIntensity { actor: World, .. })
    ));
}

#[tokio::test]
async fn an_actor_ignoring_sigterm_is_killed_after_the_grace_period() {
    let dir = tempdir();
    // `trap ''` ignores SIGTERM, and ignored signals stay ignored across `exec`.
    let stubborn = format!(
        "trap '' TERM; touch '{}'; exec sleep 100",
        ready(dir.path(), "w").display()
    );
    let mut harness = start(&settings(), &[World], scripts(&[(World, stubborn)]));
    wait_file(&ready(dir.path(), "w")).await;
    harness.stop();
    let (outcome, journal) = harness.outcome().await;
    assert_eq!(
        brief(&journal),
        [
            "spawned world",
            "stopping [world]",
            "SIGTERM world",
            "SIGKILL world",
            "exited world signal 9",
            "finished Stopped",
        ]
    );
    let term = time_of(&journal, "SIGTERM world", 0);
    let kill = time_of(&journal, "SIGKILL world", 0);
    assert!(
        kill - term >= settings().grace,
        "killed {:?} after SIGTERM",
        kill - term
    );
    assert_eq!(outcome, Outcome::Stopped);
    assert_eq!(outcome.exit_code(), 0);
}

#[tokio::test]
async fn actors_are_stopped_one_by_one_in_reverse_start_order() {
    let dir = tempdir();
    let d = dir.path();
    let mut harness = start(
        &settings(),
        &[World, Controller, Learner],
        scripts(&[
            (World, sleeper(d, "world")),
            (Controller, sleeper(d, "controller")),
            (Learner, sleeper(d, "learner")),
        ]),
    );
    for name in ["world", "controller", "learner"] {
        wait_file(&ready(d, name)).await;
    }
    harness.stop();
    let (outcome, journal) = harness.outcome().await;
    assert_eq!(
        brief(&journal),
        [
            "spawned world",
            "spawned controller",
            "spawned learner",
            "stopping [learner, controller, world]",
            "SIGTERM learner",
            "exited learner signal 15",
            "SIGTERM controller",
            "exited controller signal 15",
            "SIGTERM world",
            "exited world signal 15",
            "finished Stopped",
        ]
    );
    assert_eq!(outcome, Outcome::Stopped);
}

#[tokio::test]
async fn an_actor_killing_itself_is_restarted_after_the_hook() {
    let dir = tempdir();
    let count = dir.path().join("count");
    let script = format!(
        "n=$(cat '{c}' 2>/dev/null || echo 0); echo $((n + 1)) > '{c}'; \
         if [ \"$n\" -eq 0 ]; then kill -9 $$; fi; {rest}",
        c = count.display(),
        rest = sleeper(dir.path(), "w"),
    );
    let mut harness = start(&settings(), &[World], scripts(&[(World, script)]));
    wait_file(&ready(dir.path(), "w")).await;
    harness.stop();
    let hooks = Arc::clone(&harness.hooks);
    let (outcome, journal) = harness.outcome().await;
    assert_eq!(
        brief(&journal),
        [
            "spawned world",
            "exited world signal 9",
            "restart world after 50 ms",
            "hook world",
            "spawned world",
            "stopping [world]",
            "SIGTERM world",
            "exited world signal 15",
            "finished Stopped",
        ]
    );
    assert_eq!(*hooks.lock().expect("hooks"), [World]);
    assert_eq!(outcome, Outcome::Stopped);
}

#[tokio::test]
async fn a_finished_actor_completes_the_run() {
    let dir = tempdir();
    let harness = start(
        &settings(),
        &[World, Learner],
        scripts(&[
            (World, sleeper(dir.path(), "w")),
            (Learner, "exit 0".into()),
        ]),
    );
    let (outcome, journal) = harness.outcome().await;
    assert_eq!(
        brief(&journal),
        [
            "spawned world",
            "spawned learner",
            "exited learner exit status 0",
            "stopping [world]",
            "SIGTERM world",
            "exited world signal 15",
            "finished Completed { by: Learner }",
        ]
    );
    assert_eq!(outcome, Outcome::Completed { by: Learner });
    assert_eq!(outcome.exit_code(), 0);
}

/// The pids of `actor`'s spawns so far.
fn pids(journal: &Journal, actor: Actor) -> Vec<u32> {
    journal
        .lock()
        .expect("journal")
        .iter()
        .filter_map(|(_, r)| match r {
            Record::Spawned { actor: a, pid } if *a == actor => *pid,
            _ => None,
        })
        .collect()
}

#[tokio::test]
async fn a_silent_process_is_killed_and_a_beating_replacement_is_not() {
    let dir = tempdir();
    let count = dir.path().join("count");
    let script = format!(
        "n=$(cat '{c}' 2>/dev/null || echo 0); echo $((n + 1)) > '{c}'; \
         touch '{d}/ready.'$n; exec sleep 100",
        c = count.display(),
        d = dir.path().display(),
    );
    let timeout = Duration::from_millis(300);
    let settings = SupervisorSettings {
        heartbeat_timeout: timeout,
        ..settings()
    };
    let mut harness = start(&settings, &[Controller], scripts(&[(Controller, script)]));
    let episode = |episode| {
        Input::EpisodeDone(EpisodeStatus {
            episode,
            steps: 10,
            ret: -1.0,
            simulations: 1024,
            deadline_misses: 0,
            belief_digest: 0,
            last: false,
        })
    };
    wait_file(&ready(dir.path(), "0")).await;
    let first = pids(&harness.journal, Controller)[0];
    // One beat, then silence: the old process's last beat is what a name-keyed watch would
    // still hold when its replacement starts.
    let beat = |pid| Input::Heartbeat {
        actor: Controller,
        pid,
    };
    harness.inputs.send(beat(first)).expect("running");
    harness.inputs.send(episode(0)).expect("running");
    wait_file(&ready(dir.path(), "1")).await;
    let second = pids(&harness.journal, Controller)[1];
    // The replacement beats (and the old pid's late beats are ignored) for 4 timeouts.
    for _ in 0..24 {
        harness.inputs.send(beat(second)).expect("running");
        harness.inputs.send(beat(first)).expect("running");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    harness.inputs.send(episode(1)).expect("running");
    harness
        .wait_record(
            "episode 1",
            |r| matches!(r, Record::EpisodeDone { status, .. } if status.episode == 1),
        )
        .await;
    harness.stop();
    let (outcome, journal) = harness.outcome().await;
    assert_eq!(
        brief(&journal),
        [
            "spawned controller",
            "episode 0 restarts 0",
            "heartbeat missed controller",
            "SIGKILL controller",
            "exited controller signal 9",
            "restart controller after 50 ms",
            "hook controller",
            "spawned controller",
            "episode 1 restarts 1",
            "stopping [controller]",
            "SIGTERM controller",
            "exited controller signal 15",
            "finished Stopped",
        ]
    );
    let spawned = time_of(&journal, "spawned controller", 0);
    let missed = time_of(&journal, "heartbeat missed controller", 0);
    assert!(
        missed - spawned > timeout,
        "missed after {:?}",
        missed - spawned
    );
    assert!(
        journal
            .iter()
            .any(|(_, r)| matches!(r, Record::HeartbeatMissed { pid, .. } if *pid == first))
    );
    assert_eq!(outcome, Outcome::Stopped);
}

#[tokio::test]
async fn a_child_that_never_beats_is_killed_after_the_timeout_from_its_spawn() {
    let dir = tempdir();
    let timeout = Duration::from_millis(200);
    let settings = SupervisorSettings {
        heartbeat_timeout: timeout,
        max_restarts: 0,
        ..settings()
    };
    let harness = start(
        &settings,
        &[World, Controller],
        scripts(&[
            (World, sleeper(dir.path(), "w")),
            (Controller, sleeper(dir.path(), "c")),
        ]),
    );
    // The world beats; the controller never does.
    let beats = {
        let inputs = harness.inputs.clone();
        let journal = Arc::clone(&harness.journal);
        tokio::spawn(async move {
            loop {
                for pid in pids(&journal, World) {
                    let _ = inputs.send(Input::Heartbeat { actor: World, pid });
                }
                tokio::time::sleep(Duration::from_millis(40)).await;
            }
        })
    };
    let (outcome, journal) = harness.outcome().await;
    beats.abort();
    assert_eq!(
        brief(&journal),
        [
            "spawned world",
            "spawned controller",
            "heartbeat missed controller",
            "SIGKILL controller",
            "exited controller signal 9",
            "escalated",
            "stopping [world]",
            "SIGTERM world",
            "exited world signal 15",
            "finished Failed(RestartIntensity { actor: Controller, restarts: 0, window: 60s, exit: Signal(9) })",
        ]
    );
    let spawned = time_of(&journal, "spawned controller", 0);
    let missed = time_of(&journal, "heartbeat missed controller", 0);
    assert!(
        missed - spawned > timeout,
        "missed after {:?}",
        missed - spawned
    );
    assert_eq!(outcome.exit_code(), 1);
}

#[tokio::test]
async fn a_learner_without_progress_is_restarted_then_escalated() {
    let dir = tempdir();
    let bound = Duration::from_millis(300);
    let settings = SupervisorSettings {
        progress_timeout: bound,
        heartbeat_timeout: Duration::from_secs(60),
        ..settings()
    };
    let harness = start(
        &settings,
        &[World, Learner],
        scripts(&[
            (World, sleeper(dir.path(), "w")),
            (Learner, "exec sleep 100".into()),
        ]),
    );
    // Steps move for a while, then only re-requests of the last step come.
    for step in 0..4 {
        harness
            .inputs
            .send(Input::Progress { episode: 0, step })
            .expect("running");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let requests = {
        let inputs = harness.inputs.clone();
        tokio::spawn(async move {
            loop {
                let _ = inputs.send(Input::Progress {
                    episode: 0,
                    step: 3,
                });
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        })
    };
    let (outcome, journal) = harness.outcome().await;
    requests.abort();
    assert_eq!(
        brief(&journal),
        [
            "spawned world",
            "spawned learner",
            "no progress learner",
            "SIGKILL learner",
            "exited learner signal 9",
            "restart learner after 50 ms",
            "hook learner",
            "spawned learner",
            "no progress learner",
            "SIGKILL learner",
            "exited learner signal 9",
            "restart learner after 100 ms",
            "hook learner",
            "spawned learner",
            "no progress learner",
            "SIGKILL learner",
            "exited learner signal 9",
            "escalated",
            "stopping [world]",
            "SIGTERM world",
            "exited world signal 15",
            "finished Failed(RestartIntensity { actor: Learner, restarts: 2, window: 60s, exit: Signal(9) })",
        ]
    );
    // The first stall counts from the last new step (3, sent 300 ms after step 0, which may
    // precede the spawn a little), not from the spawn (that would be at about `bound`).
    let spawned = time_of(&journal, "spawned learner", 0);
    let stalled = time_of(&journal, "no progress learner", 0);
    assert!(stalled - spawned > Duration::from_millis(200) + bound);
    // A restarted learner has the bound from its spawn.
    let respawned = time_of(&journal, "spawned learner", 1);
    let again = time_of(&journal, "no progress learner", 1);
    assert!(again - respawned > bound);
    assert_eq!(outcome.exit_code(), 1);
}

#[tokio::test]
async fn an_unspawnable_actor_escalates() {
    let commands = |_actor: Actor| Command::new("/nonexistent/robrl-test-actor");
    let harness = start(&settings(), &[World], commands);
    let (outcome, journal) = harness.outcome().await;
    assert_eq!(
        brief(&journal),
        [
            "spawn failed world",
            "restart world after 50 ms",
            "hook world",
            "spawn failed world",
            "restart world after 100 ms",
            "hook world",
            "spawn failed world",
            "escalated",
            "stopping []",
            "finished Failed(RestartIntensity { actor: World, restarts: 2, window: 60s, exit: SpawnFailed })",
        ]
    );
    assert_eq!(outcome.exit_code(), 1);
}

#[test]
fn actor_command_runs_this_binary_as_the_actor() {
    let command = ActorCommand::new("/usr/bin/robrl", "/run/robrl/config.toml").command(Learner);
    let std = command.as_std();
    assert_eq!(std.get_program(), "/usr/bin/robrl");
    let args: Vec<_> = std.get_args().collect();
    assert_eq!(
        args,
        ["actor", "learner", "--config", "/run/robrl/config.toml"]
    );
    let me = std::process::id().to_string();
    let envs: Vec<_> = std.get_envs().collect();
    assert_eq!(
        envs,
        [(
            std::ffi::OsStr::new(SUPERVISOR_PID_ENV),
            Some(std::ffi::OsStr::new(&me))
        )]
    );
}

#[tokio::test]
async fn a_storage_exit_stops_the_run_at_once_keeping_the_actors_error_line() {
    let line = "disk full writing out/journal.bin: No space left on device (os error 28); free space and run the same command again";
    let learner = format!("echo 'INFO journaling' >&2; echo 'robrl: error: {line}' >&2; exit 74");
    let journal = Journal::default();
    let supervisor = Supervisor::new(
        &settings(),
        &[World, Learner],
        scripts(&[(World, "exec sleep 100".to_owned()), (Learner, learner)]),
    )
    .with_observer(Recorder(Arc::clone(&journal)));
    let (inputs, inputs_rx) = mpsc::unbounded_channel::<Input>();
    drop(inputs);
    let ending = tokio::time::timeout(
        GUARD,
        supervisor.run_to_end(inputs_rx, std::future::pending()),
    )
    .await
    .expect("the supervisor finishes");
    assert_eq!(
        ending.outcome,
        Outcome::Failed(Reason::Storage { actor: Learner })
    );
    assert_eq!(ending.outcome.exit_code(), 74);
    assert_eq!(
        ending.error_lines.get(&Learner).map(String::as_str),
        Some(line)
    );
    let journal = journal.lock().expect("journal").clone();
    let briefs = brief(&journal);
    assert!(
        !briefs.iter().any(|b| b.starts_with("restart")),
        "no restart: {briefs:?}"
    );
    assert!(briefs.contains(&"escalated".to_owned()), "{briefs:?}");
}
