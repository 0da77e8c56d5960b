//! The parameter sets the command line and the robot config share, each with its `check()`.

use std::time::Duration;

use robrl_actors::learner::BeliefSettings;
use robrl_actors::learner::prior::PriorTraining;
use robrl_actors::planner::PlannerKind;

use super::{Field, Number, ParamError, Problem, at_least_one, count, positive_finite, within};
use crate::domain::{DomainKind, World, WorldError, WorldParams};

/// The longest planning deadline per step (10 minutes).
pub const MAX_DEADLINE_MS: u64 = 600_000;

/// The most episodes of a run.
pub const MAX_EPISODES: u64 = 10_000;

/// The number of tools of an OTD task unless told otherwise (`run.tools`, `--tools`).
pub const DEFAULT_TOOLS: u64 = 3;

/// The most root-parallel search trees per step.
pub const MAX_TREES: u64 = 64;

/// The most SGD steps per accepted particle and real step.
pub const MAX_ONLINE_STEPS: u64 = 64;
/// Most chunks of a belief update (`--update-chunks`).
pub const MAX_UPDATE_CHUNKS: u64 = 256;

/// The widest hidden layer of the networks.
pub const MAX_HIDDEN: u64 = 4096;

/// The planner's settings, unchecked.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannerParams {
    /// Simulations per step; `None`: until the deadline.
    pub sims: Option<u64>,
    /// Planning deadline per step in milliseconds; `None`: none.
    pub deadline_ms: Option<u64>,
    /// UCB1 exploration constant; `None`: the domain's.
    pub exploration: Option<f64>,
    /// Root-parallel search trees, each with its share of the simulations.
    pub trees: u64,
    /// The planner (`--planner`, `planner.kind`).
    pub kind: PlannerKind,
}

/// The planner's settings, checked.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannerSettings {
    /// Simulations per step (>= 1); `None`: until the deadline.
    pub sims: Option<u64>,
    /// Planning deadline per step (1 ms..=10 min), if any.
    pub deadline: Option<Duration>,
    /// UCB1 exploration constant (> 0, finite).
    pub exploration: f64,
    /// Root-parallel search trees (1..=64; 1: the one-tree search).
    pub trees: usize,
    /// The planner.
    pub kind: PlannerKind,
}

impl PlannerParams {
    /// Checks the settings for a planner on `domain`.
    pub fn check(&self, domain: DomainKind) -> Result<PlannerSettings, ParamError> {
        let sims = self
            .sims
            .map(|sims| at_least_one(Field::Sims, sims))
            .transpose()?;
        let deadline = self
            .deadline_ms
            .map(|ms| within(Field::DeadlineMs, ms, 1, MAX_DEADLINE_MS).map(Duration::from_millis))
            .transpose()?;
        let exploration = positive_finite(
            Field::Exploration,
            self.exploration
                .unwrap_or_else(|| default_exploration(domain, self.kind)),
        )?;
        let trees = within(Field::Trees, self.trees, 1, MAX_TREES)? as usize;
        Ok(PlannerSettings {
            sims,
            deadline,
            exploration,
            trees,
            kind: self.kind,
        })
    }
}

/// The exploration constant of `kind` on `domain` unless one is given: the paper planner's
/// per-domain constant ([`DomainKind::default_exploration`], OTD 300, STD 500), and 300 for the
/// guided planner on both (docs/planning.md: with informative rollouts STD's 500 over-explores,
/// (30,30) scores 146.6 at 500 and its optimum 170.087 at 300).
pub fn default_exploration(domain: DomainKind, kind: PlannerKind) -> f64 {
    match kind {
        PlannerKind::Paper => domain.default_exploration(),
        PlannerKind::Guided => 300.0,
    }
}

/// The belief's settings, unchecked.
#[derive(Clone, Debug, PartialEq)]
pub struct BeliefParams {
    /// Belief particles.
    pub particles: u64,
    /// Belief-update attempt cap, per particle.
    pub attempts: u64,
    /// Online SGD learning rate per accepted particle.
    pub online_lr: f32,
    /// SGD steps per accepted particle and real step.
    pub online_steps: u64,
    /// Chunks of the belief update, run on the cores at once (1: the paper's draws).
    pub update_chunks: u64,
    /// Rewards count as evidence in the belief update (experimental).
    pub reward_evidence: bool,
}

impl Default for BeliefParams {
    /// The learner's own defaults.
    fn default() -> Self {
        let settings = BeliefSettings::default();
        Self {
            particles: settings.particles as u64,
            attempts: settings.attempts_per_particle,
            online_lr: settings.learning_rate,
            online_steps: u64::from(settings.sgd_steps),
            update_chunks: u64::from(settings.update_chunks),
            reward_evidence: settings.reward_evidence,
        }
    }
}

impl BeliefParams {
    /// Checks the settings: particles and attempts >= 1, the learning rate >= 0 and finite.
    pub fn check(&self) -> Result<BeliefSettings, ParamError> {
        let lr = self.online_lr;
        if !(lr.is_finite() && lr >= 0.0) {
            return Err(ParamError::new(
                Field::OnlineLr,
                Problem::Negative(Number::F32(lr)),
            ));
        }
        Ok(BeliefSettings {
            particles: count(Field::Particles, self.particles)?,
            attempts_per_particle: at_least_one(Field::Attempts, self.attempts)?,
            learning_rate: lr,
            sgd_steps: within(Field::OnlineSteps, self.online_steps, 1, MAX_ONLINE_STEPS)? as u32,
            update_chunks: within(
                Field::UpdateChunks,
                self.update_chunks,
                1,
                MAX_UPDATE_CHUNKS,
            )? as u32,
            reward_evidence: self.reward_evidence,
        })
    }
}

