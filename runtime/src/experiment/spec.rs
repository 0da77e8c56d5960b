//! Validated experiment settings: parsed once from the command line, checked, then trusted.
//!
//! | Name | Default | Meaning | Range |
//! |---|---|---|---|
//! | domain | otd | `otd` or `std` | |
//! | agent | pomcp-true | comma-separated agents | `pomcp-true`, `random`, `factored`, `baddr`, `trans`, `obs` |
//! | truth | 0,1,2 (otd), 10,20 (std) | tool order / two speeds | a permutation / two different speeds of {10,20,30} |
//! | runs | 1 | independent runs (seeds `seed..seed+runs`) | >= 1 |
//! | episodes | 5 | episodes per run | 1..=10000 |
//! | sims | 1024 | POMCP simulations per step | >= 1 |
//! | exploration | 300 (otd), 500 (std) | UCB1 constant | > 0, finite |
//! | particles | 1024 | belief particles | >= 1 |
//! | seed | 0 | first run seed | |
//! | deadline-ms | none | planning deadline per step (breaks determinism) | >= 1 |
//! | jobs | cores | runs in parallel | >= 1 |
//! | p-correct | 1 | probability the basket is observed correctly (otd) | [0, 1] |
//! | prior-p-correct | p-correct | the same, in the prior's training data | [0, 1] |
//! | prior-epochs | 2000 | full-batch epochs per prior member | >= 1 |
//! | prior-samples | 3000 (otd), 10000 (std) | random-policy transitions per prior member | >= 1 |
//! | prior-lr | 0.1 | prior training learning rate | > 0 |
//! | prior-seed | 0 | seed of the prior ensemble | |
//! | prior-hidden | 128 | hidden width of the networks | 1..=4096 |
//! | prior-cache | out/priors | directory of cached priors | |
//! | prior | none | a prior file (from `robrl prior`) to use instead of the cache | one learner agent |
//! | attempts | 32 | belief-update attempt cap per particle | >= 1 |
//! | reward-evidence | off | the belief update also matches rewards (experimental) | flag |

use std::path::PathBuf;
use std::time::Duration;

use robrl_actors::learner::Variant;
use robrl_actors::learner::prior::PriorTraining;

use crate::domain::{DomainKind, World};

/// A user error in the arguments: the argument's name and what is wrong with it.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("invalid value for --{arg}: {reason}")]
pub struct UsageError {
    /// The argument, without the leading dashes.
    pub arg: &'static str,
    /// What is wrong.
    pub reason: String,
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
}

impl AgentKind {
    /// Parses one agent name.
    pub fn parse(text: &str) -> Result<Self, UsageError> {
        match text {
            "pomcp-true" => Ok(Self::PomcpTrue),
            "random" => Ok(Self::Random),
            other => Variant::parse(other).map(Self::Learner).ok_or_else(|| {
                UsageError::new(
                    "agent",
                    format!(
                        "unknown agent '{other}' (expected pomcp-true, random, factored, baddr, trans or obs)"
                    ),
                )
            }),
        }
    }

    /// Name as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::PomcpTrue => "pomcp-true",
            Self::Random => "random",
            Self::Learner(variant) => variant.name(),
        }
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
    /// Simulations per planning step.
    pub sims: u64,
    /// UCB1 exploration constant.
    pub exploration: f64,
    /// Belief particles.
    pub particles: usize,
    /// Seed of the first run.
    pub seed: u64,
    /// Planning deadline, if any.
    pub deadline: Option<Duration>,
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
    /// Rewards count as evidence in the belief update (`--reward-evidence`, experimental).
    pub reward_evidence: bool,
    /// SGD learning rate per accepted particle (`--online-lr`; SPEC: 0.001).
    pub online_lr: f32,
    /// Belief update attempt cap, per particle.
    pub attempts_per_particle: u64,
}

/// Parses a comma-separated list of unsigned integers for `--arg`.
pub fn parse_list(arg: &'static str, text: &str) -> Result<Vec<u32>, UsageError> {
    text.split(',')
        .map(|item| {
            item.trim().parse::<u32>().map_err(|_| {
                UsageError::new(arg, format!("'{item}' is not a non-negative integer"))
            })
        })
        .collect()
}

/// Checks that a count is at least one.
pub fn positive(arg: &'static str, value: u64) -> Result<u64, UsageError> {
    if value == 0 {
        Err(UsageError::new(arg, "must be at least 1"))
    } else {
        Ok(value)
    }
}
