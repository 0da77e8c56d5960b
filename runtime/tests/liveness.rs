//! Liveness of `robrl up` (issue 12, item 1): the learner and perception down together.
//!
//! The freeze: perception publishes step k's observation, saves `last = k` and dies; the
//! learner dies before it journals k. The only copy of the observation was the dead
//! publisher's history sample, and the new perception took the repeated outcome and score of
//! step k as not fresh, so the new learner waited forever with every heartbeat fine. This test
//! makes that state deterministically with real processes: it stops (SIGSTOP) the learner once
//! the world runs step k (so the plan request of k is out and k is not journaled), waits until
//! perception has saved step k, kills perception, then the learner 5 ms later; the run must
//! finish with the returns of the undisturbed run (`robrl experiment`, same seed and budget).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use robrl_runtime::store::journal::scan;

mod support;
use support::{RUN_LIMIT, SmallRun, assert_success, finish, returns, robrl};

/// The small learning configuration of `tests/up.rs`, on OTD with truth 0,2,1.
fn config(dir: &Path, episodes: u64, sims: u64) -> (PathBuf, PathBuf) {
    let out = dir.join("up");
    let path = dir.join("up.toml");
    SmallRun {
        domain: "otd",
        truth: "0, 2, 1",
        episodes,
        sims,
        seed: 3,
        out: Some(&out),
        cache: &dir.join("priors"),
        extra: "",
    }
    .write(&path);
    (path, out)
}

/// The returns of `robrl experiment` with the configuration of [`config`].
fn experiment(dir: &Path, episodes: u64, sims: u64) -> Vec<f64> {
    let (cache, out) = (dir.join("priors"), dir.join("experiment"));
    support::experiment(("otd", "0,2,1"), episodes, sims, &cache, &out, &[])
}

/// The `(episode, step)` of every journaled step.
fn journaled(out: &Path) -> Vec<(u32, u32)> {
    let Ok(bytes) = std::fs::read(out.join("journal.bin")) else {
        return Vec::new();
    };
    let Some(body) = bytes.get(20..) else {
        return Vec::new();
    };
    scan(body, 20)
        .records
        .iter()
        .map(|r| (r.episode, r.step))
        .collect()
}

/// The state file of `actor` of the `robrl up` process `supervisor` (in /dev/shm, named by
/// the run prefix `up-<pid>-...`).
fn state_file(supervisor: u32, actor: &str) -> Option<PathBuf> {
    let head = format!("rb_up-{supervisor}-");
    let tail = format!("_{actor}.state");
    std::fs::read_dir("/dev/shm").ok()?.flatten().find_map(|e| {
        let name = e.file_name().to_string_lossy().into_owned();
        (name.starts_with(&head) && name.ends_with(&tail)).then(|| e.path())
    })
}

/// The last step perception saved as done.
fn perception_last(file: &Path) -> Option<(u32, u32)> {
    let bytes = std::fs::read(file).ok()?;
    let newline = bytes.iter().position(|&b| b == b'\n')?;
    let json: serde_json::Value = serde_json::from_slice(&bytes[newline + 1..]).ok()?;
    let last = json["state"]["last"].as_array()?;
    Some((
        last.first()?.as_u64()? as u32,
        last.get(1)?.as_u64()? as u32,
    ))
}

/// The pid of the actor `name` of the run whose resolved config is `config_arg`.
fn actor_pid(name: &str, config_arg: &str) -> Option<u32> {
    let needle = format!("actor {name} --config");
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").ok()?.flatten() {
        let Some(pid) = entry.file_name().to_str().and_then(|p| p.parse().ok()) else {
            continue;
        };
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
        if cmdline.contains(&needle) && cmdline.contains(config_arg) {
            found.push(pid);
        }
    }
    match found[..] {
        [pid] => Some(pid),
        _ => None,
    }
}

fn signal(signal: &str, pid: u32) {
    let status = Command::new("kill")
        .args([signal, &pid.to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success(), "kill {signal} {pid}");
}

/// Steps journaled before the double kill (in episode 0, whose later steps carry state).
const KILL_AT_STEP: usize = 4;

/// Where the double kill is in its making.
enum Stage {
    /// Waiting for the journal to hold this many steps.
    Journal(usize),
    /// The journal holds these steps; waiting for the world to move (step k runs).
    World(Vec<(u32, u32)>, Vec<u8>),
    /// The learner is stopped before journaling k; waiting for perception to save k.
    Perception(u32, (u32, u32)),
    /// Both killed: perception had saved `last = k`, the learner had journaled up to k - 1.
    Done((u32, u32)),
}

#[test]
fn the_learner_and_perception_killed_together_freeze_nothing() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let (episodes, sims) = (2, 200);
    let expected = experiment(dir.path(), episodes, sims);
    let (config, out) = config(dir.path(), episodes, sims);
    let config_arg = out.join("config.toml").display().to_string();
    let mut child = robrl()
        .args(["up", "--quiet", "--config"])
        .arg(&config)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("robrl up starts");
    let supervisor = child.id();
    let started = Instant::now();
    let mut stage = Stage::Journal(KILL_AT_STEP);
    while started.elapsed() < RUN_LIMIT && !matches!(stage, Stage::Done(_)) {
        if child.try_wait().expect("waitable").is_some() {
            break;
        }
        let (Some(world), Some(perception)) = (
            state_file(supervisor, "world"),
            state_file(supervisor, "perception"),
        ) else {
            std::thread::sleep(Duration::from_millis(1));
            continue;
        };
        stage = match stage {
            Stage::Journal(n) => match journaled(&out) {
                steps if steps.len() >= n => {
                    Stage::World(steps, std::fs::read(&world).unwrap_or_default())
                }
                _ => Stage::Journal(n),
            },
            Stage::World(steps, before) => {
                if std::fs::read(&world).unwrap_or_default() == before {
                    Stage::World(steps, before)
                } else if let Some(learner) = actor_pid("learner", &config_arg) {
                    signal("-STOP", learner);
                    let now = journaled(&out);
                    if now == steps {
                        let previous = *steps.last().expect("steps journaled");
                        Stage::Perception(learner, previous)
                    } else {
                        // Step k was journaled before the stop: try the next step.
                        signal("-CONT", learner);
                        Stage::Journal(now.len() + 1)
                    }
                } else {
                    Stage::World(steps, before)
                }
            }
            Stage::Perception(learner, previous) => match perception_last(&perception) {
                Some(last) if last > previous => match actor_pid("perception", &config_arg) {
                    Some(pid) => {
                        signal("-KILL", pid);
                        std::thread::sleep(Duration::from_millis(5));
                        signal("-KILL", learner);
                        Stage::Done(last)
                    }
                    None => Stage::Perception(learner, previous),
                },
                _ => Stage::Perception(learner, previous),
            },
            done @ Stage::Done(_) => done,
        };
        std::thread::sleep(Duration::from_millis(1));
    }
    let killed_at = match stage {
        Stage::Done(step) => step,
        _ => {
            let _ = child.kill();
            panic!("the double kill was never set up");
        }
    };
    let output = finish(child);
    assert_success(
        &output,
        "robrl up after the learner and perception died together",
    );
    let steps = journaled(&out);
    assert_eq!(
        steps.iter().filter(|&&s| s == killed_at).count(),
        1,
        "step {killed_at:?}, saved by the dead perception and never journaled by the dead \
         learner, is journaled once"
    );
    assert_eq!(
        returns(&out.join("results.json")),
        expected,
        "the double kill changed the returns"
    );
}
