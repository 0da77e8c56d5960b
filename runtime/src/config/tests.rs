use std::path::Path;
use std::time::Duration;

use super::*;

fn file() -> Origin {
    Origin::File("robrl.toml".into())
}

fn parse(text: &str) -> Result<Config, ConfigError> {
    Config::parse(text, &file(), &Overrides::default())
}

fn error(text: &str) -> String {
    parse(text).expect_err("a bad config").to_string()
}

#[test]
fn embedded_default_parses_and_equals_the_defaults() {
    let embedded = Config::load(None, &Overrides::default()).expect("the embedded default");
    assert_eq!(embedded, Config::default());
    assert_eq!(parse("").expect("an empty file"), Config::default());
}

#[test]
fn the_prior_data_size_defaults_per_domain() {
    let std = Overrides {
        domain: Some("std".into()),
        ..Overrides::default()
    };
    let c = Config::parse("", &Origin::Embedded, &std).expect("valid");
    assert_eq!(c.learner.prior.samples, 10_000);
    let c =
        Config::parse("[learner.prior]\nsamples = 500\n", &Origin::Embedded, &std).expect("valid");
    assert_eq!(c.learner.prior.samples, 500);
    assert_eq!(Config::default().learner.prior.samples, 3000);
}

#[test]
fn defaults_are_the_documented_ones() {
    let c = Config::default();
    assert_eq!(c.run.domain, DomainKind::Otd);
    assert_eq!(c.run.truth, vec![0, 1, 2]);
    assert_eq!(c.planner.sims, None);
    assert_eq!(c.planner.deadline, Duration::from_millis(2500));
    assert_eq!(c.planner.exploration, DomainKind::Otd.default_exploration());
    assert_eq!(c.learner.prior, PriorTraining::default());
    assert_eq!(c.world.mode, WorldMode::Lockstep);
    assert_eq!(c.supervisor.max_restarts, 5);
    assert_eq!(c.supervisor.grace, Duration::from_millis(3000));
    assert_eq!(
        c.actors.start,
        vec![
            Actor::World,
            Actor::Perception,
            Actor::Controller,
            Actor::Planner,
            Actor::Learner
        ]
    );
    assert_eq!(c.world.observations, ObservationMode::Perception);
}

#[test]
fn domain_dependent_defaults_follow_the_domain() {
    let c = parse("[run]\ndomain = \"std\"\n").expect("std");
    assert_eq!(c.run.truth, vec![10, 20]);
    assert_eq!(c.planner.exploration, DomainKind::Std.default_exploration());
}

