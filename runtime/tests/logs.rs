//! The logs an operator reads, end to end: `robrl up` in JSON (every stderr line an object,
//! the actors' lines naming actor and pid), journald-friendly text under systemd, one WARN
//! line naming a killed actor and its signal, and progress lines of prior training through a
//! pipe.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

mod support;
use support::{SmallRun, assert_success, finish, journal_records, pids_with, robrl};

/// A small run of `episodes` episodes in a fresh directory: (dir, config, out).
fn small_run(episodes: u64) -> (tempfile::TempDir, PathBuf, PathBuf) {
    let dir = tempfile::tempdir().expect("a temp dir");
    let out = dir.path().join("run");
    let config = dir.path().join("run.toml");
    SmallRun {
        domain: "otd",
        truth: "0,2,1",
        episodes,
        sims: 32,
        seed: 3,
        out: Some(&out),
        cache: &dir.path().join("priors"),
        extra: "",
    }
    .write(&config);
    (dir, config, out)
}

/// `robrl up --config CONFIG ARGS..` with `env`, its output once it ended.
fn up(config: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let child = up_child(config, args, env);
    finish(child)
}

fn up_child(config: &Path, args: &[&str], env: &[(&str, &str)]) -> std::process::Child {
    let mut command = robrl();
    command
        .args(["up", "--config"])
        .arg(config)
        .args(args)
        .env_remove("RUST_LOG")
        .env_remove("JOURNAL_STREAM")
        .env_remove("INVOCATION_ID")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    for (key, value) in env {
        command.env(key, value);
    }
    command.spawn().expect("robrl up starts")
}

fn stderr_lines(output: &Output) -> Vec<String> {
    String::from_utf8_lossy(&output.stderr)
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(str::to_owned)
        .collect()
}

#[test]
fn json_logs_are_json_lines_and_actor_lines_name_actor_pid_and_run() {
    let (_dir, config, out) = small_run(1);
    let output = up(&config, &["--log-format", "json"], &[]);
    assert_success(&output, "robrl up --log-format json");
    let lines = stderr_lines(&output);
    let objects: Vec<serde_json::Value> = lines
        .iter()
        .map(|line| serde_json::from_str(line).unwrap_or_else(|e| panic!("not JSON ({e}): {line}")))
        .collect();
    let supervisor =
        output_pid_of_supervisor(&objects).expect("the supervisor's own lines carry its pid");
    for actor in ["world", "controller", "perception", "planner", "learner"] {
        let own: Vec<&serde_json::Value> = objects
            .iter()
            .filter(|o| o["actor"] == actor && o["target"] != "robrl_runtime::supervisor::observe")
            .collect();
        assert!(
            !own.is_empty(),
            "no line of the {actor} itself:\n{lines:#?}"
        );
        for line in own {
            let pid = line["pid"].as_u64().expect("a pid");
            assert_ne!(pid, supervisor, "the actor's own pid: {line}");
            assert_eq!(line["run"], out.display().to_string(), "{line}");
            assert!(line["level"].is_string() && line["message"].is_string());
        }
    }
    assert!(
        objects
            .iter()
            .any(|o| o["message"] == "spawned" && o["actor"] == "planner" && o["pid"].is_u64()),
        "the supervisor's spawn line names the actor and its pid"
    );
}

/// The pid on the supervisor's own lines (its span's), if it wrote any.
fn output_pid_of_supervisor(objects: &[serde_json::Value]) -> Option<u64> {
    objects
        .iter()
        .find(|o| o["actor"] == "supervisor")
        .and_then(|o| o["pid"].as_u64())
}

#[test]
fn under_systemd_every_line_has_a_priority_prefix_and_no_colours() {
    let (_dir, config, _out) = small_run(1);
    let output = up(&config, &[], &[("JOURNAL_STREAM", "8:12345")]);
    assert_success(&output, "robrl up under systemd");
    let lines = stderr_lines(&output);
    assert!(lines.len() > 5, "{lines:#?}");
    for line in &lines {
        let priority = line.get(..3).unwrap_or("");
        assert!(
            ["<3>", "<4>", "<6>", "<7>"].contains(&priority),
            "no priority: {line}"
        );
        assert!(!line.contains('\u{1b}'), "colours: {line:?}");
    }
    assert!(
        lines
            .iter()
            .any(|l| l.starts_with("<6>") && l.contains("spawned")),
        "{lines:#?}"
    );
}

