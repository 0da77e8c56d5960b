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
use robrl_domains::{DomainError, Otd, Speedy};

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

/// Which domain an experiment runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DomainKind {
    /// Ordered-Tools-Delivery.
    Otd,
    /// Speedy-Tools-Delivery.
    Std,
}

impl DomainKind {
    /// Parses `otd` or `std`.
    pub fn parse(text: &str) -> Result<Self, UsageError> {
        match text {
            "otd" => Ok(Self::Otd),
            "std" => Ok(Self::Std),
            other => Err(UsageError::new(
                "domain",
                format!("unknown domain '{other}' (expected otd or std)"),
            )),
        }
    }

    /// Name as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Otd => "otd",
            Self::Std => "std",
        }
    }

    /// The default truth of the domain.
    pub fn default_truth(self) -> Vec<u32> {
        match self {
            Self::Otd => vec![0, 1, 2],
            Self::Std => vec![10, 20],
        }
    }

    /// Random-policy transitions per prior member: STD's later stages are rare under a random
    /// policy, and with 3000 the nets invent deliveries there (README, "Prior data size").
    pub fn default_prior_samples(self) -> usize {
        match self {
            Self::Otd => 3000,
            Self::Std => 10_000,
        }
    }

    /// The exploration constant chosen for the domain (see the README's sweep).
    pub fn default_exploration(self) -> f64 {
        match self {
            Self::Otd => 300.0,
            Self::Std => 500.0,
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

/// The prior-header parameter that marks a prior trained with the humans' clocks.
pub const HUMAN_CLOCKS_PARAM: &str = "human_clocks";

/// The true domain instance of an experiment.
#[derive(Clone, Debug, PartialEq)]
pub enum World {
    /// OTD with its true order.
    Otd(Otd),
    /// STD with its true speeds.
    Std(Speedy),
}

impl World {
    /// Builds the true domain from `--domain` and `--truth`.
    pub fn build(domain: DomainKind, truth: &[u32]) -> Result<Self, UsageError> {
        let invalid = |e: DomainError| UsageError::new("truth", e.to_string());
        match domain {
            DomainKind::Otd => Otd::new(truth).map(World::Otd).map_err(invalid),
            DomainKind::Std => Speedy::new(truth).map(World::Std).map_err(invalid),
        }
    }

    /// The same world with basket observations correct with probability `p_correct`
    /// (`--p-correct`; OTD only).
    pub fn with_p_correct(self, arg: &'static str, p_correct: f64) -> Result<Self, UsageError> {
        match self {
            World::Otd(otd) => otd
                .with_p_correct(p_correct)
                .map(World::Otd)
                .map_err(|e| UsageError::new(arg, e.to_string())),
            World::Std(_) if p_correct == 1.0 => Ok(self),
            World::Std(_) => Err(UsageError::new(
                arg,
                "only the otd domain has an imperfect observation variant",
            )),
        }
    }

    /// The same world with the humans' clocks in the state (`--human-clocks`; STD only, a
    /// deviation from SPEC 3); `on = false` leaves it as it is.
    pub fn with_human_clocks(self, arg: &'static str, on: bool) -> Result<Self, UsageError> {
        match self {
            _ if !on => Ok(self),
            World::Std(speedy) => Ok(World::Std(speedy.with_human_clocks())),
            World::Otd(_) => Err(UsageError::new(arg, "only the std domain has human clocks")),
        }
    }

    /// Number of tool kinds of the domain.
    pub fn n_tools(&self) -> usize {
        use robrl_domains::SimulatedDomain;
        match self {
            World::Otd(otd) => otd.workspace().n_tools,
            World::Std(std) => std.workspace().n_tools,
        }
    }

    /// Whether the state carries the humans' clocks (`--human-clocks`).
    pub fn human_clocks(&self) -> bool {
        matches!(self, World::Std(speedy) if speedy.has_human_clocks())
    }

    /// Probability that the basket is observed correctly (1 for STD, which has no noise).
    pub fn p_correct(&self) -> f64 {
        match self {
            World::Otd(otd) => otd.p_correct(),
            World::Std(_) => 1.0,
        }
    }

    /// Domain parameters a prior's training data depends on (recorded in its header).
    pub fn prior_params(&self) -> Vec<(String, String)> {
        match self {
            World::Otd(otd) => vec![
                ("n_tools".into(), otd.n_tools().to_string()),
                ("p_correct".into(), self.p_correct().to_string()),
            ],
            World::Std(speedy) => {
                let mut params = vec![(
                    "speeds".into(),
                    format!("{:?}", robrl_domains::speedy::SPEEDS),
                )];
                if speedy.has_human_clocks() {
                    params.push((HUMAN_CLOCKS_PARAM.into(), "true".into()));
                }
                params
            }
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
