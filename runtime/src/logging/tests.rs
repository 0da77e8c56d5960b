use clap::Parser;

use super::*;

/// Parses the logging flags as the CLI does (they are global, so they may follow anything).
#[derive(Debug, Parser)]
struct Flags {
    #[command(flatten)]
    log: LogArgs,
}

fn args(line: &[&str]) -> LogArgs {
    let argv = std::iter::once("robrl").chain(line.iter().copied());
    Flags::try_parse_from(argv).expect("valid flags").log
}

fn plain() -> LogEnv {
    LogEnv::default()
}

#[test]
fn the_default_is_info_text() {
    let settings = args(&[]).settings(&plain());
    assert_eq!(settings.format, LogFormat::Text);
    assert_eq!(settings.directive(), "info");
}

#[test]
fn each_v_is_one_step_louder_and_each_q_one_quieter() {
    let directive = |line: &[&str]| args(line).settings(&plain()).directive().to_owned();
    assert_eq!(directive(&["-v"]), "debug");
    assert_eq!(directive(&["-vv"]), "trace");
    assert_eq!(directive(&["-vvvv"]), "trace", "stops at trace");
    assert_eq!(directive(&["-q"]), "warn");
    assert_eq!(directive(&["-qq"]), "error");
    assert_eq!(directive(&["-qqqq"]), "error", "stops at error");
    assert_eq!(directive(&["--verbose", "-q"]), "info");
}

#[test]
fn log_level_sets_the_base_the_flags_move() {
    let directive = |line: &[&str]| args(line).settings(&plain()).directive().to_owned();
    assert_eq!(directive(&["--log-level", "warn"]), "warn");
    assert_eq!(directive(&["--log-level", "warn", "-v"]), "info");
    assert_eq!(directive(&["--log-level", "trace", "-qq"]), "info");
    assert!(Flags::try_parse_from(["robrl", "--log-level", "loud"]).is_err());
}

#[test]
fn rust_log_overrides_the_flags() {
    let env = LogEnv {
        rust_log: Some("robrl_runtime::supervisor=trace,warn".into()),
        under_systemd: false,
    };
    let settings = args(&["-qq", "--log-level", "error"]).settings(&env);
    assert_eq!(settings.directive(), "robrl_runtime::supervisor=trace,warn");
    assert_eq!(settings.level, LogLevel::Error, "the flags' level is kept");
}

#[test]
fn systemd_makes_journald_the_default_and_an_explicit_format_wins() {
    let systemd = LogEnv {
        rust_log: None,
        under_systemd: true,
    };
    assert_eq!(args(&[]).settings(&systemd).format, LogFormat::Journald);
    let json = args(&["--log-format", "json"]).settings(&systemd).format;
    assert_eq!(json, LogFormat::Json);
    let text = args(&["--log-format", "text"]).settings(&systemd).format;
    assert_eq!(text, LogFormat::Text);
}

#[test]
fn children_get_the_resolved_format_and_level() {
    let settings = args(&["-v"]).settings(&LogEnv {
        rust_log: None,
        under_systemd: true,
    });
    assert_eq!(
        settings.child_args(),
        ["--log-format", "journald", "--log-level", "debug"]
    );
    let child = args(
        &settings
            .child_args()
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    )
    .settings(&plain());
    assert_eq!(child, settings, "the child resolves to the same settings");
}

#[test]
fn a_bad_rust_log_is_an_error_naming_it() {
    let settings = LogSettings {
        format: LogFormat::Text,
        level: LogLevel::Info,
        rust_log: Some("robrl=loudest".into()),
    };
    let error = subscriber(&settings, std::io::sink, false)
        .err()
        .expect("refused");
    assert!(error.to_string().starts_with("RUST_LOG:"), "{error}");
}

#[test]
fn error_lines_read_back_in_every_format() {
    for format in [LogFormat::Text, LogFormat::Json, LogFormat::Journald] {
        let line = error_line(format, "disk full writing out/journal.bin");
        assert_eq!(
            error_of_line(&format!("{line}\n")).as_deref(),
            Some("disk full writing out/journal.bin"),
            "{format:?}: {line}"
        );
    }
    assert_eq!(
        error_line(LogFormat::Journald, "x"),
        "<3>robrl: error: x",
        "journald shows it as an error"
    );
    assert_eq!(error_of_line("INFO robrl: error: not at the start"), None);
    assert_eq!(error_of_line(r#"{"message":"spawned"}"#), None);
    assert_eq!(error_of_line("{not json"), None);
}

use super::capture::lines_of;

fn some_lines() {
    let process = tracing::info_span!("actor", actor = "planner", pid = 41u32, run = "up-7");
    let _process = process.enter();
    tracing::info!("started");
    let step = tracing::debug_span!("step", episode = 2u64, step = tracing::field::Empty);
    step.record("step", 5u64);
    let _step = step.enter();
    tracing::warn!(
        actor = "world",
        pid = 42u32,
        cause = "killed by SIGKILL",
        "restarting"
    );
    tracing::error!(error = %"boom", "failed");
    tracing::debug!("detail");
}

#[test]
fn json_lines_are_flat_objects_with_span_fields_and_event_fields_winning() {
    let lines = lines_of(LogFormat::Json, some_lines);
    assert_eq!(lines.len(), 4, "{lines:?}");
    let objects: Vec<serde_json::Value> = lines
        .iter()
        .map(|l| serde_json::from_str(l).expect("each line is JSON"))
        .collect();
    assert_eq!(objects[0]["actor"], "planner");
    assert_eq!(objects[0]["pid"], 41);
    assert_eq!(objects[0]["run"], "up-7");
    assert_eq!(objects[0]["message"], "started");
    assert_eq!(objects[0]["level"], "INFO");
    assert!(objects[0].get("episode").is_none(), "not in a step yet");
    assert_eq!(objects[1]["level"], "WARN");
    assert_eq!(objects[1]["actor"], "world", "the event's field wins");
    assert_eq!(objects[1]["pid"], 42);
    assert_eq!(objects[1]["run"], "up-7");
    assert_eq!(objects[1]["episode"], 2);
    assert_eq!(objects[1]["step"], 5, "recorded after the span began");
    assert_eq!(objects[1]["cause"], "killed by SIGKILL");
    assert_eq!(objects[2]["error"], "boom");
    assert!(objects.iter().all(|o| o["timestamp"].is_string()));
}

#[test]
fn journald_lines_carry_priorities_and_no_colours_or_timestamps() {
    let lines = lines_of(LogFormat::Journald, some_lines);
    let prefixes: Vec<&str> = lines.iter().map(|l| &l[..3]).collect();
    assert_eq!(prefixes, ["<6>", "<4>", "<3>", "<7>"], "{lines:?}");
    assert!(lines.iter().all(|l| !l.contains('\u{1b}')), "{lines:?}");
    assert!(lines[0].contains("actor=\"planner\"") || lines[0].contains("actor=planner"));
    assert!(lines[1].contains("restarting"), "{lines:?}");
    assert!(
        lines.iter().all(|l| !l[3..].starts_with("20")),
        "no timestamp: {lines:?}"
    );
    assert!(
        lines
            .iter()
            .all(|l| !l.contains(" INFO ") && !l.contains("WARN")),
        "{lines:?}"
    );
}

#[test]
fn text_lines_keep_the_level_word_and_timestamps() {
    let lines = lines_of(LogFormat::Text, some_lines);
    assert_eq!(lines.len(), 4);
    assert!(lines[1].contains("WARN"), "{lines:?}");
    assert!(lines[0].starts_with('\u{1b}') || lines[0].starts_with("20"));
}
