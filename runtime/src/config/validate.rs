//! Checks a [`RawConfig`] into a [`Config`] (the ranges of the table in the module doc), applies
//! command-line overrides, and turns a checked config back into its raw form.

use std::path::Path;
use std::time::Duration;

use robrl_actors::camera::schedule::pause_between_steps_ns;
use robrl_actors::learner::prior::PriorTraining;

use super::raw::{
    RawActors, RawConfig, RawLearner, RawPerception, RawPlanner, RawPrior, RawRun, RawSupervisor,
    RawWorld,
};
use super::{
    ActorSettings, CameraConditions, Config, LearnerSettings, ObservationMode, Overrides,
    PerceptionSettings, PlannerSettings, RunSettings, SupervisorSettings, WorldMode, WorldSettings,
};
use crate::domain::{DomainKind, WorldError, WorldParams};
use crate::wire::Actor;

/// A checked value that is out of range: its key path and why.
#[derive(Debug, PartialEq)]
pub(crate) struct Bad {
    pub key: &'static str,
    pub reason: String,
}

fn bad(key: &'static str, reason: impl Into<String>) -> Bad {
    Bad {
        key,
        reason: reason.into(),
    }
}

/// `value` if it lies in `min..=max`.
fn within(key: &'static str, value: u64, min: u64, max: u64) -> Result<u64, Bad> {
    if value < min {
        Err(bad(key, format!("must be >= {min} (got {value})")))
    } else if value > max {
        Err(bad(key, format!("must be <= {max} (got {value})")))
    } else {
        Ok(value)
    }
}

fn at_least_one(key: &'static str, value: u64) -> Result<u64, Bad> {
    within(key, value, 1, u64::MAX)
}

fn positive_finite(key: &'static str, value: f64) -> Result<f64, Bad> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(bad(key, format!("must be > 0 and finite (got {value})")))
    }
}

fn non_empty(key: &'static str, path: &Path) -> Result<(), Bad> {
    if path.as_os_str().is_empty() {
        Err(bad(key, "must not be empty"))
    } else {
        Ok(())
    }
}

/// Checks every value; the first bad one is returned.
pub(crate) fn check(raw: &RawConfig) -> Result<Config, Bad> {
    let run = check_run(&raw.run)?;
    let planner = check_planner(&raw.planner, run.domain)?;
    let supervisor = check_supervisor(&raw.supervisor, planner.deadline)?;
    let world = check_world(&raw.world)?;
    let actors = check_actors(&raw.actors, world.observations)?;
    let perceiving = world.observations == ObservationMode::Perception;
    if perceiving != actors.start.contains(&Actor::Perception) {
        return Err(bad(
            "actors.start",
            if perceiving {
                "must include 'perception' when world.observations = \"perception\""
            } else {
                "'perception' needs world.observations = \"perception\" (it is \"ground-truth\")"
            },
        ));
    }
    let perception = check_perception(&raw.perception, &run, &world)?;
    Ok(Config {
        learner: check_learner(&raw.learner, run.domain)?,
        perception,
        world,
        actors,
        run,
        planner,
        supervisor,
    })
}

fn check_run(raw: &RawRun) -> Result<RunSettings, Bad> {
    let domain: DomainKind = raw
        .domain
        .parse()
        .map_err(|e: crate::names::UnknownName| bad("run.domain", e.to_string()))?;
    let params = WorldParams {
        truth: raw.truth.clone(),
        human_clocks: raw.human_clocks,
        ..WorldParams::new(domain)
    };
    let (world, truth) = params.check().map_err(|e| match e {
        WorldError::NoHumanClocks => bad("run.human_clocks", e.to_string()),
        _ => bad("run.truth", e.to_string()),
    })?;
    non_empty("run.out", &raw.out)?;
    Ok(RunSettings {
        domain,
        truth,
        episodes: within("run.episodes", raw.episodes, 1, 10_000)?,
        seed: raw.seed,
        out: raw.out.clone(),
        human_clocks: raw.human_clocks,
        world,
    })
}

