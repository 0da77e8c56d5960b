//! The `robrl` command line: argument types and their validation into checked settings.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use robrl_actors::learner::prior::PriorTraining;

use robrl_actors::learner::Variant;

use crate::domain::{DomainKind, World, WorldParams};
use crate::experiment::spec::{parse_list, positive};
use crate::experiment::{AgentKind, ExperimentSpec, UsageError};
use crate::names::{UnknownName, parse_name};
use crate::params::{
    BeliefParams, Field, ParamError, PlannerParams, PriorParams, Problem, RunParams, check_world,
};

/// robrl: on-robot Bayesian reinforcement learning for POMDPs.
#[derive(Debug, Parser)]
#[command(name = "robrl", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Learning curves of agents on a simulated domain (results.json, table, PNG).
    Experiment(ExperimentArgs),
    /// Trains a prior ensemble (one parameter set per hypothesis) and writes it to a file.
    Prior(PriorCommandArgs),
    /// Prints throughput figures of the cores.
    Bench(BenchArgs),
    /// Prints a markdown table of results.json files (one column per file).
    Report(ReportArgs),
    /// Runs the on-robot runtime: every actor as a process under a supervisor (the embedded
    /// default config unless --config is given).
    Up(UpArgs),
    /// Runs one actor process (started by `robrl up`).
    Actor(ActorArgs),
    /// A seeded fault-injection campaign against `robrl up` (kills, pairs, hangs), compared
    /// with the undisturbed run.
    Chaos(crate::chaos::ChaosArgs),
}

/// Arguments of `robrl up`; each flag overrides its config key.
#[derive(Debug, Args, Clone)]
pub struct UpArgs {
    /// Config file (TOML); default: the embedded deploy/robrl.toml.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// run.domain: otd or std.
    #[arg(long)]
    pub domain: Option<String>,
    /// run.truth: a tool order (otd) or two speeds (std), comma-separated.
    #[arg(long)]
    pub truth: Option<String>,
    /// run.episodes: a count, or `unbounded` (episodes until stopped: a lifelong service).
    #[arg(long, value_name = "N|unbounded")]
    pub episodes: Option<crate::params::Episodes>,
    /// run.seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// run.out: results, journal, resolved config.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// planner.sims: simulations per step (deterministic runs).
    #[arg(long)]
    pub sims: Option<u64>,
    /// planner.deadline_ms.
    #[arg(long)]
    pub deadline_ms: Option<u64>,
    /// planner.exploration.
    #[arg(long, allow_negative_numbers = true)]
    pub exploration: Option<f64>,
    /// learner.particles.
    #[arg(long)]
    pub particles: Option<u64>,
    /// learner.prior_cache.
    #[arg(long)]
    pub prior_cache: Option<PathBuf>,
    /// world.mode: lockstep or realtime.
    #[arg(long)]
    pub mode: Option<String>,
    /// world.observations: perception (the default) or ground-truth (a test path that bypasses
    /// the cameras and the perception actor).
    #[arg(long)]
    pub observations: Option<String>,
    /// run.human_clocks (std only, experimental): the state carries the humans' clocks.
    #[arg(long)]
    pub human_clocks: bool,
    /// No progress bar while a prior trains.
    #[arg(long)]
    pub quiet: bool,
    /// Start over: move the journal of an earlier run in run.out aside instead of resuming
    /// or continuing it.
    #[arg(long)]
    pub fresh: bool,
}

impl UpArgs {
    /// The config overrides these flags make.
    pub fn overrides(&self) -> Result<crate::config::Overrides, UsageError> {
        Ok(crate::config::Overrides {
            domain: self.domain.clone(),
            truth: self
                .truth
                .as_deref()
                .map(|t| parse_list("truth", t))
                .transpose()?,
            episodes: self.episodes,
            seed: self.seed,
            out: self.out.clone(),
            sims: self.sims,
            deadline_ms: self.deadline_ms,
            exploration: self.exploration,
            particles: self.particles,
            prior_cache: self.prior_cache.clone(),
            mode: self.mode.clone(),
            observations: self.observations.clone(),
            human_clocks: self.human_clocks.then_some(true),
            ..Default::default()
        })
    }
}

