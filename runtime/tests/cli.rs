//! The `robrl` binary as a user meets it: exit codes, one-line errors, files written.

use std::path::Path;
use std::process::Command;

fn robrl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_robrl"))
        .args(args)
        .output()
        .expect("the robrl binary runs")
}

fn assert_usage_error(args: &[&str], names: &str, out: &Path) {
    let output = robrl(args);
    assert_eq!(output.status.code(), Some(2), "{args:?}");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
    assert!(stderr.contains(names), "{stderr} should name {names}");
    assert!(!out.exists(), "nothing written for {args:?}");
}

#[test]
fn bad_arguments_exit_2_with_one_line_and_write_nothing() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let out = dir.path().join("out");
    let o = out.to_str().expect("utf-8 path");
    assert_usage_error(
        &["experiment", "--domain", "xyz", "--out", o],
        "--domain",
        &out,
    );
    // A missing required argument is named on the one line.
    assert_usage_error(&["chaos", "--seed", "1", "--out", o], "--kills", &out);
    assert_usage_error(
        &["experiment", "--truth", "0,1,1", "--out", o],
        "--truth",
        &out,
    );
    assert_usage_error(
        &["experiment", "--online-lr=-0.5", "--out", o],
        "--online-lr",
        &out,
    );
    assert_usage_error(
        &[
            "experiment",
            "--domain",
            "otd",
            "--human-clocks",
            "--out",
            o,
        ],
        "--human-clocks",
        &out,
    );
    assert_usage_error(
        &["prior", "--domain", "otd", "--human-clocks", "--out", o],
        "--human-clocks",
        &out,
    );
    assert_usage_error(
        &["experiment", "--truth", "0,1,5", "--out", o],
        "--truth",
        &out,
    );
    assert_usage_error(
        &["experiment", "--truth", "a,b,c", "--out", o],
        "--truth",
        &out,
    );
    assert_usage_error(
        &[
            "experiment",
            "--domain",
            "std",
            "--truth",
            "10,15",
            "--out",
            o,
        ],
        "--truth",
        &out,
    );
    assert_usage_error(
        &[
            "experiment",
            "--domain",
            "std",
            "--truth",
            "20,20",
            "--out",
            o,
        ],
        "--truth",
        &out,
    );
    assert_usage_error(&["experiment", "--sims", "0", "--out", o], "--sims", &out);
    assert_usage_error(&["experiment", "--runs", "0", "--out", o], "--runs", &out);
    assert_usage_error(
        &["experiment", "--agent", "oracle", "--out", o],
        "--agent",
        &out,
    );
    assert_usage_error(&["experiment", "--bogus", "--out", o], "--bogus", &out);
    assert_usage_error(
        &["experiment", "--runs", "many", "--out", o],
        "--runs",
        &out,
    );
    assert_usage_error(
        &["experiment", "--exploration", "-1", "--out", o],
        "--exploration",
        &out,
    );
    let file = dir.path().join("a-file");
    std::fs::write(&file, b"x").expect("write");
    let output = robrl(&["experiment", "--out", file.to_str().expect("utf-8")]);
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("--out"));
    assert_eq!(
        std::fs::read(&file).expect("read"),
        b"x",
        "the file is untouched"
    );
}

#[test]
fn experiment_writes_results_table_and_plot() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let out = dir.path().join("run");
    let output = robrl(&[
        "experiment",
        "--domain",
        "otd",
        "--agent",
        "pomcp-true",
        "--truth",
        "0,2,1",
        "--runs",
        "2",
        "--episodes",
        "2",
        "--sims",
        "256",
        "--seed",
        "3",
        "--quiet",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains("pomcp-true"), "{stdout}");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("results.json")).expect("results.json"))
            .expect("valid JSON");
    assert_eq!(json["domain"], "otd");
    assert_eq!(json["agent"], "pomcp-true");
    assert_eq!(json["truth"], serde_json::json!([0, 2, 1]));
    assert_eq!(json["config"]["sims"], 256);
    let runs = json["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 2);
    assert_eq!(runs[0]["seed"], 3);
    assert_eq!(runs[1]["seed"], 4);
    assert_eq!(json["mean"].as_array().expect("mean").len(), 2);
    let png = std::fs::read(out.join("learning-curve.png")).expect("png");
    assert!(png.starts_with(b"\x89PNG"));
}

