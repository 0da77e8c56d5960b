//! The `robrl` binary as a user meets it: exit codes, one-line errors (clap's whole message
//! for a malformed command line), help texts, `robrl check`, files written.

use std::path::Path;
use std::process::Command;

mod support;

fn robrl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_robrl"))
        .args(args)
        .output()
        .expect("the robrl binary runs")
}

/// Our own check refused `args`: exit 2, one line naming `names`, nothing written to `out`.
fn assert_usage_error(args: &[&str], names: &str, out: &Path) -> String {
    let output = robrl(args);
    assert_eq!(output.status.code(), Some(2), "{args:?}");
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
    assert!(stderr.starts_with("robrl: error: "), "{stderr}");
    assert!(stderr.contains(names), "{stderr} should name {names}");
    assert!(!out.exists(), "nothing written for {args:?}");
    stderr
}

/// clap refused `args`: exit 2, its whole message (naming `names`, then the usage or a pointer
/// to --help), nothing written to `out`.
fn assert_clap_error(args: &[&str], names: &str, out: &Path) -> String {
    let output = robrl(args);
    assert_eq!(output.status.code(), Some(2), "{args:?}");
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(stderr.starts_with("error: "), "{stderr}");
    assert!(stderr.contains(names), "{stderr} should name {names}");
    assert!(stderr.contains("--help"), "clap's whole message: {stderr}");
    assert!(!out.exists(), "nothing written for {args:?}");
    stderr
}