#[test]
fn bad_values_name_file_line_and_key() {
    let cases: &[(&str, &str)] = &[
        (
            "[planner]\ndeadline_ms = 0\n",
            "robrl.toml:2: planner.deadline_ms: must be >= 1 (got 0)",
        ),
        (
            "[run]\ndomain = \"xtd\"\n",
            "robrl.toml:2: run.domain: unknown domain 'xtd' (expected otd or std)",
        ),
        (
            "[run]\nepochs = 3\n",
            "robrl.toml:2: unknown key 'epochs' in [run] (expected one of domain, truth, tools, episodes, seed, out, human_clocks)",
        ),
        (
            "[actors]\nplannr = 1\n",
            "robrl.toml:2: unknown key 'plannr' in [actors] (expected start)",
        ),
        (
            "[plannr]\nsims = 1\n",
            "robrl.toml:1: unknown key 'plannr' in the top level (expected one of run, planner, learner, world, supervisor, perception, actors, record)",
        ),
        (
            "[learner.prior]\nepochs = 1.5\n",
            "robrl.toml:2: learner.prior.epochs: invalid type: floating point `1.5`, expected u64",
        ),
        (
            "[learner]\nprior = { hidden = 5000 }\n",
            "robrl.toml:2: learner.prior.hidden: must be <= 4096 (got 5000)",
        ),
        (
            "[planner]\nsims = -3\n",
            "robrl.toml:2: planner.sims: invalid value: integer `-3`, expected u64",
        ),
        (
            "[actors]\nstart = [\"world\", \"wrld\"]\n",
            "robrl.toml:2: actors.start: unknown actor 'wrld' (expected world, controller, learner, planner or perception)",
        ),
        (
            "[actors]\nstart = [\"world\", \"world\"]\n",
            "robrl.toml:2: actors.start: 'world' given twice",
        ),
        (
            "[actors]\nstart = [1]\n",
            "robrl.toml:2: actors.start: invalid type: integer `1`, expected a string",
        ),
        (
            "[actors]\nstart = []\n",
            "robrl.toml:2: actors.start: must name at least one actor",
        ),
        (
            "[supervisor]\nbackoff_initial_ms = 500\nbackoff_max_ms = 100\n",
            "robrl.toml:3: supervisor.backoff_max_ms: must be >= 500 (got 100) (and >= supervisor.backoff_initial_ms)",
        ),
        (
            "[planner]\ndeadline_ms = 9000\n",
            "robrl.toml: supervisor.heartbeat_timeout_ms: must exceed planner.deadline_ms (9000), or a planning step looks like a hang (got 5000)",
        ),
        (
            "[supervisor]\nprogress_timeout_s = 5\n",
            "robrl.toml:2: supervisor.progress_timeout_s: must exceed supervisor.heartbeat_timeout_ms (5000), or a hang looks like a stall (got 5 s)",
        ),
        (
            "[learner]\nupdate_chunks = 0\n",
            "robrl.toml:2: learner.update_chunks: must be >= 1 (got 0)",
        ),
        (
            "[learner]\nonline_steps = 0\n",
            "robrl.toml:2: learner.online_steps: must be >= 1 (got 0)",
        ),
        (
            "[learner]\nonline_lr = -1.0\n",
            "robrl.toml:2: learner.online_lr: must be >= 0 and finite (got -1)",
        ),
        (
            "[learner]\nsnapshot_every = -1\n",
            "robrl.toml:2: learner.snapshot_every: invalid value: integer `-1`, expected u64",
        ),
        (
            "[supervisor]\nprogress_timeout_s = 0\n",
            "robrl.toml:2: supervisor.progress_timeout_s: must be >= 1 (got 0)",
        ),
        (
            "[supervisor]\ngrace_ms = 6000\n",
            "robrl.toml:2: supervisor.grace_ms: must be <= 5000 (got 6000)",
        ),
        ("[run]\ntruth = [0, 0, 1]\n", "robrl.toml:2: run.truth: "),
        (
            "[world]\ntime_scale = 0\n",
            "robrl.toml:2: world.time_scale: must be > 0 and finite (got 0)",
        ),
        (
            "[world]\nmode = \"fast\"\n",
            "robrl.toml:2: world.mode: unknown mode 'fast' (expected lockstep or realtime)",
        ),
        (
            "[world]\nobservations = \"camera\"\n",
            "robrl.toml:2: world.observations: unknown source 'camera' (expected perception or ground-truth)",
        ),
        (
            "[actors]\nstart = [\"world\", \"controller\"]\n",
            "robrl.toml:2: actors.start: must include 'perception' when world.observations = \"perception\"",
        ),
        (
            "[world]\nobservations = \"ground-truth\"\n[actors]\nstart = [\"world\", \"perception\"]\n",
            "robrl.toml:4: actors.start: 'perception' needs world.observations = \"perception\" (it is \"ground-truth\")",
        ),
        (
            "[world]\ncamera_fps = 10\n",
            "robrl.toml:2: world.camera_fps: must be >= 21 (got 10)",
        ),
        (
            "[perception.depth]\nexit_mm = 500\n",
            "robrl.toml:1: perception.depth: perception config: exit_mm = 500 is invalid",
        ),
        (
            "[perception.depth.stream]\nmax_blind_ns = 100000000\n",
            "robrl.toml:1: perception.depth: stream.max_blind_ns = 100000000 must exceed the 166666665 ns between two steps' frames at world.camera_fps = 30",
        ),
        (
            "[perception.table]\nconfirm_frames = 0\n",
            "robrl.toml:1: perception.table: perception config: confirm_frames = 0 is invalid",
        ),
        (
            "[perception.depth]\nenter = 5\n",
            "robrl.toml:2: unknown key 'enter' in [perception.depth] (expected one of width, height, enter_mm,",
        ),
        (
            "[world]\ncameras = \"foggy\"\n",
            "robrl.toml:2: world.cameras: unknown conditions 'foggy' (expected clean or noisy)",
        ),
        (
            "[learner.prior]\ndropout = 1.0\n",
            "robrl.toml:2: learner.prior.dropout: must be in [0, 1) (got 1)",
        ),
        (
            "planner = 3\n",
            "robrl.toml:1: planner: invalid type: integer `3`, expected a [planner] table",
        ),
        ("[learner\n", "robrl.toml:1: invalid TOML: "),
    ];
    for (text, expected) in cases {
        let got = error(text);
        assert!(
            got.starts_with(expected),
            "config {text:?}\n  got      {got}\n  expected {expected}"
        );
        assert_eq!(got.lines().count(), 1, "one line: {got}");
    }
}