#[test]
fn several_agents_share_one_plot() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let out = dir.path().join("both");
    let output = robrl(&[
        "experiment",
        "--agent",
        "random,pomcp-true",
        "--episodes",
        "2",
        "--sims",
        "64",
        "--quiet",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(out.join("random/results.json").exists());
    assert!(out.join("pomcp-true/results.json").exists());
    assert!(out.join("learning-curve.png").exists());
}

#[test]
fn bench_planner_prints_throughput() {
    let output = robrl(&["bench", "planner", "--sims", "64", "--searches", "2"]);
    assert!(output.status.success());
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("otd") && stdout.contains("std") && stdout.contains("sims/s"),
        "{stdout}"
    );
    let output = robrl(&["bench", "nothing"]);
    assert_eq!(output.status.code(), Some(2));
}

const TINY_PRIOR: [&str; 6] = [
    "--prior-hidden",
    "8",
    "--prior-epochs",
    "5",
    "--prior-samples",
    "50",
];

#[test]
fn learner_reuses_its_cached_prior_and_rejects_a_corrupt_one() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let cache = dir.path().join("priors");
    let out = dir.path().join("out");
    let mut args = vec![
        "experiment",
        "--agent",
        "factored",
        "--episodes",
        "1",
        "--sims",
        "32",
        "--particles",
        "16",
        "--quiet",
        "--prior-cache",
        cache.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
    ];
    args.extend(TINY_PRIOR);
    let first = robrl(&args);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let priors: Vec<_> = std::fs::read_dir(&cache)
        .expect("cache dir")
        .map(|e| e.expect("entry").path())
        .collect();
    assert_eq!(priors.len(), 1, "one cached prior: {priors:?}");
    let modified = std::fs::metadata(&priors[0])
        .expect("metadata")
        .modified()
        .expect("mtime");
    let second = robrl(&args);
    assert!(second.status.success());
    assert_eq!(
        std::fs::metadata(&priors[0])
            .expect("metadata")
            .modified()
            .expect("mtime"),
        modified,
        "reused, not retrained"
    );
    let results = std::fs::read(out.join("results.json")).expect("results");
    // Corrupt the cached prior: the next run refuses it with one line naming the file.
    let mut bytes = std::fs::read(&priors[0]).expect("read");
    let at = bytes.len() / 2;
    bytes[at] ^= 0xff;
    std::fs::write(&priors[0], &bytes).expect("write");
    let third = robrl(&args);
    assert_eq!(third.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&third.stderr);
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("checksum") && stderr.contains(".prior"),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read(&priors[0]).expect("read"),
        bytes,
        "the corrupt file is kept for inspection"
    );
    assert_eq!(
        std::fs::read(out.join("results.json")).expect("results"),
        results,
        "earlier results untouched"
    );
}

#[test]
fn prior_command_writes_a_checked_file() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let file = dir.path().join("std.prior");
    let mut args = vec![
        "prior",
        "--domain",
        "std",
        "--variant",
        "baddr",
        "--quiet",
        "--out",
        file.to_str().expect("utf-8"),
    ];
    args.extend(TINY_PRIOR);
    let output = robrl(&args);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains("6 members"), "{stdout}");
    let bytes = std::fs::read(&file).expect("prior file");
    assert!(bytes.starts_with(b"RBRLPRIR"));
    let bad = robrl(&[
        "prior",
        "--variant",
        "deep",
        "--out",
        file.to_str().expect("utf-8"),
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--variant"));
}

#[test]
fn a_prior_file_made_for_another_variant_is_refused_naming_the_field() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let file = dir.path().join("baddr.prior");
    let out = dir.path().join("out");
    let mut make = vec![
        "prior",
        "--variant",
        "baddr",
        "--quiet",
        "--out",
        file.to_str().expect("utf-8"),
    ];
    make.extend(TINY_PRIOR);
    assert!(robrl(&make).status.success());
    let mut use_it = vec![
        "experiment",
        "--agent",
        "factored",
        "--episodes",
        "1",
        "--sims",
        "16",
        "--particles",
        "8",
        "--quiet",
        "--prior",
        file.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
    ];
    use_it.extend(TINY_PRIOR);
    let refused = robrl(&use_it);
    assert_eq!(refused.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("variant is baddr, expected factored"),
        "{stderr}"
    );
    // The right variant is accepted and used without training.
    use_it[2] = "baddr";
    let accepted = robrl(&use_it);
    assert!(
        accepted.status.success(),
        "{}",
        String::from_utf8_lossy(&accepted.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("results.json")).expect("results"))
            .expect("json");
    assert!(
        json["config"]["prior"]
            .as_str()
            .expect("prior path")
            .ends_with("baddr.prior")
    );
}