/// Arguments of `robrl actor`.
#[derive(Debug, Args, Clone)]
pub struct ActorArgs {
    /// world, controller, planner or learner.
    pub name: String,
    /// The run's resolved config (written by `robrl up`).
    #[arg(long)]
    pub config: PathBuf,
    /// The run's service namespace.
    #[arg(long)]
    pub prefix: String,
}

/// Arguments of `robrl experiment`.
#[derive(Debug, Args, Clone)]
pub struct ExperimentArgs {
    /// Domain: otd or std.
    #[arg(long, default_value = "otd")]
    pub domain: String,
    /// Agents, comma-separated: pomcp-true, random.
    #[arg(long, default_value = "pomcp-true")]
    pub agent: String,
    /// The hidden truth: a tool order (otd, e.g. 0,2,1) or two speeds (std, e.g. 10,20).
    #[arg(long)]
    pub truth: Option<String>,
    /// Independent runs per agent (seeds seed..seed+runs).
    #[arg(long, default_value_t = 1)]
    pub runs: u64,
    /// Episodes per run.
    #[arg(long, default_value_t = 5)]
    pub episodes: u64,
    /// POMCP simulations per step.
    #[arg(long, default_value_t = 1024)]
    pub sims: u64,
    /// UCB1 exploration constant (default: 300 for otd, 500 for std).
    #[arg(long, allow_negative_numbers = true)]
    pub exploration: Option<f64>,
    /// Belief particles.
    #[arg(long, default_value_t = 1024)]
    pub particles: usize,
    /// Seed of the first run.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Planning deadline per step in milliseconds (results then depend on machine speed).
    #[arg(long)]
    pub deadline_ms: Option<u64>,
    /// Runs executed in parallel (default: available cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Output directory.
    #[arg(long, default_value = "out/experiment")]
    pub out: PathBuf,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Probability that the basket is observed correctly (otd's imperfect observation model).
    #[arg(long, default_value_t = 1.0)]
    pub p_correct: f64,
    /// The same probability in the prior's training data (default: --p-correct).
    #[arg(long)]
    pub prior_p_correct: Option<f64>,
    /// Prior training settings.
    #[command(flatten)]
    pub prior: PriorArgs,
    /// Directory of cached priors.
    #[arg(long, default_value = "out/priors")]
    pub prior_cache: PathBuf,
    /// A prior file (from `robrl prior`) to use instead of the cache; it must match the
    /// experiment (domain, variant, shapes, training settings). One learner agent only.
    #[arg(long = "prior", value_name = "FILE")]
    pub prior_file: Option<PathBuf>,
    /// Belief-update attempt cap, as a multiple of the particle count.
    #[arg(long, default_value_t = 32)]
    pub attempts: u64,
    /// Experimental: the belief update also rejects proposals whose reward differs from the
    /// real one (not the paper's method; see the README on STD).
    #[arg(long)]
    pub reward_evidence: bool,
    /// Online learning rate: the SGD step per accepted particle (docs/spec.md section 4: 0.001; 0 keeps every
    /// particle's networks as the prior made them, a diagnostic).
    #[arg(long, default_value_t = 0.001)]
    pub online_lr: f32,
    /// Experimental (std only): the state carries each human's clock, steps since its stage
    /// began, which the networks read (a deviation from docs/spec.md section 3; see the README on STD).
    #[arg(long)]
    pub human_clocks: bool,
}

/// How prior ensembles are trained.
#[derive(Debug, Args, Clone)]
pub struct PriorArgs {
    /// Full-batch epochs per prior member.
    #[arg(long, default_value_t = 2000)]
    pub prior_epochs: usize,
    /// Random-policy transitions per prior member (default: 3000 for otd, 10000 for std).
    #[arg(long)]
    pub prior_samples: Option<usize>,
    /// Learning rate of prior training.
    #[arg(long, default_value_t = 0.1)]
    pub prior_lr: f32,
    /// Seed of the prior ensemble.
    #[arg(long, default_value_t = 0)]
    pub prior_seed: u64,
    /// Hidden width of the networks (the paper: 128).
    #[arg(long, default_value_t = 128)]
    pub prior_hidden: usize,
}

impl PriorArgs {
    /// Checks the settings for a prior of `domain` (through [`PriorParams::check`]).
    pub fn validate(&self, domain: DomainKind) -> Result<PriorTraining, UsageError> {
        let params = PriorParams {
            epochs: self.prior_epochs as u64,
            samples: self.prior_samples.map(|s| s as u64),
            lr: self.prior_lr,
            hidden: self.prior_hidden as u64,
            seed: self.prior_seed,
            ..PriorParams::default()
        };
        Ok(params.check(domain)?)
    }
}

/// Arguments of `robrl prior`.
#[derive(Debug, Args, Clone)]
pub struct PriorCommandArgs {
    /// Domain: otd or std.
    #[arg(long, default_value = "otd")]
    pub domain: String,
    /// Model variant: factored, baddr, trans or obs.
    #[arg(long, default_value = "factored")]
    pub variant: String,
    /// Number of tools (otd).
    #[arg(long, default_value_t = 3)]
    pub tools: usize,
    /// Probability that the basket is observed correctly in the training data (otd).
    #[arg(long, default_value_t = 1.0)]
    pub p_correct: f64,
    /// Experimental (std only): train on states that carry the humans' clocks.
    #[arg(long)]
    pub human_clocks: bool,
    /// Training settings.
    #[command(flatten)]
    pub prior: PriorArgs,
    /// Output file.
    #[arg(long)]
    pub out: PathBuf,
    /// Threads training members in parallel (default: available cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Arguments of `robrl report`.
#[derive(Debug, Args, Clone)]
pub struct ReportArgs {
    /// results.json files.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
}

/// Arguments of `robrl bench`.
#[derive(Debug, Args, Clone)]
pub struct BenchArgs {
    /// What to measure: planner, learner or snapshot (belief snapshot write and restore).
    pub target: String,
    /// Particles of the belief (learner).
    #[arg(long, default_value_t = 1024)]
    pub particles: usize,
    /// Prior training settings (learner: the factored OTD prior, cached like experiments').
    #[command(flatten)]
    pub prior: PriorArgs,
    /// Directory of cached priors (learner, snapshot).
    #[arg(long, default_value = "out/priors")]
    pub prior_cache: PathBuf,
    /// Scratch directory the snapshot bench writes into (removed afterwards; on the disk to
    /// measure, not a tmpfs).
    #[arg(long, default_value = "out/bench-snapshot")]
    pub dir: PathBuf,
    /// Simulations per search.
    #[arg(long, default_value_t = 1024)]
    pub sims: u64,
    /// Searches per domain.
    #[arg(long, default_value_t = 20)]
    pub searches: u64,
}

impl ExperimentArgs {
    /// Checks every argument; the first bad one is named in the error. The ranges are the
    /// parameter sets' ([`crate::params`]), shared with the robot config.
    pub fn validate(&self) -> Result<ExperimentSpec, UsageError> {
        let domain = parse_domain(&self.domain)?;
        let mut agents = Vec::new();
        for name in self.agent.split(',') {
            let agent: AgentKind = name
                .trim()
                .parse()
                .map_err(|e| UsageError::new("agent", Problem::from(e).to_string()))?;
            if agents.contains(&agent) {
                return Err(UsageError::new("agent", format!("'{name}' given twice")));
            }
            agents.push(agent);
        }
        let truth = match &self.truth {
            Some(text) => Some(parse_list("truth", text)?),
            None => None,
        };
        let run = RunParams {
            world: WorldParams {
                truth,
                p_correct: self.p_correct,
                human_clocks: self.human_clocks,
                ..WorldParams::new(domain)
            },
            episodes: self.episodes,
        }
        .check()?;
        let prior_params = WorldParams {
            p_correct: self.prior_p_correct.unwrap_or(self.p_correct),
            human_clocks: self.human_clocks,
            ..WorldParams::new(domain)
        };
        let (prior_world, _) = check_world(&prior_params, Field::PriorPCorrect)?;
        let runs = positive("runs", self.runs)?;
        let planner = PlannerParams {
            sims: Some(self.sims),
            deadline_ms: self.deadline_ms,
            exploration: self.exploration,
        }
        .check(domain)?;
        let belief = BeliefParams {
            particles: self.particles as u64,
            attempts: self.attempts,
            online_lr: self.online_lr,
            reward_evidence: self.reward_evidence,
        }
        .check()?;
        let jobs = jobs_or_cores(self.jobs)?;
        let learners = agents
            .iter()
            .filter(|a| matches!(a, AgentKind::Learner(_)))
            .count();
        let prior_file = match &self.prior_file {
            Some(_) if learners != 1 => {
                return Err(UsageError::new(
                    "prior",
                    "needs exactly one learner agent (factored, baddr, trans or obs)",
                ));
            }
            Some(path) if !path.is_file() => {
                return Err(UsageError::new(
                    "prior",
                    format!("{}: no such file", path.display()),
                ));
            }
            other => other.clone(),
        };
        Ok(ExperimentSpec {
            domain,
            world: run.world,
            truth: run.truth,
            agents,
            runs,
            episodes: run.episodes,
            planner,
            belief,
            seed: self.seed,
            jobs,
            out: self.out.clone(),
            prior_world,
            prior: self.prior.validate(domain)?,
            prior_cache: self.prior_cache.clone(),
            prior_file,
        })
    }
}

/// `--jobs`, or the number of available cores.
pub fn jobs_or_cores(jobs: Option<usize>) -> Result<usize, UsageError> {
    match jobs {
        Some(jobs) => Ok(positive("jobs", jobs as u64)? as usize),
        None => Ok(std::thread::available_parallelism().map_or(1, |n| n.get())),
    }
}

/// A checked `robrl prior` call.
#[derive(Debug, Clone)]
pub struct PriorCommand {
    /// A domain instance whose hypotheses the prior covers.
    pub world: World,
    /// The variant.
    pub variant: robrl_actors::learner::Variant,
    /// Training settings.
    pub training: PriorTraining,
    /// Output file.
    pub out: PathBuf,
    /// Threads.
    pub jobs: usize,
}

impl PriorCommandArgs {
    /// Checks every argument.
    pub fn validate(&self) -> Result<PriorCommand, UsageError> {
        let domain = parse_domain(&self.domain)?;
        let variant = parse_name("variant", &Variant::ALL, Variant::name, &self.variant)
            .map_err(|e| UsageError::new("variant", e.to_string()))?;
        let truth = match domain {
            DomainKind::Otd => {
                if !(1..=robrl_domains::workspace::MAX_TOOLS).contains(&self.tools) {
                    return Err(UsageError::new(
                        "tools",
                        format!("must be in 1..={}", robrl_domains::workspace::MAX_TOOLS),
                    ));
                }
                (0..self.tools as u32).collect()
            }
            DomainKind::Std => domain.default_truth(),
        };
        let params = WorldParams {
            truth: Some(truth),
            p_correct: self.p_correct,
            human_clocks: self.human_clocks,
            ..WorldParams::new(domain)
        };
        let (world, _) = check_world(&params, Field::PCorrect)?;
        if self.out.is_dir() {
            return Err(UsageError::new(
                "out",
                format!("{} is a directory", self.out.display()),
            ));
        }
        Ok(PriorCommand {
            world,
            variant,
            training: self.prior.validate(domain)?,
            out: self.out.clone(),
            jobs: jobs_or_cores(self.jobs)?,
        })
    }
}

/// `--domain`.
fn parse_domain(text: &str) -> Result<DomainKind, UsageError> {
    text.parse()
        .map_err(|e: UnknownName| UsageError::from(ParamError::new(Field::Domain, e)))
}
