//! Checks a [`RawConfig`] into a [`Config`] (the ranges of the table in the module doc), applies
//! command-line overrides, and turns a checked config back into its raw form.
//!
//! The sets the command line shares (`[run]`, `[planner]`, `[learner]` and `[learner.prior]`)
//! are checked by their [`crate::params`] types, so each of their ranges is written once; the
//! config-only sets are checked here with the same helpers and [`Problem`]s.

use std::time::Duration;

use robrl_actors::camera::schedule::pause_between_steps_ns;
use robrl_actors::learner::BeliefSettings;
use robrl_actors::learner::belief::PAPER_SGD_STEPS;
use robrl_actors::planner::PlannerKind;

use super::raw::{
    RawActors, RawConfig, RawLearner, RawPerception, RawPlanner, RawPrior, RawRecord, RawRun,
    RawSupervisor, RawWorld,
};
use super::{
    ActorSettings, Config, LearnerSettings, ObservationMode, Overrides, PerceptionSettings,
    PlannerSettings, RecordSettings, RunSettings, SupervisorSettings, WorldSettings,
};
use crate::domain::{DomainKind, WorldParams};
use crate::names::parse_name;
use crate::params::{
    BeliefParams, Episodes, Field, ParamError, PlannerParams, PriorParams, Problem, RunParams,
    non_empty, positive_finite, within,
};
use crate::wire::Actor;

/// Checks every value; the first bad one is returned.
pub(crate) fn check(raw: &RawConfig) -> Result<Config, ParamError> {
    let run = raw.run.check()?;
    let planner = raw.planner.check(run.domain)?;
    let supervisor = raw.supervisor.check(planner.deadline)?;
    let world = raw.world.check()?;
    let actors = raw.actors.check(world.observations)?;
    let perceiving = world.observations == ObservationMode::Perception;
    if perceiving != actors.start.contains(&Actor::Perception) {
        return Err(ParamError::new(
            Field::ActorsStart,
            if perceiving {
                Problem::PerceptionMissing
            } else {
                Problem::PerceptionWithoutFrames
            },
        ));
    }
    let perception = raw.perception.check(&run, &world)?;
    let record = raw.record.check()?;
    Ok(Config {
        record,
        learner: raw.learner.check(run.domain)?,
        perception,
        world,
        actors,
        run,
        planner,
        supervisor,
    })
}

impl RawRecord {
    /// `[record]`: a non-empty file, an `IP:PORT` address.
    fn check(&self) -> Result<RecordSettings, ParamError> {
        if let Some(file) = &self.file {
            non_empty(Field::RecordFile, file)?;
        }
        let live = self
            .live
            .as_deref()
            .map(|text| {
                text.parse().map_err(|_| {
                    ParamError::new(Field::RecordLive, Problem::NotAnAddress(text.to_owned()))
                })
            })
            .transpose()?;
        Ok(RecordSettings {
            file: self.file.clone(),
            live,
        })
    }
}

impl RawRun {
    /// `[run]`: the domain's name, the world and the episodes through [`RunParams`].
    fn check(&self) -> Result<RunSettings, ParamError> {
        let domain: DomainKind = self
            .domain
            .parse()
            .map_err(|e| ParamError::new(Field::Domain, e))?;
        let checked = RunParams {
            world: WorldParams {
                truth: self.truth.clone(),
                human_clocks: self.human_clocks,
                ..WorldParams::new(domain)
            },
            tools: self.tools,
            // An unbounded run is checked as a run of one episode (the world is what matters).
            episodes: self.episodes.count().unwrap_or(1),
        }
        .check()?;
        non_empty(Field::Out, &self.out)?;
        Ok(RunSettings {
            domain,
            truth: checked.truth,
            episodes: match self.episodes {
                Episodes::Count(_) => Episodes::Count(checked.episodes),
                Episodes::Unbounded => Episodes::Unbounded,
            },
            seed: self.seed,
            out: self.out.clone(),
            human_clocks: self.human_clocks,
            world: checked.world,
        })
    }
}

impl RawPlanner {
    /// `[planner]` through [`PlannerParams`]; the robot always has a deadline.
    fn check(&self, domain: DomainKind) -> Result<PlannerSettings, ParamError> {
        let checked = PlannerParams {
            sims: self.sims,
            deadline_ms: Some(self.deadline_ms),
            exploration: self.exploration,
            trees: self.trees.unwrap_or(1),
            kind: self.kind.unwrap_or(PlannerKind::Paper),
        }
        .check(domain)?;
        Ok(PlannerSettings {
            sims: checked.sims,
            // In range: `checked.deadline` is this value, checked.
            deadline: Duration::from_millis(self.deadline_ms),
            exploration: checked.exploration,
            trees: checked.trees,
            kind: checked.kind,
        })
    }
}

