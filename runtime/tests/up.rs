//! `robrl up` end to end: the actors as processes over iceoryx2 under the supervisor, against
//! `robrl experiment` in one process (same seed, same simulation budget, same prior).
//!
//! Small networks and a small prior keep these runs to seconds; the figures of the README come
//! from the full-size commands it lists.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

mod support;
use support::{
    RUN_LIMIT, SmallRun, assert_success, finish, journal_records, pids_with, read_json, returns,
    robrl,
};

/// A small but learning configuration: hidden 16, a 400-sample prior of 150 epochs.
struct Setup {
    dir: tempfile::TempDir,
    domain: &'static str,
    truth: &'static str,
}

impl Setup {
    fn new() -> Self {
        Self::of("otd", "0,2,1")
    }

    /// A setup of `domain` with `truth` (comma-separated).
    fn of(domain: &'static str, truth: &'static str) -> Self {
        Self {
            dir: tempfile::tempdir().expect("a temp dir"),
            domain,
            truth,
        }
    }

    fn cache(&self) -> PathBuf {
        self.dir.path().join("priors")
    }

    fn config(&self, name: &str, episodes: u64, sims: u64) -> (PathBuf, PathBuf) {
        self.config_with(name, episodes, sims, "")
    }

    /// [`Setup::config`] with `extra` TOML tables appended.
    fn config_with(&self, name: &str, episodes: u64, sims: u64, extra: &str) -> (PathBuf, PathBuf) {
        let out = self.dir.path().join(name);
        let path = self.dir.path().join(format!("{name}.toml"));
        SmallRun {
            domain: self.domain,
            truth: self.truth,
            episodes,
            sims,
            seed: 3,
            out: Some(&out),
            cache: &self.cache(),
            extra,
        }
        .write(&path);
        (path, out)
    }

    fn experiment(&self, episodes: u64, sims: u64) -> Vec<f64> {
        self.experiment_with(episodes, sims, &[])
    }

    /// [`Setup::experiment`] with `extra` arguments.
    fn experiment_with(&self, episodes: u64, sims: u64, extra: &[&str]) -> Vec<f64> {
        let out = self.dir.path().join("experiment");
        support::experiment(
            (self.domain, self.truth),
            episodes,
            sims,
            &self.cache(),
            &out,
            extra,
        )
    }
}

fn up(config: &Path) -> Output {
    up_with(config, &[])
}

/// `robrl up --config CONFIG EXTRA..`, limited to [`RUN_LIMIT`].
fn up_with(config: &Path, extra: &[&str]) -> Output {
    finish(support::spawn_up_quiet(config, extra))
}

#[test]
fn up_and_experiment_give_identical_returns() {
    let setup = Setup::new();
    let expected = setup.experiment(3, 64);
    let (config, out) = setup.config("up", 3, 64);
    let output = up(&config);
    assert_success(&output, "robrl up");
    assert_eq!(returns(&out.join("results.json")), expected);
    let up_results = read_json(&out.join("results.json"));
    let experiment_results = read_json(&setup.dir.path().join("experiment/results.json"));
    let digest = up_results["belief_digest"]
        .as_str()
        .expect("a belief digest");
    assert_eq!(digest.len(), 16, "16 hex digits: {digest}");
    assert_eq!(up_results["complete"], true);
    assert_eq!(
        experiment_results["runs"][0]["belief_digest"].as_str(),
        Some(digest),
        "robrl experiment ends in the same belief"
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    let status: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("episode "))
        .collect();
    assert_eq!(status.len(), 3, "one status line per episode:\n{stdout}");
    assert!(status[0].contains("planner simulations") && status[0].contains("deadline miss"));
    // Every step's timing was recorded.
    let timings = read_json(&out.join("timings.json"));
    let steps = timings["steps"].as_array().expect("an array of steps");
    assert!(!steps.is_empty() && steps.iter().all(|s| s["simulations"] == 64));
    assert_eq!(timings["summary"]["steps"], steps.len());
    assert!(
        stdout.contains("timing: "),
        "the timing summary is printed:\n{stdout}"
    );
}