/// A small run of 3 episodes in which `victim` is killed with SIGKILL after 3 journaled
/// steps: the stderr lines of the run.
fn run_killing(victim: &str) -> Vec<String> {
    let (_dir, config, out) = small_run(3);
    let config_arg = out.join("config.toml").display().to_string();
    let mut child = up_child(&config, &[], &[]);
    let started = Instant::now();
    let mut killed = false;
    let needle = format!("actor {victim} --config");
    while started.elapsed() < Duration::from_secs(120) && !killed {
        if child.try_wait().expect("waitable").is_some() {
            break;
        }
        if journal_records(&out) >= 3
            && let [pid] = pids_with(&[&needle, &config_arg])[..]
        {
            let status = Command::new("kill")
                .args(["-KILL", &pid.to_string()])
                .status()
                .expect("kill runs");
            killed = status.success();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let output = finish(child);
    assert!(killed, "the {victim} was killed mid-run");
    assert_success(&output, "robrl up with a killed actor");
    stderr_lines(&output)
}

/// The supervisor's WARN lines about `actor`.
fn warnings_about<'a>(lines: &'a [String], actor: &str) -> Vec<&'a String> {
    let named = format!("actor={actor}");
    lines
        .iter()
        .filter(|l| l.contains("supervisor::observe"))
        .filter(|l| l.contains("WARN") && l.contains(&named))
        .collect()
}

#[test]
fn a_killed_actor_is_one_warn_line_with_its_signal_and_the_restart() {
    let lines = run_killing("planner");
    let warned = warnings_about(&lines, "planner");
    assert_eq!(warned.len(), 1, "one line per exit:\n{lines:#?}");
    let line = warned[0];
    assert!(line.contains("restarting"), "{line}");
    assert!(line.contains("killed by SIGKILL"), "{line}");
    assert!(line.contains("after="), "{line}");
}

#[test]
fn a_restarted_learner_logs_its_journal_replay() {
    let lines = run_killing("learner");
    let warned = warnings_about(&lines, "learner");
    assert_eq!(warned.len(), 1, "{lines:#?}");
    assert!(warned[0].contains("killed by SIGKILL"), "{}", warned[0]);
    let replay: Vec<&String> = lines
        .iter()
        .filter(|l| l.contains("journal replay: "))
        .collect();
    assert!(
        replay.last().is_some_and(|l| l.contains("steps (100%)")),
        "the replay's end is logged: {lines:#?}"
    );
}

#[test]
fn prior_training_through_a_pipe_prints_progress_lines() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let output = robrl()
        .args(["prior", "--domain", "otd", "--variant", "factored"])
        // About 2.5 s of training on one thread (1 s at the least): lines before the last.
        .args(["--prior-epochs", "800", "--prior-samples", "400"])
        .args(["--prior-hidden", "16", "--jobs", "1", "--out"])
        .arg(dir.path().join("p.prior"))
        .env_remove("RUST_LOG")
        .env_remove("JOURNAL_STREAM")
        .env_remove("INVOCATION_ID")
        .stderr(Stdio::piped())
        .stdout(Stdio::piped())
        .output()
        .expect("robrl prior runs");
    assert_success(&output, "robrl prior");
    let lines = stderr_lines(&output);
    let progress: Vec<&String> = lines
        .iter()
        .filter(|l| l.contains("factored prior training: "))
        .collect();
    assert!(progress.len() >= 2, "{lines:#?}");
    assert!(
        progress[0].contains("epochs (") && progress[0].contains("eta "),
        "{lines:#?}"
    );
    assert!(
        progress.last().is_some_and(|l| l.contains("(100%)")),
        "the end is reported: {lines:#?}"
    );
    assert!(progress.len() <= 21, "throttled: {lines:#?}");
    assert!(!lines.iter().any(|l| l.contains('\r')), "no bar redraws");
}
