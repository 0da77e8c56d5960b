//! A belief that outlives `robrl up`: a run killed whole (the supervisor and its actors) and
//! started again with the same command resumes and ends with the undisturbed run's returns; a
//! finished run continued for more episodes equals the longer run; a changed config is
//! refused naming the key; SIGTERM mid-run leaves the results of the finished episodes.
//!
//! The same small configs as `tests/up.rs` (hidden 16, a 400-sample prior of 150 epochs, the
//! ground-truth observation path, so the runs take seconds).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

mod support;
use support::{
    RUN_LIMIT, SmallRun, assert_success, finish, journal_records, pids_with, returns, robrl,
};

/// The actor processes of the run whose resolved config is `out/config.toml`.
fn actor_pids(out: &Path) -> Vec<u32> {
    pids_with(&[" actor ", &out.join("config.toml").display().to_string()])
}

struct Setup {
    dir: tempfile::TempDir,
}

impl Setup {
    fn new() -> Self {
        Self {
            dir: tempfile::tempdir().expect("a temp dir"),
        }
    }

    fn cache(&self) -> PathBuf {
        self.dir.path().join("priors")
    }

    /// The config `name` (its output directory is `name` too) of an OTD run.
    fn config(&self, name: &str, episodes: u64, seed: u64) -> (PathBuf, PathBuf) {
        let out = self.dir.path().join(name);
        let path = self
            .dir
            .path()
            .join(format!("{name}-{episodes}-{seed}.toml"));
        SmallRun {
            domain: "otd",
            truth: "0, 2, 1",
            episodes,
            sims: 64,
            seed,
            out: Some(&out),
            cache: &self.cache(),
            extra: "\n[world]\nobservations = \"ground-truth\"\n",
        }
        .write(&path);
        (path, out)
    }
}

fn start(config: &Path, extra: &[&str]) -> Child {
    robrl()
        .args(["up", "--quiet", "--config"])
        .arg(config)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("robrl up starts")
}

fn up(config: &Path, extra: &[&str]) -> Output {
    finish(start(config, extra))
}

fn signal(name: &str, pid: u32) {
    let _ = Command::new("kill")
        .args([&format!("-{name}"), &pid.to_string()])
        .status();
}

/// Starts `config` and waits until its journal holds `steps` records (the run still going).
fn run_until(config: &Path, out: &Path, steps: usize) -> Child {
    let mut child = start(config, &[]);
    let started = Instant::now();
    while journal_records(out) < steps {
        assert!(
            child.try_wait().expect("waitable").is_none(),
            "the run ended before {steps} steps"
        );
        assert!(started.elapsed() < RUN_LIMIT, "no {steps} steps in time");
        std::thread::sleep(Duration::from_millis(2));
    }
    child
}

/// The reference: the same config run undisturbed in its own directory.
fn undisturbed(setup: &Setup, episodes: u64) -> Vec<f64> {
    let (config, out) = setup.config("undisturbed", episodes, 3);
    assert_success(&up(&config, &[]), "the undisturbed run");
    returns(&out.join("results.json"))
}

#[test]
fn a_run_killed_whole_resumes_with_the_undisturbed_returns() {
    let setup = Setup::new();
    let expected = undisturbed(&setup, 3);
    let (config, out) = setup.config("killed", 3, 3);
    // Mid-episode 2 (episodes of at most 20 steps).
    let mut child = run_until(&config, &out, 30);
    signal("KILL", child.id());
    let _ = child.wait();
    for pid in actor_pids(&out) {
        signal("KILL", pid);
    }
    let deadline = Instant::now() + Duration::from_secs(10);
    while !actor_pids(&out).is_empty() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    let partial: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("results.json")).expect("the finished episodes' results"),
    )
    .expect("JSON");
    assert_eq!(partial["complete"], false, "killed before the end");
    let finished = partial["runs"][0]["returns"].as_array().map_or(0, Vec::len);
    assert!(
        (1..3).contains(&finished),
        "30 steps in: the results of the finished episodes are there ({finished})"
    );
    let output = up(&config, &[]);
    assert_success(&output, "the same command again");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains("resumed from the journal"), "{stdout}");
    assert_eq!(
        returns(&out.join("results.json")),
        expected,
        "the resumed run's returns"
    );
}

#[test]
fn a_finished_run_continued_equals_the_longer_run() {
    let setup = Setup::new();
    let expected = undisturbed(&setup, 4);
    let (two, out) = setup.config("continued", 2, 3);
    assert_success(&up(&two, &[]), "2 episodes");
    assert_eq!(returns(&out.join("results.json")), expected[..2]);
    let (four, _) = setup.config("continued", 4, 3);
    assert_success(&up(&four, &[]), "continued to 4 episodes");
    assert_eq!(
        returns(&out.join("results.json")),
        expected,
        "continued = the 4-episode run"
    );
    // The journal holds the whole run: a rerun only writes the results again.
    std::fs::remove_file(out.join("results.json")).expect("removed");
    assert_success(&up(&four, &[]), "a rerun of the finished run");
    assert_eq!(returns(&out.join("results.json")), expected);
}

#[test]
fn a_changed_config_is_refused_naming_the_key_until_fresh() {
    let setup = Setup::new();
    let (config, out) = setup.config("refused", 1, 3);
    assert_success(&up(&config, &[]), "the first run");
    let (other, _) = setup.config("refused", 1, 4);
    let output = up(&other, &[]);
    assert!(!output.status.success(), "another seed is refused");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
    assert!(
        stderr.contains("run.seed") && stderr.contains("--fresh"),
        "{stderr}"
    );
    assert_success(&up(&other, &["--fresh"]), "--fresh starts over");
    assert_eq!(returns(&out.join("results.json")).len(), 1);
    let aside = std::fs::read_dir(&out)
        .expect("lists")
        .flatten()
        .filter(|e| {
            e.file_name()
                .to_string_lossy()
                .starts_with("journal.earlier-")
        })
        .count();
    assert_eq!(aside, 1, "the old journal is kept aside");
}
