//! How `robrl status` finds a run nobody named: an operator's bare `robrl status` (no `--out`,
//! `--config` or `--socket`) takes the one run whose control socket is in the runtime
//! directory, and says so in one line when there is none.
//!
//! The small OTD config of `tests/support`, lifelong (stopped by the test).

use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

mod support;
use support::{RUN_LIMIT, SmallRun, finish, robrl, send_signal};

fn start(dir: &Path, runtime: &Path) -> Child {
    let config = dir.join("run.toml");
    SmallRun::otd_ground_truth(3, &dir.join("out"), &dir.join("priors")).write(&config);
    robrl()
        .args(["up", "--quiet", "--episodes", "unbounded", "--config"])
        .arg(&config)
        .env("RUNTIME_DIRECTORY", runtime)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("robrl up starts")
}

/// `robrl status --json` from `cwd` (where the default output directory has no run).
fn bare_status(cwd: &Path, runtime: &Path) -> std::process::Output {
    robrl()
        .args(["status", "--json"])
        .current_dir(cwd)
        .env("RUNTIME_DIRECTORY", runtime)
        .output()
        .expect("robrl status runs")
}

#[test]
fn a_bare_status_finds_the_one_run_of_the_runtime_directory() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let runtime = dir.path().join("rt");
    let elsewhere = dir.path().join("elsewhere");
    std::fs::create_dir_all(&elsewhere).expect("made");

    let none = bare_status(&elsewhere, &runtime);
    assert_eq!(none.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&none.stderr);
    assert!(stderr.contains("no robrl up running for"), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");

    let mut child = start(dir.path(), &runtime);
    let started = Instant::now();
    let status = loop {
        assert!(
            child.try_wait().expect("waitable").is_none(),
            "the run ended"
        );
        assert!(started.elapsed() < RUN_LIMIT, "no status in time");
        let output = bare_status(&elsewhere, &runtime);
        if output.status.success() {
            let status: serde_json::Value = serde_json::from_slice(&output.stdout).expect("JSON");
            // Stopped once it runs (a SIGTERM before the supervisor's handlers is the default).
            if status["ready"] == serde_json::json!(true) {
                break status;
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let out = std::fs::canonicalize(dir.path().join("out")).expect("the run's out");
    assert_eq!(status["run"]["out"], serde_json::json!(out));
    send_signal("TERM", i64::from(child.id()));
    assert_eq!(finish(child).status.code(), Some(143));
}