#[test]
fn bad_arguments_exit_2_with_one_line_and_write_nothing() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let out = dir.path().join("out");
    let o = out.to_str().expect("utf-8 path");
    let domain = assert_clap_error(
        &["experiment", "--domain", "xyz", "--out", o],
        "--domain",
        &out,
    );
    assert!(domain.contains("[possible values: otd, std]"), "{domain}");
    // A missing required argument is named, with the usage.
    let missing = assert_clap_error(&["chaos", "--seed", "1", "--out", o], "--kills", &out);
    assert!(missing.contains("Usage: robrl chaos"), "{missing}");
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
    let duration = assert_usage_error(
        &["experiment", "--stage-duration", "0", "--out", o],
        "--stage-duration",
        &out,
    );
    assert!(duration.contains("must be in 1..=100, got 0"), "{duration}");
    assert_usage_error(
        &["experiment", "--truth", "0,1,5", "--out", o],
        "--truth",
        &out,
    );
    assert_clap_error(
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
            "20,25",
            "--out",
            o,
        ],
        "--truth",
        &out,
    );
    assert_usage_error(&["experiment", "--sims", "0", "--out", o], "--sims", &out);
    assert_usage_error(&["experiment", "--runs", "0", "--out", o], "--runs", &out);
    let agent = assert_clap_error(
        &["experiment", "--agent", "random,oracle", "--out", o],
        "'oracle' for '--agent",
        &out,
    );
    assert!(
        agent.contains(
            "[possible values: pomcp-true, random, factored, baddr, trans, obs, drqn, rppo]"
        ),
        "{agent}"
    );
    assert_usage_error(
        &["experiment", "--agent", "random,random", "--out", o],
        "'random' given twice",
        &out,
    );
    assert_clap_error(&["experiment", "--bogus", "--out", o], "--bogus", &out);
    let typo = assert_clap_error(
        &["experiment", "--agnt", "random", "--out", o],
        "--agnt",
        &out,
    );
    assert!(
        typo.contains("similar argument exists: '--agent'"),
        "{typo}"
    );
    assert_clap_error(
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
fn a_bad_kernel_path_is_a_one_line_usage_error() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let out = dir.path().join("out");
    let o = out.to_str().expect("utf-8");
    for bad in ["sse9", "AVX2", ""] {
        let output = Command::new(env!("CARGO_BIN_EXE_robrl"))
            .args(["experiment", "--episodes", "1", "--out", o])
            .env("ROBRL_KERNEL", bad)
            .output()
            .expect("the robrl binary runs");
        assert_eq!(output.status.code(), Some(2), "{bad:?}");
        let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
        assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
        assert!(
            stderr.starts_with("robrl: error: ROBRL_KERNEL="),
            "{stderr}"
        );
        assert!(!out.exists(), "nothing written for {bad:?}");
    }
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
    // The settings as given, not widened from f32 (0.001, not 0.0010000000474974513).
    let text = String::from_utf8_lossy(&results);
    let json: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    assert_eq!(
        json["config"]["learning_rate"].to_string(),
        "0.001",
        "{text}"
    );
    assert_eq!(
        json["config"]["prior_training"]["learning_rate"].to_string(),
        "0.1",
        "{text}"
    );
    assert!(!text.contains("0000000"), "no f32 noise: {text}");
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
        stderr.matches("checksum").count(),
        1,
        "the cause once: {stderr}"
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
    // The right variant trained with other settings: each difference named, no dump.
    use_it[2] = "baddr";
    let epochs = use_it
        .iter()
        .position(|a| *a == "--prior-epochs")
        .expect("epochs")
        + 1;
    use_it[epochs] = "6";
    let refused = robrl(&use_it);
    assert_eq!(refused.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("was trained with epochs = 5, this run has epochs = 6"),
        "{stderr}"
    );
    assert!(!stderr.contains("PriorTraining"), "{stderr}");
    // The right variant and settings are accepted and used without training.
    use_it[epochs] = "5";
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

/// `robrl SUBCOMMAND --help`.
fn help(args: &[&str]) -> String {
    let mut all = args.to_vec();
    all.push("--help");
    let output = robrl(&all);
    assert!(output.status.success(), "{all:?}");
    String::from_utf8_lossy(&output.stdout).into_owned()
}

#[test]
fn help_lists_the_values_of_every_closed_set() {
    let experiment = help(&["experiment"]);
    for values in [
        "[possible values: otd, std]",
        "[possible values: pomcp-true, random, factored, baddr, trans, obs, drqn, rppo]",
    ] {
        assert!(experiment.contains(values), "{values} in {experiment}");
    }
    let actor = help(&["actor"]);
    assert!(
        actor.contains("[possible values: world, controller, learner, planner, perception]"),
        "{actor}"
    );
    let up = help(&["up"]);
    for values in [
        "[possible values: otd, std]",
        "[possible values: lockstep, realtime]",
        "[possible values: perception, ground-truth]",
    ] {
        assert!(up.contains(values), "{values} in {up}");
    }
    assert!(up.contains("--tools"), "{up}");
    let check = help(&["check"]);
    assert!(check.contains("--observations"), "the flags of up: {check}");
    assert!(!check.contains("--fresh"), "{check}");
    let prior = help(&["prior"]);
    assert!(
        prior.contains("[possible values: factored, baddr, trans, obs]"),
        "{prior}"
    );
    let top = help(&[]);
    assert!(top.contains("check"), "{top}");
}

#[test]
fn check_prints_the_resolved_config_and_names_a_bad_key() {
    let output = robrl(&["check"]);
    assert!(output.status.success());
    let text = String::from_utf8_lossy(&output.stdout);
    let table: toml::Table = text.parse().expect("the resolved config is TOML");
    assert_eq!(table["run"]["domain"].as_str(), Some("otd"));
    assert_eq!(table["run"]["tools"].as_integer(), Some(3));
    // The flags of up apply.
    let output = robrl(&["check", "--domain", "std", "--sims", "64"]);
    assert!(output.status.success());
    let table: toml::Table = String::from_utf8_lossy(&output.stdout)
        .parse()
        .expect("TOML");
    assert_eq!(table["run"]["domain"].as_str(), Some("std"));
    assert_eq!(table["planner"]["sims"].as_integer(), Some(64));
    assert_eq!(table["planner"]["exploration"].as_float(), Some(500.0));
    // A list may have spaces after its commas (as robrl chaos passes it on).
    let output = robrl(&["check", "--truth", "0, 2, 1"]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(
        String::from_utf8_lossy(&output.stdout).contains("truth = [\n    0,\n    2,\n    1,\n]")
    );

    let dir = tempfile::tempdir().expect("a temp dir");
    let never = dir.path().join("never");
    let file = dir.path().join("robrl.toml");
    std::fs::write(&file, "[run]\nseed = 1\n\n[planner]\ndeadline_ms = 0\n").expect("write");
    let f = file.to_str().expect("utf-8");
    let line = assert_usage_error(&["check", "--config", f], "planner.deadline_ms", &never);
    assert!(
        line.contains("robrl.toml:5: planner.deadline_ms: must be >= 1"),
        "{line}"
    );
    std::fs::write(&file, "[run]\nepisodes = 0\n").expect("write");
    // A value from the file is blamed on its key in the file, one from a flag on the flag.
    let line = assert_usage_error(&["check", "--config", f], "run.episodes", &never);
    assert!(line.contains("robrl.toml:2: run.episodes"), "{line}");
    assert!(!line.contains("--config"), "{line}");
    let line = assert_usage_error(&["check", "--episodes", "0"], "--episodes", &never);
    assert!(!line.contains("--config"), "{line}");
    let line = assert_usage_error(
        &[
            "up",
            "--episodes",
            "0",
            "--out",
            never.to_str().expect("utf-8"),
        ],
        "--episodes",
        &never,
    );
    assert!(!line.contains("--config"), "{line}");
    // The flag overrides the file's bad value.
    let output = robrl(&["check", "--config", f, "--episodes", "2"]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

#[test]
fn ground_truth_observations_work_on_the_default_actors() {
    let output = robrl(&["check", "--observations", "ground-truth"]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let table: toml::Table = String::from_utf8_lossy(&output.stdout)
        .parse()
        .expect("TOML");
    let start: Vec<&str> = table["actors"]["start"]
        .as_array()
        .expect("actors.start")
        .iter()
        .filter_map(|a| a.as_str())
        .collect();
    assert_eq!(start, ["world", "controller", "planner", "learner"]);
    // A list of the user's own with perception stays an error naming both keys.
    let dir = tempfile::tempdir().expect("a temp dir");
    let file = dir.path().join("own.toml");
    std::fs::write(
        &file,
        "[actors]\nstart = [\"world\", \"perception\", \"learner\", \"planner\", \"controller\"]\n",
    )
    .expect("write");
    let line = assert_usage_error(
        &[
            "check",
            "--config",
            file.to_str().expect("utf-8"),
            "--observations",
            "ground-truth",
        ],
        "actors.start",
        &dir.path().join("never"),
    );
    assert!(line.contains("world.observations"), "{line}");
}

#[test]
fn up_runs_ground_truth_from_the_flag_with_the_default_actor_list() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let config = dir.path().join("small.toml");
    let out = dir.path().join("run");
    support::SmallRun {
        domain: "otd",
        truth: "0,2,1",
        episodes: 1,
        sims: 16,
        seed: 3,
        out: Some(&out),
        cache: &dir.path().join("priors"),
        extra: "\n[actors]\nstart = [\"world\", \"perception\", \"controller\", \"planner\", \"learner\"]\n",
    }
    .write(&config);
    let child = support::robrl()
        .args([
            "up",
            "--quiet",
            "--observations",
            "ground-truth",
            "--config",
        ])
        .arg(&config)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("robrl up starts");
    let output = support::finish(child);
    support::assert_success(&output, "robrl up --observations ground-truth");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("actors world,controller,planner,learner"),
        "{stdout}"
    );
    assert_eq!(support::returns(&out.join("results.json")).len(), 1);
}

#[test]
fn a_truth_is_never_silently_a_new_task_and_options_fit_the_domain() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let out = dir.path().join("out");
    let o = out.to_str().expect("utf-8");
    let line = assert_usage_error(&["up", "--truth", "0,1", "--out", o], "--truth", &out);
    assert!(
        line.contains("0,1 has 2 tools, run.tools is 3: give --tools 2 to change the task"),
        "{line}"
    );
    assert_usage_error(
        &["experiment", "--truth", "0,1", "--out", o],
        "give --tools 2",
        &out,
    );
    assert_usage_error(
        &["experiment", "--truth", "0,1", "--tools", "3", "--out", o],
        "--truth",
        &out,
    );
    // The domain's options only.
    for (args, flag) in [
        (
            &["up", "--domain", "std", "--tools", "3", "--out", o][..],
            "--tools",
        ),
        (&["check", "--domain", "std", "--tools", "3"][..], "--tools"),
        (
            &["experiment", "--domain", "std", "--tools", "3", "--out", o][..],
            "--tools",
        ),
        (
            &[
                "experiment",
                "--domain",
                "std",
                "--p-correct",
                "0.9",
                "--out",
                o,
            ][..],
            "--p-correct",
        ),
        (
            &[
                "experiment",
                "--domain",
                "std",
                "--prior-p-correct",
                "1",
                "--out",
                o,
            ][..],
            "--prior-p-correct",
        ),
        (
            &["prior", "--domain", "std", "--tools", "4", "--out", o][..],
            "--tools",
        ),
        (
            &["prior", "--domain", "std", "--p-correct", "0.5", "--out", o][..],
            "--p-correct",
        ),
        (
            &[
                "experiment",
                "--domain",
                "std",
                "--stage-duration",
                "25",
                "--out",
                o,
            ][..],
            "--stage-duration",
        ),
    ] {
        let line = assert_usage_error(args, flag, &out);
        assert!(line.contains("std"), "{args:?} names the domain: {line}");
    }
    // With --tools the task changes, on purpose.
    let output = robrl(&[
        "experiment",
        "--agent",
        "random",
        "--truth",
        "1,0",
        "--tools",
        "2",
        "--episodes",
        "1",
        "--quiet",
        "--out",
        o,
    ]);
    support::assert_success(&output, "experiment --tools 2");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("results.json")).expect("results"))
            .expect("JSON");
    assert_eq!(json["truth"], serde_json::json!([1, 0]));
}