#[test]
fn perception_is_the_default_and_ground_truth_an_explicit_choice() {
    let c = parse("").expect("valid");
    assert_eq!(c.world.observations, ObservationMode::Perception);
    assert_eq!(
        c.actors.start,
        [
            Actor::World,
            Actor::Perception,
            Actor::Controller,
            Actor::Planner,
            Actor::Learner
        ]
    );
    let c = parse("[world]\nobservations = \"ground-truth\"\n").expect("valid");
    assert_eq!(c.world.observations, ObservationMode::GroundTruth);
    assert!(!c.actors.start.contains(&Actor::Perception));
    let c = parse(
        "[world]\nobservations = \"perception\"\n[actors]\nstart = [\"world\", \"perception\", \"learner\"]\n",
    )
    .expect("valid");
    assert_eq!(c.actors.start.len(), 3);
}

#[test]
fn errors_expose_the_key_path() {
    let e = parse("[actors]\nplannr = 1\n").expect_err("unknown key");
    assert_eq!(e.key().as_deref(), Some("actors.plannr"));
    let e = parse("[plannr]\n").expect_err("unknown section");
    assert_eq!(e.key().as_deref(), Some("plannr"));
    let e = parse("[planner]\ndeadline_ms = 0\n").expect_err("bad value");
    assert_eq!(e.key().as_deref(), Some("planner.deadline_ms"));
}

#[test]
fn an_unreadable_file_is_named() {
    let missing = Path::new("/nonexistent/robrl-config.toml");
    let e = Config::load(Some(missing), &Overrides::default()).expect_err("missing");
    let text = e.to_string();
    assert!(
        text.starts_with("/nonexistent/robrl-config.toml: cannot read config file: "),
        "{text}"
    );
    assert_eq!(text.lines().count(), 1);
}

#[test]
fn a_file_is_read() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("robrl.toml");
    std::fs::write(&path, "[run]\nepochs = 1\n").expect("write");
    let e = Config::load(Some(&path), &Overrides::default()).expect_err("bad key");
    assert!(e.to_string().starts_with(&format!(
        "{}:2: unknown key 'epochs' in [run]",
        path.display()
    )));
    std::fs::write(&path, "[run]\nepisodes = 7\n").expect("write");
    let c = Config::load(Some(&path), &Overrides::default()).expect("good file");
    assert_eq!(c.run.episodes, crate::params::Episodes::Count(7));
}

#[test]
fn overrides_apply_on_top_and_are_checked_as_command_line() {
    let overrides = Overrides {
        domain: Some("std".into()),
        episodes: Some(crate::params::Episodes::Count(3)),
        sims: Some(64),
        observations: Some("ground-truth".into()),
        actors: Some(vec!["world".into(), "learner".into()]),
        ..Overrides::default()
    };
    let c = Config::parse("[run]\nepisodes = 9\nseed = 4\n", &file(), &overrides).expect("ok");
    assert_eq!(c.run.domain, DomainKind::Std);
    assert_eq!(c.run.truth, vec![10, 20]);
    assert_eq!(c.run.episodes, crate::params::Episodes::Count(3));
    assert_eq!(c.run.seed, 4);
    assert_eq!(c.planner.sims, Some(64));
    assert_eq!(c.actors.start, vec![Actor::World, Actor::Learner]);
    assert_eq!(c.world.observations, ObservationMode::GroundTruth);

    let bad = Overrides {
        deadline_ms: Some(0),
        ..Overrides::default()
    };
    let e = Config::parse("[planner]\ndeadline_ms = 10\n", &file(), &bad).expect_err("bad");
    assert_eq!(
        e.to_string(),
        "command line: planner.deadline_ms: must be >= 1 (got 0)"
    );
    let e = Config::load(None, &bad).expect_err("bad");
    assert!(
        e.to_string()
            .starts_with("command line: planner.deadline_ms")
    );
}