fn check_planner(raw: &RawPlanner, domain: DomainKind) -> Result<PlannerSettings, Bad> {
    let sims = match raw.sims {
        Some(sims) => Some(at_least_one("planner.sims", sims)?),
        None => None,
    };
    let deadline_ms = within("planner.deadline_ms", raw.deadline_ms, 1, 600_000)?;
    let exploration = positive_finite(
        "planner.exploration",
        raw.exploration
            .unwrap_or_else(|| domain.default_exploration()),
    )?;
    Ok(PlannerSettings {
        sims,
        deadline: Duration::from_millis(deadline_ms),
        exploration,
    })
}

fn check_learner(raw: &RawLearner, domain: DomainKind) -> Result<LearnerSettings, Bad> {
    let count = |key, value| -> Result<usize, Bad> {
        let value = at_least_one(key, value)?;
        usize::try_from(value).map_err(|_| bad(key, format!("too large (got {value})")))
    };
    let particles = count("learner.particles", raw.particles)?;
    non_empty("learner.prior_cache", &raw.prior_cache)?;
    let prior = &raw.prior;
    let lr = prior.lr;
    if !(lr.is_finite() && lr > 0.0) {
        return Err(bad(
            "learner.prior.lr",
            format!("must be > 0 and finite (got {lr})"),
        ));
    }
    let dropout = prior.dropout;
    if !(0.0..1.0).contains(&dropout) {
        return Err(bad(
            "learner.prior.dropout",
            format!("must be in [0, 1) (got {dropout})"),
        ));
    }
    Ok(LearnerSettings {
        particles,
        attempts_per_particle: at_least_one("learner.attempts", raw.attempts)?,
        prior_cache: raw.prior_cache.clone(),
        prior: PriorTraining {
            samples: count(
                "learner.prior.samples",
                prior
                    .samples
                    .unwrap_or(domain.default_prior_samples() as u64),
            )?,
            epochs: count("learner.prior.epochs", prior.epochs)?,
            learning_rate: lr,
            hidden: within("learner.prior.hidden", prior.hidden, 1, 4096)? as usize,
            dropout,
            seed: prior.seed,
        },
    })
}

fn check_world(raw: &RawWorld) -> Result<WorldSettings, Bad> {
    let mode = match raw.mode.as_str() {
        "lockstep" => WorldMode::Lockstep,
        "realtime" => WorldMode::Realtime,
        other => {
            return Err(bad(
                "world.mode",
                format!("unknown mode '{other}' (expected lockstep or realtime)"),
            ));
        }
    };
    let time_scale = positive_finite("world.time_scale", raw.time_scale)?;
    if time_scale > 1000.0 {
        return Err(bad(
            "world.time_scale",
            format!("must be <= 1000 (got {time_scale})"),
        ));
    }
    let observations = match raw.observations.as_str() {
        "perception" => ObservationMode::Perception,
        "ground-truth" => ObservationMode::GroundTruth,
        other => {
            return Err(bad(
                "world.observations",
                format!("unknown source '{other}' (expected perception or ground-truth)"),
            ));
        }
    };
    let camera_fps = within("world.camera_fps", u64::from(raw.camera_fps), 21, 240)? as u32;
    let cameras = match raw.cameras.as_str() {
        "clean" => CameraConditions::Clean,
        "noisy" => CameraConditions::Noisy,
        other => {
            return Err(bad(
                "world.cameras",
                format!("unknown conditions '{other}' (expected clean or noisy)"),
            ));
        }
    };
    Ok(WorldSettings {
        mode,
        time_scale,
        observations,
        cameras,
        camera_fps,
    })
}

