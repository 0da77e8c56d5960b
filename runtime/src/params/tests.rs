use super::*;
use crate::domain::{DomainKind, WorldParams};

#[test]
fn every_field_has_a_key_or_a_flag() {
    use Field::*;
    let all = [
        Domain,
        Truth,
        HumanClocks,
        PCorrect,
        PriorPCorrect,
        Episodes,
        Out,
        Sims,
        DeadlineMs,
        Exploration,
        Trees,
        Particles,
        Attempts,
        OnlineLr,
        OnlineSteps,
        UpdateChunks,
        StageDuration,
        PriorCache,
        SnapshotEvery,
        PriorEpochs,
        PriorSamples,
        PriorLr,
        PriorHidden,
        PriorDropout,
        WorldMode,
        TimeScale,
        Observations,
        Cameras,
        CameraFps,
        MaxRestarts,
        WindowS,
        BackoffInitialMs,
        BackoffMaxMs,
        StableS,
        HeartbeatTimeoutMs,
        ProgressTimeoutS,
        GraceMs,
        Depth,
        Table,
        ActorsStart,
    ];
    for field in all {
        assert!(field.key().or(field.flag()).is_some(), "{field:?}");
        assert_ne!(field.name(), "?");
    }
    assert_eq!(DeadlineMs.key(), Some("planner.deadline_ms"));
    assert_eq!(DeadlineMs.flag(), Some("deadline-ms"));
    assert_eq!(OnlineLr.to_string(), "learner.online_lr");
    assert_eq!(OnlineLr.flag(), Some("online-lr"));
    assert_eq!(StageDuration.to_string(), "stage-duration");
}

#[test]
fn the_planner_ranges() {
    let ok = PlannerParams {
        sims: Some(8),
        deadline_ms: Some(MAX_DEADLINE_MS),
        exploration: None,
        trees: 2,
        kind: robrl_actors::planner::PlannerKind::Paper,
    };
    let checked = ok.check(DomainKind::Std).expect("valid");
    assert_eq!(checked.exploration, DomainKind::Std.default_exploration());
    assert_eq!(checked.deadline, Some(std::time::Duration::from_secs(600)));
    let e = PlannerParams {
        deadline_ms: Some(0),
        ..ok.clone()
    }
    .check(DomainKind::Otd)
    .unwrap_err();
    assert_eq!(e.to_string(), "planner.deadline_ms: must be >= 1 (got 0)");
    let e = PlannerParams {
        sims: Some(0),
        ..ok.clone()
    }
    .check(DomainKind::Otd)
    .unwrap_err();
    assert_eq!(e.field, Field::Sims);
    let e = PlannerParams {
        exploration: Some(f64::NAN),
        ..ok.clone()
    }
    .check(DomainKind::Otd)
    .unwrap_err();
    assert_eq!(e.field, Field::Exploration);
    assert_eq!(ok.check(DomainKind::Otd).expect("valid").trees, 2);
    let guided = PlannerParams {
        kind: robrl_actors::planner::PlannerKind::Guided,
        ..ok.clone()
    };
    assert_eq!(
        guided.check(DomainKind::Std).expect("valid").exploration,
        300.0
    );
    assert_eq!(
        guided.check(DomainKind::Otd).expect("valid").exploration,
        300.0
    );
    for trees in [0, MAX_TREES + 1] {
        let e = PlannerParams {
            trees,
            ..ok.clone()
        }
        .check(DomainKind::Otd)
        .unwrap_err();
        assert_eq!(e.field, Field::Trees, "{trees}");
    }
}