/// Root-parallel planning in the planner actor: `--trees 2` gives the returns and the belief of
/// `robrl experiment --trees 2`, and both record the tree count.
#[test]
fn two_trees_plan_the_same_through_the_actors() {
    let setup = Setup::new();
    let expected = setup.experiment_with(2, 64, &["--trees", "2"]);
    let (config, out) = setup.config("up-trees", 2, 64);
    let output = up_with(&config, &["--trees", "2"]);
    assert_success(&output, "robrl up --trees 2");
    assert_eq!(returns(&out.join("results.json")), expected);
    let up_results = read_json(&out.join("results.json"));
    let experiment_results = read_json(&setup.dir.path().join("experiment/results.json"));
    assert_eq!(up_results["config"]["trees"], 2);
    assert_eq!(experiment_results["config"]["trees"], 2);
    assert_eq!(
        up_results["belief_digest"].as_str(),
        experiment_results["runs"][0]["belief_digest"].as_str(),
        "the same belief"
    );
}

/// The default runs observe through the cameras, clean or noisy; the ground-truth test path must
/// agree with them and with the in-process experiment, on both domains.
#[test]
fn perception_and_the_ground_truth_path_give_the_same_returns() {
    for setup in [Setup::new(), Setup::of("std", "10,20")] {
        let expected = setup.experiment(3, 64);
        for (name, extra) in [
            ("perceived", ""),
            ("noisy-cameras", NOISY_CAMERAS),
            ("ground-truth", GROUND_TRUTH),
        ] {
            let (config, out) = setup.config_with(name, 3, 64, extra);
            let output = up(&config);
            assert_success(&output, name);
            assert_eq!(
                returns(&out.join("results.json")),
                expected,
                "{}: the {name} run changed the returns",
                setup.domain
            );
            let stderr = String::from_utf8_lossy(&output.stderr);
            assert!(!stderr.contains("perception failed"), "{stderr}");
        }
    }
}

/// The experimental human clocks reach the learner and the planner processes: the run through
/// the actors gives the in-process experiment's returns with the clocks.
#[test]
fn human_clocks_run_the_same_through_the_actors() {
    clocks_through_the_actors("std", "10,20");
}

/// OTD's clock (issue 16) as STD's: the same returns through the actors, and not those without.
#[test]
fn the_otd_clock_runs_the_same_through_the_actors() {
    clocks_through_the_actors("otd", "0,2,1");
}

fn clocks_through_the_actors(domain: &'static str, truth: &'static str) {
    let setup = Setup::of(domain, truth);
    let expected = setup.experiment_with(3, 64, &["--human-clocks"]);
    let (config, out) = setup.config("clocks", 3, 64);
    let output = up_with(&config, &["--human-clocks"]);
    assert_success(&output, "robrl up --human-clocks");
    assert_eq!(returns(&out.join("results.json")), expected);
    let resolved = std::fs::read_to_string(out.join("config.toml")).expect("config.toml");
    assert!(resolved.contains("human_clocks = true"), "{resolved}");
    assert_ne!(
        setup.experiment(3, 64),
        expected,
        "without the clocks the run differs (else this test could not fail)"
    );
}

/// The learner beyond the paper's (several SGD steps per accepted particle at another
/// learning rate) is the same in the learner actor as in `robrl experiment`: the same returns
/// and the same belief digest, and it differs from the paper's learning.
#[test]
fn online_steps_learn_the_same_through_the_actors() {
    let setup = Setup::new();
    let flags = ["--online-steps", "4", "--online-lr", "0.01"];
    let expected = setup.experiment_with(3, 64, &flags);
    let experiment_results = read_json(&setup.dir.path().join("experiment/results.json"));
    assert_eq!(experiment_results["config"]["sgd_steps"], 4);
    let (config, out) = setup.config("steps", 3, 64);
    let text = std::fs::read_to_string(&config).expect("config");
    let text = text.replacen(
        "attempts = 32\n",
        "attempts = 32\nonline_steps = 4\nonline_lr = 0.01\n",
        1,
    );
    std::fs::write(&config, text).expect("config written");
    let output = up(&config);
    assert_success(&output, "robrl up with online_steps = 4");
    assert_eq!(returns(&out.join("results.json")), expected);
    let up_results = read_json(&out.join("results.json"));
    assert_eq!(
        experiment_results["runs"][0]["belief_digest"], up_results["belief_digest"],
        "the same belief"
    );
    assert_eq!(up_results["config"]["sgd_steps"], 4);
    let resolved = std::fs::read_to_string(out.join("config.toml")).expect("config.toml");
    assert!(resolved.contains("online_steps = 4"), "{resolved}");
    setup.experiment(3, 64);
    let paper = read_json(&setup.dir.path().join("experiment/results.json"));
    assert_ne!(
        paper["runs"][0]["belief_digest"], up_results["belief_digest"],
        "the paper's learning ends elsewhere (else this test could not fail)"
    );
}

