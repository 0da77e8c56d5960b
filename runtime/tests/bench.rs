//! `robrl bench` as a user and a script meet it: `--json` prints one object with every
//! documented key (a small run of every section, `robrl up` included), the table shows the
//! same figures, and a bad section name is refused in one line before anything runs. No
//! timing is asserted: figures are measurements.

use std::process::{Command, Output};

use robrl_runtime::bench::{FIELDS, SCHEMA, SCHEMA_VERSION, Section};
use serde_json::Value;

fn robrl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_robrl"))
        .args(args)
        .output()
        .expect("the robrl binary runs")
}

/// Tiny settings: a prior of 8 hidden units, 5 epochs and 200 samples, 24 particles, 32
/// simulations, one episode of `robrl up`.
fn tiny(dir: &std::path::Path) -> Vec<String> {
    let cache = dir.join("priors").display().to_string();
    let scratch = dir.join("scratch").display().to_string();
    [
        "--particles",
        "24",
        "--small-particles",
        "8",
        "--sims",
        "32",
        "--searches",
        "2",
        "--ba-steps",
        "3",
        "--up-episodes",
        "1",
        "--prior-hidden",
        "8",
        "--prior-epochs",
        "5",
        "--prior-samples",
        "200",
        "--prior-cache",
        &cache,
        "--dir",
        &scratch,
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect()
}

#[test]
fn json_has_every_documented_field_from_a_small_run_of_every_section() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut args = vec!["bench".to_owned(), "--json".to_owned()];
    args.extend(tiny(dir.path()));
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let output = robrl(&args);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert_eq!(
        stdout.trim().lines().count(),
        1,
        "one object on stdout: {stdout}"
    );
    let json: Value = serde_json::from_str(stdout.trim()).expect("stdout is JSON");
    assert_eq!(json["schema"], SCHEMA);
    assert_eq!(json["schema_version"], SCHEMA_VERSION);
    let sections: Vec<&str> = Section::ALL.iter().map(|s| s.name()).collect();
    assert_eq!(json["sections"], serde_json::json!(sections));
    assert_eq!(json["settings"]["particles"], 24);
    assert_eq!(json["settings"]["prior"]["hidden"], 8);
    for field in FIELDS {
        let value = &json[field.key];
        assert!(
            value.is_number() || value.is_boolean(),
            "{} should be measured: {value}",
            field.key
        );
    }
    assert_eq!(json["snapshot_digest_equal"], true);
    assert_eq!(json["prior_otd_members"], 6);
    assert!(json["up_steps"].as_u64() > Some(0), "{json}");
    assert!(json["up_memory_samples"].as_u64() > Some(0), "{json}");
    assert!(
        json["learner_planner_pss_mib"].as_f64() > Some(0.0),
        "{json}"
    );
    // Recording changed no return, and wrote a file.
    assert_eq!(json["record_returns_equal"], 1, "{json}");
    assert_eq!(json["record_pairs"], 5, "{json}");
    assert!(json["record_file_mib"].as_f64() > Some(0.0), "{json}");
    // The up runs' directories are gone; the prior trained into the cache stays.
    for run in ["up", "record-plain", "record-on", "record-file"] {
        assert!(!dir.path().join("scratch").join(run).exists(), "{run}");
    }
    assert!(dir.path().join("priors").read_dir().expect("cache").count() > 0);
}

#[test]
fn the_table_shows_the_figures_the_json_has() {
    let args = ["bench", "planner", "--sims", "32", "--searches", "2"];
    let table = robrl(&args);
    assert!(table.status.success());
    let table = String::from_utf8_lossy(&table.stdout).into_owned();
    let json = robrl(&[&args[..], &["--json"]].concat());
    let json: Value = serde_json::from_slice(&json.stdout).expect("JSON");
    let measured: Vec<_> = FIELDS.iter().filter(|f| !json[f.key].is_null()).collect();
    assert_eq!(measured.len(), 2, "{json}");
    assert_eq!(table.lines().count(), measured.len(), "{table}");
    for field in measured {
        assert!(table.contains(field.label), "{table} lacks {}", field.label);
    }
    assert!(json["belief_update_p1024_ms"].is_null());
}

#[test]
fn an_unknown_section_is_refused_in_one_line_before_anything_runs() {
    let output = robrl(&["bench", "planner", "gpu", "--json"]);
    assert_eq!(output.status.code(), Some(2));
    assert!(output.stdout.is_empty());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.starts_with("robrl: error: unknown bench section 'gpu'"),
        "{stderr}"
    );
    for section in Section::ALL {
        assert!(stderr.contains(section.name()), "{stderr}");
    }
}
