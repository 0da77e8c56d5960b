//! `robrl chaos` end to end, reduced for CI: an OTD run of 2 episodes at 64 simulations with a
//! small prior, a few SIGKILLs of single actors, against the undisturbed run.
//!
//! The full campaigns (`--kills 20` and more, `--pairs`, `--hangs`) and their figures are in
//! the README; pairs are left out here because the learner-and-perception double kill still
//! freezes today's runtime (issue 12), which the campaign reports as "frozen".

use std::path::Path;
use std::process::Output;

mod support;
use support::{SmallRun, robrl};

/// The small configuration of runtime/tests/up.rs: hidden 16, a 400-sample prior of 150 epochs
/// in a private cache.
fn small_config(dir: &Path) -> std::path::PathBuf {
    let path = dir.join("small.toml");
    SmallRun {
        domain: "otd",
        truth: "0, 2, 1",
        episodes: 2,
        sims: 64,
        seed: 3,
        out: None,
        cache: &dir.join("priors"),
        extra: "",
    }
    .write(&path);
    path
}

fn show(output: &Output) -> String {
    format!(
        "{:?}\n{}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    )
}

#[test]
fn a_reduced_campaign_of_single_kills_completes_with_the_undisturbed_returns() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let config = small_config(dir.path());
    let out = dir.path().join("campaign");
    let output = robrl()
        .args(["chaos", "--kills", "4", "--seed", "1", "--domain", "otd"])
        .args(["--truth", "0,2,1", "--episodes", "2", "--sims", "64"])
        .args(["--frozen-after", "60", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("robrl chaos runs");
    assert!(output.status.success(), "{}", show(&output));
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert_eq!(
        stdout.lines().filter(|l| l.contains("fault ")).count(),
        4,
        "one progress line per kill:\n{stdout}"
    );
    assert!(stdout.contains("verdict: everything matched"), "{stdout}");
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("chaos.json")).expect("chaos.json written"),
    )
    .expect("JSON");
    assert_eq!(json["passed"], true);
    assert_eq!(json["returns_matched"], true);
    assert_eq!(json["belief_digest_status"], "matched");
    assert_eq!(json["completed"], true);
    assert!(json["frozen"].is_null());
    assert_eq!(json["reference_returns"].as_array().map(Vec::len), Some(2));
    assert_eq!(json["faults"].as_array().map(Vec::len), Some(4));
    let kills: u64 = json["per_actor"]
        .as_object()
        .expect("per actor")
        .values()
        .map(|c| c["kills"].as_u64().expect("a count"))
        .sum();
    assert_eq!(kills, 4, "every planned kill struck");
    assert_eq!(json["recovery"]["count"], 4, "every recovery measured");
    // Every process the campaign started is gone.
    let config_arg = out.join("chaos").join("config.toml");
    let left = std::fs::read_dir("/proc")
        .expect("/proc")
        .flatten()
        .filter_map(|e| std::fs::read(e.path().join("cmdline")).ok())
        .filter(|c| String::from_utf8_lossy(c).contains(&*config_arg.to_string_lossy()))
        .count();
    assert_eq!(left, 0, "no actor of the campaign is left");
}

#[test]
fn bad_arguments_exit_2_with_one_line_naming_them() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let cases: [(&[&str], &str); 4] = [
        (&["--domain", "chess"], "domain"),
        (&["--sims", "0"], "sims"),
        (&["--truth", "a,b"], "truth"),
        (&["--config", "/nonexistent/robrl-chaos.toml"], "config"),
    ];
    for (extra, arg) in cases {
        let output = robrl()
            .args(["chaos", "--kills", "1", "--seed", "1", "--out"])
            .arg(dir.path().join("never"))
            .args(extra)
            .output()
            .expect("robrl chaos runs");
        assert_eq!(output.status.code(), Some(2), "{}", show(&output));
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
        assert!(stderr.contains(arg), "{stderr} names {arg}");
    }
    let output = robrl()
        .args(["chaos", "--seed", "1"])
        .output()
        .expect("robrl chaos runs");
    assert_eq!(output.status.code(), Some(2), "{}", show(&output));
    // clap's message names the missing flag on its second line, which the binary's one-line
    // rule drops (runtime/src/main.rs, parse_cli).
    assert!(String::from_utf8_lossy(&output.stderr).contains("required arguments"));
}