/// Strong sensor noise, invalid regions, a new table lighting every step, passers-by.
const NOISY_CAMERAS: &str = r#"
[world]
cameras = "noisy"
"#;

/// The test path: the world reads each observation off its own state.
const GROUND_TRUTH: &str = r#"
[world]
observations = "ground-truth"
"#;

/// Journaled steps before the kill: episode 4, step 6, when the basket, the table and the
/// human's stage all carry state from earlier steps.
const KILL_AFTER_STEPS: usize = 66;

#[test]
fn killing_any_actor_mid_run_changes_no_return() {
    let setup = Setup::new();
    // 200 simulations: with these small networks every episode's return differs (-49.03,
    // -23.83, 28.15, 92.93), so a trajectory changed by the restart shows (at 1500 the agent
    // is stuck at -23.83 every episode, which could hide a change).
    let expected = setup.experiment(4, 200);
    let distinct: std::collections::BTreeSet<u64> = expected.iter().map(|r| r.to_bits()).collect();
    assert_eq!(
        distinct.len(),
        expected.len(),
        "returns differ by episode: {expected:?}"
    );
    for victim in ["learner", "planner", "world", "controller", "perception"] {
        let (config, out) = setup.config(victim, 4, 200);
        // The supervisor hands its actors the resolved config it writes into the output dir.
        let config_arg = out.join("config.toml").display().to_string();
        let mut child = robrl()
            .args(["up", "--quiet", "--config"])
            .arg(&config)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("robrl up starts");
        let started = Instant::now();
        let mut killed = false;
        while started.elapsed() < Duration::from_secs(120) {
            if child.try_wait().expect("waitable").is_some() {
                break;
            }
            if journal_records(&out) >= KILL_AFTER_STEPS {
                let needle = format!("actor {victim} --config");
                let pids = pids_with(&[&needle, &config_arg]);
                if let [pid] = pids[..] {
                    let status = Command::new("kill")
                        .args(["-KILL", &pid.to_string()])
                        .status()
                        .expect("kill runs");
                    killed = status.success();
                    break;
                }
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        let output = finish(child);
        assert!(killed, "the {victim} was found and killed mid-run");
        assert_success(&output, "robrl up with a killed actor");
        let stdout = String::from_utf8_lossy(&output.stdout);
        assert!(
            stdout.contains("1 restart(s)"),
            "the restart shows in the status lines:\n{stdout}"
        );
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(
            stderr
                .lines()
                .any(|l| l.contains("restarting") && l.contains(&format!("actor={victim}"))),
            "the supervisor restarted the {victim}:\n{stderr}"
        );
        assert_eq!(
            returns(&out.join("results.json")),
            expected,
            "killing the {victim} changed the returns"
        );
    }
}

#[test]
fn stale_shared_memory_of_a_killed_run_never_blocks_up() {
    let setup = Setup::new();
    // What a SIGKILLed run leaves: files of a prefix whose process is gone.
    let uid = nix::unistd::geteuid().as_raw();
    let stale = PathBuf::from(format!(
        "/dev/shm/rb_up-4199999-u{uid}-0-0badf00d_belief.data"
    ));
    std::fs::write(&stale, b"left over").expect("/dev/shm is writable");
    let (config, out) = setup.config("after-stale", 1, 16);
    let output = up(&config);
    assert_success(&output, "robrl up after a killed run");
    assert!(!stale.exists(), "stale files are removed");
    assert_eq!(returns(&out.join("results.json")).len(), 1);
}

#[test]
fn bad_configs_exit_2_with_one_line_naming_the_key() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let cases = [
        ("[planner]\nsimz = 3\n", "simz"),
        ("[learner]\nparticles = 0\n", "particles"),
        ("[run]\ndomain = \"chess\"\n", "domain"),
        (
            "[record]\nlive = \"localhost:x\"\n",
            "record.live: must be IP:PORT",
        ),
        ("[record]\nfile = \"\"\n", "record.file: must not be empty"),
        ("[record]\nfiles = \"a.mcap\"\n", "files"),
    ];
    for (i, (text, key)) in cases.iter().enumerate() {
        let path = dir.path().join(format!("bad{i}.toml"));
        std::fs::write(&path, text).expect("written");
        let output = up(&path);
        assert_eq!(output.status.code(), Some(2), "{text}");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
        assert!(stderr.contains(key), "{stderr} names {key}");
    }
    let output = up(&dir.path().join("missing.toml"));
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
    assert!(stderr.contains("missing.toml"));
}

/// Waits until `out`'s run journaled `steps` steps (or `child` ended); false if it ended first.
fn wait_steps(child: &mut std::process::Child, out: &Path, steps: usize) -> bool {
    let started = Instant::now();
    while started.elapsed() < RUN_LIMIT {
        if child.try_wait().expect("waitable").is_some() {
            return false;
        }
        if journal_records(out) >= steps {
            return true;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    false
}

fn spawn_up(config: &Path) -> std::process::Child {
    robrl()
        .args(["up", "--quiet", "--config"])
        .arg(config)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("robrl up starts")
}

#[test]
fn sigkill_of_up_leaves_no_actor_of_its_run() {
    let setup = Setup::new();
    let (config, out) = setup.config("killed-up", 3, 200);
    let config_arg = out.join("config.toml").display().to_string();
    let mut child = spawn_up(&config);
    assert!(wait_steps(&mut child, &out, 5), "the run got going");
    let actors = pids_with(&["actor ", &config_arg]);
    assert_eq!(actors.len(), 5, "five actors run: {actors:?}");
    child.kill().expect("SIGKILL robrl up");
    let _ = child.wait();
    let started = Instant::now();
    let mut left = pids_with(&["actor ", &config_arg]);
    while !left.is_empty() && started.elapsed() < Duration::from_secs(2) {
        std::thread::sleep(Duration::from_millis(20));
        left = pids_with(&["actor ", &config_arg]);
    }
    // A zombie is gone for this purpose (its parent, init, reaps it).
    left.retain(|pid| {
        std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .ok()
            .and_then(|s| {
                s.rfind(')')
                    .map(|at| s[at + 1..].trim_start().starts_with('Z'))
            })
            == Some(false)
    });
    assert!(
        left.is_empty(),
        "actors outlived their supervisor: {left:?}"
    );
}

#[test]
fn a_stopped_planner_is_detected_and_replaced_with_identical_returns() {
    let setup = Setup::new();
    let expected = setup.experiment(2, 200);
    let (config, out) = setup.config("stopped-planner", 2, 200);
    let config_arg = out.join("config.toml").display().to_string();
    let mut child = spawn_up(&config);
    assert!(wait_steps(&mut child, &out, 8), "the run got going");
    let planner = pids_with(&["actor planner --config", &config_arg]);
    let [pid] = planner[..] else {
        panic!("one planner: {planner:?}");
    };
    // Longer than the test config's heartbeat timeout (8 s).
    let stop = Command::new("kill")
        .args(["-STOP", &pid.to_string()])
        .status()
        .expect("kill runs");
    assert!(stop.success());
    let output = finish(child);
    assert_success(&output, "robrl up with a stopped planner");
    let stderr = String::from_utf8_lossy(&output.stderr);
    let missed: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("heartbeat missed"))
        .collect();
    assert_eq!(missed.len(), 1, "one hang detected:\n{stderr}");
    assert!(missed[0].contains("actor=planner"), "{}", missed[0]);
    assert_eq!(
        returns(&out.join("results.json")),
        expected,
        "a replaced planner changed the returns"
    );
}