fn check_supervisor(raw: &RawSupervisor, deadline: Duration) -> Result<SupervisorSettings, Bad> {
    let max_restarts = within("supervisor.max_restarts", raw.max_restarts, 0, 100)?;
    let window_s = within("supervisor.window_s", raw.window_s, 1, 86_400)?;
    let initial = within(
        "supervisor.backoff_initial_ms",
        raw.backoff_initial_ms,
        1,
        60_000,
    )?;
    let max = within(
        "supervisor.backoff_max_ms",
        raw.backoff_max_ms,
        initial,
        600_000,
    )
    .map_err(|e| Bad {
        reason: format!("{} (and >= supervisor.backoff_initial_ms)", e.reason),
        ..e
    })?;
    let stable_s = within("supervisor.stable_s", raw.stable_s, 1, 86_400)?;
    let deadline_ms = u64::try_from(deadline.as_millis()).unwrap_or(u64::MAX);
    let heartbeat = within(
        "supervisor.heartbeat_timeout_ms",
        raw.heartbeat_timeout_ms,
        1,
        600_000,
    )?;
    if heartbeat <= deadline_ms {
        return Err(bad(
            "supervisor.heartbeat_timeout_ms",
            format!(
                "must exceed planner.deadline_ms ({deadline_ms}), or a planning step looks like a hang (got {heartbeat})"
            ),
        ));
    }
    let grace = within("supervisor.grace_ms", raw.grace_ms, 1, 5_000)?;
    Ok(SupervisorSettings {
        max_restarts: max_restarts as u32,
        window: Duration::from_secs(window_s),
        backoff_initial: Duration::from_millis(initial),
        backoff_max: Duration::from_millis(max),
        stable: Duration::from_secs(stable_s),
        heartbeat_timeout: Duration::from_millis(heartbeat),
        grace: Duration::from_millis(grace),
    })
}

/// The cores validate their own tables; the depth stream must also tolerate the pause between
/// two steps' bursts of frames at `world.camera_fps`.
fn check_perception(
    raw: &RawPerception,
    run: &RunSettings,
    world: &WorldSettings,
) -> Result<PerceptionSettings, Bad> {
    raw.depth
        .validate()
        .map_err(|e| bad("perception.depth", e.to_string()))?;
    let n_tools = run.world().n_tools();
    raw.table
        .validate(n_tools)
        .map_err(|e| bad("perception.table", e.to_string()))?;
    let pause_ns = pause_between_steps_ns(world.camera_fps);
    if pause_ns >= raw.depth.stream.max_blind_ns {
        return Err(bad(
            "perception.depth",
            format!(
                "stream.max_blind_ns = {} must exceed the {pause_ns} ns between two steps' frames \
                 at world.camera_fps = {}",
                raw.depth.stream.max_blind_ns, world.camera_fps
            ),
        ));
    }
    Ok(PerceptionSettings {
        depth: raw.depth,
        table: raw.table.clone(),
    })
}

fn check_actors(raw: &RawActors, observations: ObservationMode) -> Result<ActorSettings, Bad> {
    const KEY: &str = "actors.start";
    let Some(names) = &raw.start else {
        return Ok(ActorSettings {
            start: ActorSettings::default_start(observations),
        });
    };
    if names.is_empty() {
        return Err(bad(KEY, "must name at least one actor"));
    }
    let mut start = Vec::with_capacity(names.len());
    for name in names {
        let actor = Actor::parse(name).ok_or_else(|| {
            bad(
                KEY,
                format!(
                    "unknown actor '{name}' (expected world, controller, learner, planner or perception)"
                ),
            )
        })?;
        if start.contains(&actor) {
            return Err(bad(KEY, format!("'{name}' given twice")));
        }
        start.push(actor);
    }
    Ok(ActorSettings { start })
}