#[test]
fn the_prior_and_belief_ranges() {
    let prior = PriorParams::default();
    assert_eq!(
        prior.check(DomainKind::Otd).expect("the defaults").samples,
        3000
    );
    let cases = [
        (
            PriorParams {
                epochs: 0,
                ..prior.clone()
            },
            Field::PriorEpochs,
        ),
        (
            PriorParams {
                samples: Some(0),
                ..prior.clone()
            },
            Field::PriorSamples,
        ),
        (
            PriorParams {
                lr: 0.0,
                ..prior.clone()
            },
            Field::PriorLr,
        ),
        (
            PriorParams {
                hidden: 4097,
                ..prior.clone()
            },
            Field::PriorHidden,
        ),
        (
            PriorParams {
                dropout: 1.0,
                ..prior.clone()
            },
            Field::PriorDropout,
        ),
    ];
    for (params, field) in cases {
        assert_eq!(params.check(DomainKind::Otd).unwrap_err().field, field);
    }
    let e = PriorParams { lr: -0.1, ..prior }
        .check(DomainKind::Otd)
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "learner.prior.lr: must be > 0 and finite (got -0.1)"
    );
    let belief = BeliefParams::default();
    assert_eq!(belief.check().expect("the defaults"), Default::default());
    let e = BeliefParams {
        online_lr: -0.5,
        ..belief.clone()
    }
    .check()
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "learner.online_lr: must be >= 0 and finite (got -0.5)"
    );
    let e = BeliefParams {
        attempts: 0,
        ..belief.clone()
    }
    .check()
    .unwrap_err();
    assert_eq!(e.field, Field::Attempts);
    for (steps, message) in [
        (0, "learner.online_steps: must be >= 1 (got 0)"),
        (65, "learner.online_steps: must be <= 64 (got 65)"),
    ] {
        let e = BeliefParams {
            online_steps: steps,
            ..belief.clone()
        }
        .check()
        .unwrap_err();
        assert_eq!(e.to_string(), message);
    }
    for (chunks, message) in [
        (0, "learner.update_chunks: must be >= 1 (got 0)"),
        (257, "learner.update_chunks: must be <= 256 (got 257)"),
    ] {
        let e = BeliefParams {
            update_chunks: chunks,
            ..belief.clone()
        }
        .check()
        .unwrap_err();
        assert_eq!(e.to_string(), message);
    }
    let eight = BeliefParams {
        online_steps: 8,
        update_chunks: 2,
        ..belief
    };
    let checked = eight.check().expect("in range");
    assert_eq!((checked.sgd_steps, checked.update_chunks), (8, 2));
}

#[test]
fn world_errors_name_their_parameter() {
    let run = RunParams {
        world: WorldParams::new(DomainKind::Otd),
        tools: None,
        episodes: 3,
    };
    assert_eq!(run.check().expect("valid").truth, vec![0, 1, 2]);
    let e = RunParams {
        episodes: 10_001,
        ..run.clone()
    }
    .check()
    .unwrap_err();
    assert_eq!(e.to_string(), "run.episodes: must be <= 10000 (got 10001)");
    let clocks = WorldParams {
        human_clocks: true,
        ..WorldParams::new(DomainKind::Otd)
    };
    let (world, _) = check_world(&clocks, Field::PCorrect).expect("otd has a clock too");
    assert!(world.human_clocks());
    let noisy = WorldParams {
        p_correct: 0.5,
        ..WorldParams::new(DomainKind::Std)
    };
    assert_eq!(
        check_world(&noisy, Field::PriorPCorrect).unwrap_err().field,
        Field::PriorPCorrect
    );
}

#[test]
fn a_truth_of_another_length_than_the_tools_is_refused_unless_the_tools_say_so() {
    let with = |domain, truth: Option<Vec<u32>>, tools| RunParams {
        world: WorldParams {
            truth,
            ..WorldParams::new(domain)
        },
        tools,
        episodes: 1,
    };
    let e = with(DomainKind::Otd, Some(vec![0, 1]), None)
        .check()
        .unwrap_err();
    assert_eq!(e.field, Field::Truth);
    assert_eq!(
        e.problem.to_string(),
        "0,1 has 2 tools, run.tools is 3: give --tools 2 to change the task"
    );
    let e = with(DomainKind::Otd, Some(vec![0, 1]), Some(4))
        .check()
        .unwrap_err();
    assert_eq!(e.field, Field::Truth, "{e}");
    let two = with(DomainKind::Otd, Some(vec![1, 0]), Some(2))
        .check()
        .expect("explicit tools");
    assert_eq!(two.truth, vec![1, 0]);
    let four = with(DomainKind::Otd, None, Some(4))
        .check()
        .expect("tools alone");
    assert_eq!(four.truth, vec![0, 1, 2, 3]);
    assert_eq!(
        with(DomainKind::Otd, None, Some(9))
            .check()
            .unwrap_err()
            .field,
        Field::Tools
    );
    let e = with(DomainKind::Std, None, Some(3)).check().unwrap_err();
    assert_eq!(e.to_string(), "run.tools: does not apply to domain std");
    assert_eq!(
        with(DomainKind::Std, Some(vec![20, 10]), None)
            .check()
            .expect("std has no tools setting")
            .truth,
        vec![20, 10]
    );
}