#[test]
fn embedded_default_errors_say_so() {
    let e = Config::parse(
        "[run]\nseed = -1\n",
        &Origin::Embedded,
        &Overrides::default(),
    )
    .expect_err("bad");
    assert!(
        e.to_string()
            .starts_with("<embedded default config>:2: run.seed: "),
        "{e}"
    );
}

#[test]
fn to_toml_round_trips() {
    let overrides = Overrides {
        domain: Some("std".into()),
        truth: Some(vec![30, 10]),
        sims: Some(10),
        out: Some("/tmp/robrl run".into()),
        time_scale: Some(2.5),
        mode: Some("realtime".into()),
        ..Overrides::default()
    };
    for config in [
        Config::default(),
        Config::load(None, &overrides).expect("ok"),
    ] {
        let text = config.to_toml().expect("toml");
        let back = parse(&text).expect("parses back");
        assert_eq!(back, config, "{text}");
    }
}

#[test]
fn actor_names_round_trip() {
    for actor in Actor::ALL {
        assert_eq!(Actor::parse(actor.name()), Some(actor));
        assert_eq!(actor.to_string(), actor.name());
    }
    assert_eq!(Actor::parse("wrld"), None);
}

#[test]
fn the_doc_table_has_a_row_for_every_key() {
    fn keys(prefix: &str, table: &toml::Table, out: &mut Vec<String>) {
        for (key, value) in table {
            let path = if prefix.is_empty() {
                key.clone()
            } else {
                format!("{prefix}.{key}")
            };
            match value {
                toml::Value::Table(inner) => keys(&path, inner, out),
                _ => out.push(path),
            }
        }
    }
    let mut config = Config::default();
    config.planner.sims = Some(1);
    let table: toml::Table = config.to_toml().expect("toml").parse().expect("parses");
    let mut all = Vec::new();
    keys("", &table, &mut all);
    assert_eq!(all.len(), 56, "{all:?}");
    let doc = include_str!("mod.rs");
    for key in all {
        assert!(
            doc.contains(&format!("//! | `{key}` |")),
            "no doc row for {key}"
        );
    }
}

#[test]
fn sample_messages_read_well() {
    // Shown in the report; also checks that no message spans lines.
    for text in [
        "[planner]\ndeadline_ms = 0\n",
        "[actors]\nplannr = 1\n",
        "[run]\ntruth = [0, 0, 1]\n",
    ] {
        let message = error(text);
        println!("{message}");
        assert!(!message.contains('\n'));
    }
}

#[test]
fn ground_truth_from_the_flag_drops_perception_from_the_default_actors_only() {
    let flag = Overrides {
        observations: Some("ground-truth".into()),
        ..Overrides::default()
    };
    // The embedded default lists all five actors; the flag takes perception out.
    let c = Config::load(None, &flag).expect("the embedded default with ground truth");
    assert_eq!(c.world.observations, ObservationMode::GroundTruth);
    assert_eq!(
        c.actors.start,
        ActorSettings::default_start(ObservationMode::GroundTruth)
    );
    // So does a file whose list is the default one (a copy of deploy/robrl.toml).
    let copy = Config::parse(DEFAULT_TOML, &file(), &flag).expect("a copy of the default");
    assert!(!copy.actors.start.contains(&Actor::Perception));
    // A list of the user's own stays as written, and is an error naming both keys.
    let own =
        "[actors]\nstart = [\"perception\", \"world\", \"controller\", \"planner\", \"learner\"]\n";
    let e = Config::parse(own, &file(), &flag).expect_err("perception without frames");
    let line = e.to_string();
    assert!(
        line.starts_with("robrl.toml:2: actors.start: ") && line.contains("world.observations"),
        "{line}"
    );
    // The file alone choosing ground truth with perception listed: the same error.
    let both = "[world]\nobservations = \"ground-truth\"\n[actors]\nstart = [\"world\", \"perception\", \"controller\", \"planner\", \"learner\"]\n";
    assert!(error(both).contains("actors.start"), "{}", error(both));
}