/// Applies `overrides` to `raw`; returns the key paths it set.
pub(crate) fn apply(overrides: &Overrides, raw: &mut RawConfig) -> Vec<&'static str> {
    let mut set = Vec::new();
    let mut put = |key: &'static str, present: bool| {
        if present {
            set.push(key);
        }
    };
    let o = overrides;
    put("run.domain", o.domain.is_some());
    put("run.truth", o.truth.is_some());
    put("run.episodes", o.episodes.is_some());
    put("run.seed", o.seed.is_some());
    put("run.out", o.out.is_some());
    put("run.human_clocks", o.human_clocks.is_some());
    put("planner.sims", o.sims.is_some());
    put("planner.deadline_ms", o.deadline_ms.is_some());
    put("planner.exploration", o.exploration.is_some());
    put("learner.particles", o.particles.is_some());
    put("learner.prior_cache", o.prior_cache.is_some());
    put("world.mode", o.mode.is_some());
    put("world.time_scale", o.time_scale.is_some());
    put("world.observations", o.observations.is_some());
    put("actors.start", o.actors.is_some());
    if let Some(v) = &o.domain {
        raw.run.domain.clone_from(v);
    }
    if let Some(v) = &o.truth {
        raw.run.truth = Some(v.clone());
    }
    if let Some(v) = o.episodes {
        raw.run.episodes = v;
    }
    if let Some(v) = o.seed {
        raw.run.seed = v;
    }
    if let Some(v) = &o.out {
        raw.run.out.clone_from(v);
    }
    if let Some(v) = o.human_clocks {
        raw.run.human_clocks = v;
    }
    if let Some(v) = o.sims {
        raw.planner.sims = Some(v);
    }
    if let Some(v) = o.deadline_ms {
        raw.planner.deadline_ms = v;
    }
    if let Some(v) = o.exploration {
        raw.planner.exploration = Some(v);
    }
    if let Some(v) = o.particles {
        raw.learner.particles = v;
    }
    if let Some(v) = &o.prior_cache {
        raw.learner.prior_cache.clone_from(v);
    }
    if let Some(v) = &o.mode {
        raw.world.mode.clone_from(v);
    }
    if let Some(v) = o.time_scale {
        raw.world.time_scale = v;
    }
    if let Some(v) = &o.observations {
        raw.world.observations.clone_from(v);
    }
    if let Some(v) = &o.actors {
        raw.actors.start = Some(v.clone());
    }
    set
}

/// The raw form of a checked config, every value explicit.
pub(crate) fn unchecked(config: &Config) -> RawConfig {
    let ms = |d: Duration| u64::try_from(d.as_millis()).unwrap_or(u64::MAX);
    let s = &config.supervisor;
    RawConfig {
        run: RawRun {
            domain: config.run.domain.name().into(),
            truth: Some(config.run.truth.clone()),
            episodes: config.run.episodes,
            seed: config.run.seed,
            out: config.run.out.clone(),
            human_clocks: config.run.human_clocks,
        },
        planner: RawPlanner {
            sims: config.planner.sims,
            deadline_ms: ms(config.planner.deadline),
            exploration: Some(config.planner.exploration),
        },
        learner: RawLearner {
            particles: config.learner.particles as u64,
            attempts: config.learner.attempts_per_particle,
            prior_cache: config.learner.prior_cache.clone(),
            prior: RawPrior::from(&config.learner.prior),
        },
        world: RawWorld {
            mode: config.world.mode.name().into(),
            time_scale: config.world.time_scale,
            observations: config.world.observations.name().into(),
            cameras: config.world.cameras.name().into(),
            camera_fps: config.world.camera_fps,
        },
        supervisor: RawSupervisor {
            max_restarts: u64::from(s.max_restarts),
            window_s: s.window.as_secs(),
            backoff_initial_ms: ms(s.backoff_initial),
            backoff_max_ms: ms(s.backoff_max),
            stable_s: s.stable.as_secs(),
            heartbeat_timeout_ms: ms(s.heartbeat_timeout),
            grace_ms: ms(s.grace),
        },
        perception: RawPerception {
            depth: config.perception.depth,
            table: config.perception.table.clone(),
        },
        actors: RawActors {
            start: Some(
                config
                    .actors
                    .start
                    .iter()
                    .map(|a| a.name().to_owned())
                    .collect(),
            ),
        },
    }
}