impl RawPrior {
    /// The unchecked prior training of `[learner.prior]`.
    fn params(&self) -> PriorParams {
        PriorParams {
            epochs: self.epochs,
            samples: self.samples,
            lr: self.lr,
            hidden: self.hidden,
            dropout: self.dropout,
            seed: self.seed,
        }
    }
}

impl RawLearner {
    /// `[learner]` through [`BeliefParams`] and [`PriorParams`].
    fn check(&self, domain: DomainKind) -> Result<LearnerSettings, ParamError> {
        let paper = BeliefParams::default();
        let belief = BeliefParams {
            particles: self.particles,
            attempts: self.attempts,
            online_steps: self.online_steps.unwrap_or(paper.online_steps),
            update_chunks: self.update_chunks.unwrap_or(paper.update_chunks),
            online_lr: self.online_lr.unwrap_or(paper.online_lr),
            ..paper
        }
        .check()?;
        non_empty(Field::PriorCache, &self.prior_cache)?;
        Ok(LearnerSettings {
            particles: belief.particles,
            attempts_per_particle: belief.attempts_per_particle,
            online_lr: belief.learning_rate,
            sgd_steps: belief.sgd_steps,
            update_chunks: belief.update_chunks,
            prior_cache: self.prior_cache.clone(),
            snapshot_every: self.snapshot_every,
            prior: self.prior.params().check(domain)?,
        })
    }
}

impl RawWorld {
    /// `[world]`.
    fn check(&self) -> Result<WorldSettings, ParamError> {
        let mode = self
            .mode
            .parse()
            .map_err(|e| ParamError::new(Field::WorldMode, e))?;
        let time_scale = positive_finite(Field::TimeScale, self.time_scale)?;
        if time_scale > MAX_TIME_SCALE {
            return Err(ParamError::new(
                Field::TimeScale,
                Problem::AboveFloat {
                    max: MAX_TIME_SCALE,
                    got: time_scale,
                },
            ));
        }
        let observations = self
            .observations
            .parse()
            .map_err(|e| ParamError::new(Field::Observations, e))?;
        let camera_fps = within(Field::CameraFps, u64::from(self.camera_fps), 21, 240)? as u32;
        let cameras = self
            .cameras
            .parse()
            .map_err(|e| ParamError::new(Field::Cameras, e))?;
        Ok(WorldSettings {
            mode,
            time_scale,
            observations,
            cameras,
            camera_fps,
        })
    }
}

/// The fastest simulated time, in simulated seconds per wall second.
const MAX_TIME_SCALE: f64 = 1000.0;

impl RawSupervisor {
    /// `[supervisor]`; the heartbeat timeout must exceed the planning `deadline`.
    fn check(&self, deadline: Duration) -> Result<SupervisorSettings, ParamError> {
        let max_restarts = within(Field::MaxRestarts, self.max_restarts, 0, 100)?;
        let window_s = within(Field::WindowS, self.window_s, 1, 86_400)?;
        let initial = within(Field::BackoffInitialMs, self.backoff_initial_ms, 1, 60_000)?;
        let max = within(Field::BackoffMaxMs, self.backoff_max_ms, initial, 600_000).map_err(
            |e| match e.problem {
                Problem::Below { min, got } => ParamError::new(
                    e.field,
                    Problem::BelowOther {
                        min,
                        got,
                        other: Field::BackoffInitialMs,
                    },
                ),
                _ => e,
            },
        )?;
        let stable_s = within(Field::StableS, self.stable_s, 1, 86_400)?;
        let deadline_ms = u64::try_from(deadline.as_millis()).unwrap_or(u64::MAX);
        let heartbeat = within(
            Field::HeartbeatTimeoutMs,
            self.heartbeat_timeout_ms,
            1,
            600_000,
        )?;
        if heartbeat <= deadline_ms {
            return Err(ParamError::new(
                Field::HeartbeatTimeoutMs,
                Problem::HeartbeatWithinDeadline {
                    deadline_ms,
                    got: heartbeat,
                },
            ));
        }
        let progress_s = within(Field::ProgressTimeoutS, self.progress_timeout_s, 1, 86_400)?;
        if progress_s.saturating_mul(1_000) <= heartbeat {
            return Err(ParamError::new(
                Field::ProgressTimeoutS,
                Problem::ProgressWithinHeartbeat {
                    heartbeat_ms: heartbeat,
                    got: progress_s,
                },
            ));
        }
        let grace = within(Field::GraceMs, self.grace_ms, 1, 5_000)?;
        Ok(SupervisorSettings {
            max_restarts: max_restarts as u32,
            window: Duration::from_secs(window_s),
            backoff_initial: Duration::from_millis(initial),
            backoff_max: Duration::from_millis(max),
            stable: Duration::from_secs(stable_s),
            heartbeat_timeout: Duration::from_millis(heartbeat),
            progress_timeout: Duration::from_secs(progress_s),
            grace: Duration::from_millis(grace),
        })
    }
}