#[test]
fn tools_and_truth_agree_in_a_file_and_on_the_command_line() {
    let e = error("[run]\ntruth = [1, 0]\n");
    assert_eq!(
        e,
        "robrl.toml:2: run.truth: 1,0 has 2 tools, run.tools is 3: give --tools 2 to change the task"
    );
    let c = parse("[run]\ntruth = [1, 0]\ntools = 2\n").expect("tools given");
    assert_eq!(c.run.truth, vec![1, 0]);
    let c = parse("[run]\ntools = 4\n").expect("tools alone");
    assert_eq!(c.run.truth, vec![0, 1, 2, 3]);
    // The resolved config says the tools and parses back.
    let again = Config::parse(&c.to_toml().expect("toml"), &file(), &Overrides::default());
    assert_eq!(again.expect("round trip"), c);
    let flag = Overrides {
        truth: Some(vec![0, 1]),
        ..Overrides::default()
    };
    let e = Config::load(None, &flag).expect_err("a 2-tool truth on a 3-tool task");
    assert_eq!(e.flag(), Some("truth"));
    let with_tools = Overrides {
        tools: Some(2),
        ..flag
    };
    assert_eq!(
        Config::load(None, &with_tools)
            .expect("--tools 2")
            .run
            .truth,
        vec![0, 1]
    );
    let std = Overrides {
        domain: Some("std".into()),
        tools: Some(3),
        ..Overrides::default()
    };
    let e = Config::load(None, &std).expect_err("tools on std");
    assert_eq!(e.flag(), Some("tools"));
    assert!(
        e.to_string()
            .ends_with("run.tools: does not apply to domain std"),
        "{e}"
    );
}

#[test]
fn a_value_is_blamed_on_the_flag_that_gave_it_or_on_the_file() {
    let flag = Overrides {
        episodes: Some(crate::params::Episodes::Count(0)),
        ..Overrides::default()
    };
    let e = Config::parse("", &file(), &flag).expect_err("zero episodes");
    assert_eq!(e.flag(), Some("episodes"));
    let e = error("[run]\nepisodes = 0\n");
    assert_eq!(e, "robrl.toml:2: run.episodes: must be >= 1 (got 0)");
    let e = parse("[run]\nepisodes = 0\n").expect_err("zero episodes");
    assert_eq!(e.flag(), None, "the file's value is not the flag's");
}

#[test]
fn the_resolved_config_writes_f32_settings_as_set() {
    let text = parse("[learner.prior]\nlr = 0.001\ndropout = 0.15\n")
        .expect("valid")
        .to_toml()
        .expect("toml");
    // Whole lines: not 0.0010000000474974513 nor 0.15000000596046448.
    assert!(text.contains("\nlr = 0.001\n"), "{text}");
    assert!(text.contains("\ndropout = 0.15\n"), "{text}");
}

#[test]
fn the_planner_kind_is_the_papers_unless_set_and_written_only_when_not() {
    use robrl_actors::planner::PlannerKind;
    let paper = parse("").expect("defaults");
    assert_eq!(paper.planner.kind, PlannerKind::Paper);
    assert!(!paper.to_toml().expect("toml").contains("kind"));
    let guided = parse("[planner]\nkind = \"guided\"\n").expect("a planner");
    assert_eq!(guided.planner.kind, PlannerKind::Guided);
    assert!(
        guided
            .to_toml()
            .expect("toml")
            .contains("kind = \"guided\"")
    );
    let e = error("[planner]\nkind = \"fast\"\n");
    assert!(e.starts_with("robrl.toml:2") && e.contains("fast"), "{e}");
    assert!(!e.contains('\n'), "one line: {e}");
}
