//! Validated experiment settings: parsed once from the command line, checked, then trusted.
//!
//! The ranges shared with the robot config are the parameter sets' of [`crate::params`] (and
//! the world's, [`crate::domain::WorldParams`]); a bad value names its flag.
//!
//! | Name | Default | Meaning | Range |
//! |---|---|---|---|
//! | domain | otd | `otd` or `std` | |
//! | agent | pomcp-true | comma-separated agents | `pomcp-true`, `random`, `factored`, `baddr`, `trans`, `obs`, `drqn`, `rppo` (model-free baselines, docs/baselines.md) |
//! | truth | 0,1,2 (otd), 10,20 (std) | tool order / two speeds | a permutation / two speeds of {10,20,30} (equal: held out) |
//! | runs | 1 | independent runs (seeds `seed..seed+runs`) | >= 1 |
//! | episodes | 5 | episodes per run | 1..=10000 |
//! | sims | 1024 | POMCP simulations per step | >= 1 |
//! | exploration | 300 (`--planner paper`: 300 otd, 500 std) | UCB1 constant | > 0, finite |
//! | planner | paper | `paper`: uniform rollouts, a new tree every step (the paper's figures); `guided`: the domain's rollout policy, the subtree kept between steps (docs/planning.md) | `paper`, `guided` |
//! | trees | 1 | root-parallel search trees of a learner, each with its share of `sims`, on up to as many threads as cores (the result does not depend on the threads) | 1..=64 |
//! | particles | 1024 | belief particles | >= 1 |
//! | seed | 0 | first run seed | |
//! | deadline-ms | none | planning deadline per step (breaks determinism) | 1..=600000 |
//! | jobs | cores | runs in parallel | >= 1 |
//! | p-correct | 1 | probability the basket is observed correctly (otd) | [0, 1] |
//! | prior-p-correct | p-correct | the same, in the prior's training data | [0, 1] |
//! | stage-duration | 15 | the world's OTD human stage duration (a held-out truth: the prior keeps 15) | 1..=100, otd |
//! | prior-epochs | 2000 | full-batch epochs per prior member | >= 1 |
//! | prior-samples | 3000 (otd), 10000 (std) | random-policy transitions per prior member | >= 1 |
//! | prior-lr | 0.1 | prior training learning rate | > 0, finite |
//! | prior-seed | 0 | seed of the prior ensemble | |
//! | prior-hidden | 128 | hidden width of the networks | 1..=4096 |
//! | prior-cache | out/priors | directory of cached priors | |
//! | prior | none | a prior file (from `robrl prior`) to use instead of the cache | one learner agent |
//! | attempts | 32 | belief-update attempt cap per particle | >= 1 |
//! | online-lr | 0.001 | SGD step per accepted particle | >= 0, finite |
//! | online-steps | 1 | SGD steps per accepted particle and real step (more: not the paper's method) | 1..=64 |
//! | reward-evidence | off | the belief update also matches rewards (experimental) | flag |

use std::path::PathBuf;
use std::str::FromStr;

use robrl_actors::learner::prior::PriorTraining;
use robrl_actors::learner::{BeliefSettings, Variant};

use crate::domain::{DomainKind, World};
use crate::names::{UnknownName, parse_name};
use crate::params::{ParamError, PlannerSettings, Problem};

/// A user error in the arguments: the argument's name and what is wrong with it.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("invalid value for --{arg}: {reason}")]
pub struct UsageError {
    /// The argument, without the leading dashes.
    pub arg: &'static str,
    /// What is wrong.
    pub reason: String,
}

impl From<ParamError> for UsageError {
    /// The parameter's flag and the reason.
    fn from(error: ParamError) -> Self {
        let arg = error.field.flag().unwrap_or(error.field.name());
        Self::new(arg, error.problem.to_string())
    }
}

impl UsageError {
    /// An error about `--arg`.
    pub fn new(arg: &'static str, reason: impl Into<String>) -> Self {
        Self {
            arg,
            reason: reason.into(),
        }
    }
}

/// An agent an experiment can run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AgentKind {
    /// POMCP on the true model: the upper bound.
    PomcpTrue,
    /// Uniformly random actions.
    Random,
    /// A Bayes-adaptive learner of one variant (`factored`, `baddr`, `trans`, `obs`).
    Learner(Variant),
    /// The model-free baseline DRQN (recurrent Q-network from episodic replay).
    Drqn,
    /// The model-free baseline recurrent PPO.
    Rppo,
}

impl AgentKind {
    /// Every agent.
    pub const ALL: [AgentKind; 8] = [
        Self::PomcpTrue,
        Self::Random,
        Self::Learner(Variant::Factored),
        Self::Learner(Variant::Baddr),
        Self::Learner(Variant::Trans),
        Self::Learner(Variant::Obs),
        Self::Drqn,
        Self::Rppo,
    ];

    /// Name as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::PomcpTrue => "pomcp-true",
            Self::Random => "random",
            Self::Learner(variant) => variant.name(),
            Self::Drqn => "drqn",
            Self::Rppo => "rppo",
        }
    }

    /// A model-free baseline (no planner, no belief, no prior).
    pub fn model_free(self) -> bool {
        matches!(self, Self::Drqn | Self::Rppo)
    }
}

impl FromStr for AgentKind {
    type Err = UnknownName;

    /// One agent name.
    fn from_str(text: &str) -> Result<Self, UnknownName> {
        parse_name("agent", &Self::ALL, Self::name, text)
    }
}

/// A checked experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct ExperimentSpec {
    /// The domain kind.
    pub domain: DomainKind,
    /// The true domain.
    pub world: World,
    /// The truth as given.
    pub truth: Vec<u32>,
    /// Agents, each run on the same seeds.
    pub agents: Vec<AgentKind>,
    /// Runs per agent.
    pub runs: u64,
    /// Episodes per run.
    pub episodes: u64,
    /// The planner (simulations always set).
    pub planner: PlannerSettings,
    /// The belief of the learners (and of pomcp-true: particles, attempts).
    pub belief: BeliefSettings,
    /// Seed of the first run.
    pub seed: u64,
    /// Runs executed in parallel.
    pub jobs: usize,
    /// Output directory.
    pub out: PathBuf,
    /// The domain the prior's hypotheses are built from (the truth is never read from it; its
    /// observation accuracy is the prior data's, `--prior-p-correct`).
    pub prior_world: World,
    /// Prior ensemble training.
    pub prior: PriorTraining,
    /// Where priors are cached.
    pub prior_cache: PathBuf,
    /// A prior file to use instead of the cache (`--prior`; one learner agent only).
    pub prior_file: Option<PathBuf>,
}

/// Checks that a command-line-only count (`--runs`, `--jobs`) is at least one.
pub fn positive(arg: &'static str, value: u64) -> Result<u64, UsageError> {
    if value == 0 {
        Err(UsageError::new(
            arg,
            Problem::Below { min: 1, got: 0 }.to_string(),
        ))
    } else {
        Ok(value)
    }
}