impl RawPerception {
    /// The cores validate their own tables; the depth stream must also tolerate the pause
    /// between two steps' bursts of frames at `world.camera_fps`.
    fn check(
        &self,
        run: &RunSettings,
        world: &WorldSettings,
    ) -> Result<PerceptionSettings, ParamError> {
        self.depth
            .validate()
            .map_err(|e| ParamError::new(Field::Depth, e))?;
        self.table
            .validate(run.world().n_tools())
            .map_err(|e| ParamError::new(Field::Table, e))?;
        let pause_ns = pause_between_steps_ns(world.camera_fps);
        if pause_ns >= self.depth.stream.max_blind_ns {
            return Err(ParamError::new(
                Field::Depth,
                Problem::BlindSpanTooShort {
                    max_blind_ns: self.depth.stream.max_blind_ns,
                    pause_ns,
                    camera_fps: world.camera_fps,
                },
            ));
        }
        Ok(PerceptionSettings {
            depth: self.depth,
            table: self.table.clone(),
        })
    }
}

impl RawActors {
    /// `[actors]`: distinct actor names; unset: the actors `observations` needs.
    fn check(&self, observations: ObservationMode) -> Result<ActorSettings, ParamError> {
        let Some(names) = &self.start else {
            return Ok(ActorSettings {
                start: ActorSettings::default_start(observations),
            });
        };
        let bad = |problem: Problem| ParamError::new(Field::ActorsStart, problem);
        if names.is_empty() {
            return Err(bad(Problem::NoActors));
        }
        let mut start = Vec::with_capacity(names.len());
        for name in names {
            let actor =
                parse_name("actor", &Actor::ALL, Actor::name, name).map_err(|e| bad(e.into()))?;
            if start.contains(&actor) {
                return Err(bad(Problem::Twice(name.clone())));
            }
            start.push(actor);
        }
        Ok(ActorSettings { start })
    }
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
    put("run.tools", o.tools.is_some());
    put("run.episodes", o.episodes.is_some());
    put("run.seed", o.seed.is_some());
    put("run.out", o.out.is_some());
    put("run.human_clocks", o.human_clocks.is_some());
    put("planner.sims", o.sims.is_some());
    put("planner.deadline_ms", o.deadline_ms.is_some());
    put("planner.exploration", o.exploration.is_some());
    put("planner.trees", o.trees.is_some());
    put("planner.kind", o.kind.is_some());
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
    if let Some(v) = o.tools {
        raw.run.tools = Some(v);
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
    if let Some(v) = o.trees {
        raw.planner.trees = Some(v);
    }
    if let Some(v) = o.kind {
        raw.planner.kind = Some(v);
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
        // The actors that come with the observations: a list that is the default for the
        // observations the file had (the embedded default's list, or a copy of it) follows
        // the flag; any other list stays as written and is checked against it.
        let had = raw.world.observations.parse::<ObservationMode>().ok();
        let given = v.parse::<ObservationMode>().ok();
        if let (Some(had), Some(given), Some(start)) = (had, given, &raw.actors.start) {
            let default: Vec<&str> = ActorSettings::default_start(had)
                .iter()
                .map(|a| a.name())
                .collect();
            if o.actors.is_none() && *start == default {
                raw.actors.start = Some(
                    ActorSettings::default_start(given)
                        .iter()
                        .map(|a| a.name().to_owned())
                        .collect(),
                );
            }
        }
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
            tools: match config.run.domain {
                DomainKind::Otd => Some(config.run.truth.len() as u64),
                DomainKind::Std => None,
            },
            episodes: config.run.episodes,
            seed: config.run.seed,
            out: config.run.out.clone(),
            human_clocks: config.run.human_clocks,
        },
        planner: RawPlanner {
            sims: config.planner.sims,
            deadline_ms: ms(config.planner.deadline),
            exploration: Some(config.planner.exploration),
            trees: (config.planner.trees != 1).then_some(config.planner.trees as u64),
            kind: (config.planner.kind != PlannerKind::Paper).then_some(config.planner.kind),
        },
        learner: RawLearner {
            particles: config.learner.particles as u64,
            attempts: config.learner.attempts_per_particle,
            online_steps: (config.learner.sgd_steps != PAPER_SGD_STEPS)
                .then_some(u64::from(config.learner.sgd_steps)),
            update_chunks: (config.learner.update_chunks != 1)
                .then_some(u64::from(config.learner.update_chunks)),
            online_lr: (config.learner.online_lr != BeliefSettings::default().learning_rate)
                .then_some(config.learner.online_lr),
            prior_cache: config.learner.prior_cache.clone(),
            snapshot_every: config.learner.snapshot_every,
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
            progress_timeout_s: s.progress_timeout.as_secs(),
            grace_ms: ms(s.grace),
        },
        perception: RawPerception {
            depth: config.perception.depth,
            table: config.perception.table.clone(),
        },
        record: RawRecord {
            file: config.record.file.clone(),
            live: config.record.live.map(|a| a.to_string()),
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
