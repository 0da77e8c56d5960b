//! A stop signal while `robrl up` prepares (here: trains its prior, which takes minutes on a
//! robot's first start) ends it at once, like a stop of the running supervisor: exit status
//! 143 for SIGTERM, one line saying so, no actor started, nothing stored changed.
//!
//! The small OTD config of `tests/support` with a prior of many epochs in a cache of its own.

use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

mod support;
use support::{RUN_LIMIT, SmallRun, finish, processes_naming, robrl, send_signal};

fn start(dir: &Path, runtime: &Path) -> Child {
    let config = dir.join("run.toml");
    SmallRun::otd_ground_truth(3, &dir.join("out"), &dir.join("priors")).write(&config);
    let text = std::fs::read_to_string(&config).expect("config read");
    assert!(text.contains("epochs = 150\n"), "{text}");
    std::fs::write(&config, text.replace("epochs = 150\n", "epochs = 200000\n")).expect("written");
    robrl()
        .args(["up", "--quiet", "--config"])
        .arg(&config)
        .env("RUNTIME_DIRECTORY", runtime)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("robrl up starts")
}

/// The run's status while it answers (`None` before its socket is up).
fn status(out: &Path, runtime: &Path) -> Option<serde_json::Value> {
    let output = robrl()
        .args(["status", "--json", "--out"])
        .arg(out)
        .env("RUNTIME_DIRECTORY", runtime)
        .output()
        .expect("robrl status runs");
    output
        .status
        .success()
        .then(|| serde_json::from_slice(&output.stdout).expect("JSON"))
}

#[test]
fn sigterm_while_the_prior_trains_stops_at_once_with_143_and_a_line() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let runtime = dir.path().join("rt");
    let out = dir.path().join("out");
    let mut child = start(dir.path(), &runtime);
    let started = Instant::now();
    loop {
        assert!(
            child.try_wait().expect("waitable").is_none(),
            "the run ended"
        );
        assert!(started.elapsed() < RUN_LIMIT, "never preparing");
        // Preparing, and past the journal: the prior trains.
        let training = status(&out, &runtime).is_some_and(|s| {
            s["phase"] == serde_json::json!("preparing")
                && s["preparing"].as_str().is_some_and(|p| p.contains("train"))
        });
        if training {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    send_signal("TERM", i64::from(child.id()));
    let output = finish(child);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert_eq!(output.status.code(), Some(143), "{stdout}");
    assert!(
        stdout.contains("stopped by SIGTERM while preparing the run"),
        "{stdout}"
    );
    assert!(processes_naming(&out).is_empty(), "no actor was started");
    assert!(!out.join("journal.bin").exists(), "nothing was journaled");
    let priors: Vec<_> = std::fs::read_dir(dir.path().join("priors"))
        .map(|d| d.filter_map(Result::ok).map(|e| e.file_name()).collect())
        .unwrap_or_default();
    assert!(
        priors
            .iter()
            .all(|name| !name.to_string_lossy().ends_with(".prior")),
        "no half-trained prior is kept: {priors:?}"
    );
}