/// How a prior ensemble is trained, unchecked.
#[derive(Clone, Debug, PartialEq)]
pub struct PriorParams {
    /// Full-batch epochs per member.
    pub epochs: u64,
    /// Random-policy transitions per member; `None`: the domain's default.
    pub samples: Option<u64>,
    /// Learning rate.
    pub lr: f32,
    /// Hidden width of the networks.
    pub hidden: u64,
    /// Dropout rate.
    pub dropout: f32,
    /// Seed of the ensemble.
    pub seed: u64,
}

impl Default for PriorParams {
    /// The learner's own defaults; the data size is the domain's.
    fn default() -> Self {
        let t = PriorTraining::default();
        Self {
            epochs: t.epochs as u64,
            samples: None,
            lr: t.learning_rate,
            hidden: t.hidden as u64,
            dropout: t.dropout,
            seed: t.seed,
        }
    }
}

impl From<&PriorTraining> for PriorParams {
    fn from(t: &PriorTraining) -> Self {
        Self {
            epochs: t.epochs as u64,
            samples: Some(t.samples as u64),
            lr: t.learning_rate,
            hidden: t.hidden as u64,
            dropout: t.dropout,
            seed: t.seed,
        }
    }
}

impl PriorParams {
    /// Checks the settings for a prior of `domain`: epochs and samples >= 1, the learning rate
    /// > 0 and finite, the width in 1..=4096, the dropout in [0, 1).
    pub fn check(&self, domain: DomainKind) -> Result<PriorTraining, ParamError> {
        let lr = self.lr;
        if !(lr.is_finite() && lr > 0.0) {
            return Err(ParamError::new(
                Field::PriorLr,
                Problem::NotPositive(Number::F32(lr)),
            ));
        }
        let dropout = self.dropout;
        if !(0.0..1.0).contains(&dropout) {
            return Err(ParamError::new(
                Field::PriorDropout,
                Problem::NotARate(Number::F32(dropout)),
            ));
        }
        let samples = self
            .samples
            .unwrap_or(domain.default_prior_samples() as u64);
        Ok(PriorTraining {
            samples: count(Field::PriorSamples, samples)?,
            epochs: count(Field::PriorEpochs, self.epochs)?,
            learning_rate: lr,
            hidden: within(Field::PriorHidden, self.hidden, 1, MAX_HIDDEN)? as usize,
            dropout,
            seed: self.seed,
        })
    }
}

/// A run's world and length, unchecked.
#[derive(Clone, Debug, PartialEq)]
pub struct RunParams {
    /// The world.
    pub world: WorldParams,
    /// The number of tools (otd only); `None`: the truth's, which must then be
    /// [`DEFAULT_TOOLS`].
    pub tools: Option<u64>,
    /// Episodes of the run.
    pub episodes: u64,
}

/// A run's world and length, checked.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckedRun {
    /// The true world.
    pub world: World,
    /// The truth it was built from.
    pub truth: Vec<u32>,
    /// Episodes (1..=10000).
    pub episodes: u64,
}

impl RunParams {
    /// Checks the tools against the truth, the world, then the episodes.
    pub fn check(&self) -> Result<CheckedRun, ParamError> {
        let world = WorldParams {
            truth: resolve_truth(self.world.domain, self.world.truth.as_deref(), self.tools)?,
            ..self.world.clone()
        };
        let (world, truth) = check_world(&world, Field::PCorrect)?;
        Ok(CheckedRun {
            world,
            truth,
            episodes: within(Field::Episodes, self.episodes, 1, MAX_EPISODES)?,
        })
    }
}

/// The truth of a task of `domain` with `tools` tools: `truth` when its length is the number
/// of tools (given, or [`DEFAULT_TOOLS`]), the order `0..tools` when only the number is given,
/// `None` (the domain's default) when neither is; `tools` on another domain than otd is refused.
/// So `--truth 0,1` alone never turns a 3-tool task into a 2-tool one.
pub fn resolve_truth(
    domain: DomainKind,
    truth: Option<&[u32]>,
    tools: Option<u64>,
) -> Result<Option<Vec<u32>>, ParamError> {
    if domain != DomainKind::Otd {
        super::otd_only(Field::Tools, domain, tools.is_some())?;
        return Ok(truth.map(<[u32]>::to_vec));
    }
    let max = robrl_domains::workspace::MAX_TOOLS as u64;
    let n = match tools {
        Some(n) => within(Field::Tools, n, 1, max)?,
        None => DEFAULT_TOOLS,
    };
    match truth {
        Some(order) if order.len() as u64 != n => Err(ParamError::new(
            Field::Truth,
            Problem::TruthNotTools {
                truth: order.to_vec(),
                tools: n,
            },
        )),
        Some(order) => Ok(Some(order.to_vec())),
        None if tools.is_some() => Ok(Some((0..n as u32).collect())),
        None => Ok(None),
    }
}

/// The world of `params`; an error about its accuracy names `p_correct` (`--p-correct` or
/// `--prior-p-correct`).
pub fn check_world(
    params: &WorldParams,
    p_correct: Field,
) -> Result<(World, Vec<u32>), ParamError> {
    params.check().map_err(|e| {
        let field = match e {
            WorldError::Truth(_) => Field::Truth,
            WorldError::PCorrect(_) | WorldError::NoImperfectObservations => p_correct,
            WorldError::StageDuration(_) | WorldError::NoStageDuration => Field::StageDuration,
        };
        ParamError::new(field, e)
    })
}
