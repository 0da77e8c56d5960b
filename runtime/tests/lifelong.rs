//! A lifelong service: `robrl up --episodes unbounded` (`run.episodes = "unbounded"`) runs
//! episodes until it is stopped, learning across them, with the results of every finished
//! episode on disk as it goes; a stop (SIGTERM, as systemd stops the unit) and the same command
//! again go on where it stopped. Its episodes are those of a bounded run of the same seed: the
//! number of episodes is no input of the learning.
//!
//! The small OTD config of `tests/support` (ground-truth observations, 64 simulations).

use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

mod support;
use support::{RUN_LIMIT, SmallRun, assert_success, finish, returns, robrl, send_signal};

/// Episodes of the bounded reference run.
const BOUNDED: u64 = 3;

fn config_for(dir: &Path, out: &Path) -> PathBuf {
    let path = out.with_extension("toml");
    SmallRun::otd_ground_truth(BOUNDED, out, &dir.join("priors")).write(&path);
    path
}

fn start(config: &Path, episodes: &str) -> Child {
    robrl()
        .args(["up", "--quiet", "--episodes", episodes, "--config"])
        .arg(config)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("robrl up starts")
}

/// The results file's returns, or none while it is not there (or is being replaced).
fn returns_now(out: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(out.join("results.json")).unwrap_or_default();
    serde_json::from_str::<serde_json::Value>(&text)
        .ok()
        .and_then(|json| {
            json["runs"][0]["returns"]
                .as_array()
                .map(|r| r.iter().filter_map(serde_json::Value::as_f64).collect())
        })
        .unwrap_or_default()
}

/// Waits until the run has finished `episodes` episodes (results on disk), failing if it ends.
fn wait_for_episodes(child: &mut Child, out: &Path, episodes: usize) {
    let started = Instant::now();
    while returns_now(out).len() < episodes {
        assert!(
            child.try_wait().expect("waitable").is_none(),
            "the unbounded run ended before {episodes} episodes"
        );
        assert!(
            started.elapsed() < RUN_LIMIT,
            "not {episodes} episodes in time"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

#[test]
fn an_unbounded_run_goes_on_past_any_count_until_stopped_and_the_same_command_goes_on() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let reference = dir.path().join("bounded");
    let bounded = start(&config_for(dir.path(), &reference), &BOUNDED.to_string());
    let output = finish(bounded);
    assert_success(&output, "the bounded run");
    let expected = returns(&reference.join("results.json"));
    assert_eq!(expected.len(), BOUNDED as usize);

    let out = dir.path().join("lifelong");
    let config = config_for(dir.path(), &out);
    let mut child = start(&config, "unbounded");
    wait_for_episodes(&mut child, &out, BOUNDED as usize + 1);
    send_signal("TERM", i64::from(child.id()));
    let first = finish(child);
    assert_eq!(first.status.code(), Some(143), "{}", text(&first.stderr));
    let stdout = text(&first.stdout);
    assert!(
        stdout.contains("episode 1 (unbounded run): return"),
        "status lines name no denominator:\n{stdout}"
    );
    assert!(
        stdout.contains("stopped by SIGTERM after ") && !stdout.contains(" of unbounded"),
        "{stdout}"
    );
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).expect("results"))
            .expect("JSON");
    assert_eq!(results["complete"], serde_json::json!(false));
    assert_eq!(
        results["config"]["episodes"],
        serde_json::json!("unbounded")
    );
    let before = returns(&out.join("results.json"));
    assert_eq!(
        before[..BOUNDED as usize],
        expected[..],
        "the episodes of an unbounded run are those of a bounded run of the same seed"
    );

    // The same command again takes the journal up and goes on past where it stopped.
    let mut again = start(&config, "unbounded");
    wait_for_episodes(&mut again, &out, before.len() + 1);
    send_signal("TERM", i64::from(again.id()));
    let second = finish(again);
    assert_eq!(second.status.code(), Some(143), "{}", text(&second.stderr));
    assert!(
        text(&second.stdout).contains("resumed from the journal"),
        "{}",
        text(&second.stdout)
    );
    let after = returns(&out.join("results.json"));
    assert!(after.len() > before.len());
    assert_eq!(after[..before.len()], before[..]);
}

#[test]
fn episodes_is_a_count_or_the_word_unbounded() {
    let output = robrl()
        .args(["up", "--episodes", "forever"])
        .output()
        .expect("robrl runs");
    assert_eq!(output.status.code(), Some(2));
    let stderr = text(&output.stderr);
    assert!(
        stderr.contains("'forever' is not a number of episodes"),
        "{stderr}"
    );
    let dir = tempfile::tempdir().expect("a temp dir");
    let config = dir.path().join("bad.toml");
    std::fs::write(&config, "[run]\nepisodes = \"many\"\n").expect("written");
    let output = robrl()
        .args(["up", "--config"])
        .arg(&config)
        .output()
        .expect("robrl runs");
    assert_eq!(output.status.code(), Some(2));
    let stderr = text(&output.stderr);
    assert!(stderr.contains("unbounded"), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
}

#[test]
fn a_journal_with_more_episodes_than_the_run_is_refused_and_its_results_kept() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let out = dir.path().join("longer");
    let config = config_for(dir.path(), &out);
    let mut child = start(&config, "unbounded");
    wait_for_episodes(&mut child, &out, BOUNDED as usize + 1);
    send_signal("TERM", i64::from(child.id()));
    assert_eq!(finish(child).status.code(), Some(143));
    let kept = std::fs::read(out.join("results.json")).expect("results");
    let done = returns(&out.join("results.json")).len();

    let output = finish(start(&config, &BOUNDED.to_string()));
    assert_eq!(output.status.code(), Some(1), "{}", text(&output.stdout));
    let stderr = text(&output.stderr);
    assert!(
        stderr.contains(&format!(
            "the journal holds {done} finished episodes, more than run.episodes = {BOUNDED}"
        )),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read(out.join("results.json")).expect("results"),
        kept,
        "the results of the longer run are kept as they were"
    );
}
