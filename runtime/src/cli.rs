//! The `robrl` command line: argument types and their validation into checked settings.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use robrl_actors::learner::prior::PriorTraining;
use robrl_actors::planner::{PlannerKind, UnknownPlanner};

use crate::config::{ObservationMode, WorldMode};
use crate::domain::{DomainKind, World, WorldParams};
use crate::experiment::spec::positive;
use crate::experiment::{AgentKind, ExperimentSpec, UsageError};
use crate::names::VariantName;
use crate::params::{
    BeliefParams, Field, PlannerParams, PriorParams, RunParams, check_world, otd_only,
    resolve_truth,
};
use crate::wire::Actor;

/// robrl: on-robot Bayesian reinforcement learning for POMDPs.
#[derive(Debug, Parser)]
#[command(name = "robrl", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
    /// Logging (global: accepted before or after the subcommand).
    #[command(flatten)]
    pub log: crate::logging::LogArgs,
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
    /// The exact optimal discounted return of truths of a domain (dynamic programming over the
    /// reachable states): the bound of every learner.
    Optimum(crate::optimum::OptimumArgs),
    /// Runs the on-robot runtime: every actor as a process under a supervisor (the embedded
    /// default config unless --config is given).
    Up(UpArgs),
    /// Checks the config `robrl up` would run (the same flags) and prints it resolved, as TOML.
    Check(CheckArgs),
    /// Runs one actor process (started by `robrl up`).
    Actor(ActorArgs),
    /// A seeded fault-injection campaign against `robrl up` (kills, pairs, hangs), compared
    /// with the undisturbed run.
    Chaos(crate::chaos::ChaosArgs),
    /// Shows a running `robrl up`: actors (pid, state, uptime, restarts), episode and step,
    /// recent returns, deadline misses, belief digest (from its control socket).
    Status(StatusArgs),
    /// Stops a running `robrl up` cleanly, as SIGTERM does (the journal is kept: the same
    /// `robrl up` again resumes), and waits until it has stopped.
    Stop(StopArgs),
    /// Summarises a recording of `robrl up --record` (channels, counts, episodes, restarts,
    /// deadline misses), shows one step in full, or plots the run.
    Inspect(InspectArgs),
    /// Feeds a recording's observations to a fresh learner and planner and checks that every
    /// action and each episode's final belief digest equal the recording's.
    Replay(ReplayArgs),
    /// Runs perception on the camera frames of an MCAP file: a recording of `robrl up --record`
    /// step by step (each observation checked against the recorded one), or the depth and
    /// colour topics of a ROS 2 bag (`sensor_msgs/msg/Image` in CDR) as one stream.
    Perceive(PerceiveArgs),
}

/// Arguments of `robrl perceive`.
#[derive(Debug, Args, Clone)]
pub struct PerceiveArgs {
    /// The MCAP file: a recording of `robrl up --record`, or a ROS 2 bag.
    pub file: PathBuf,
    /// The depth camera's topic (16UC1 or 32FC1 images); with --rgb-topic, the frames are read
    /// as one stream without steps.
    #[arg(long, value_name = "TOPIC", requires = "rgb_topic")]
    pub depth_topic: Option<String>,
    /// The table camera's topic (rgb8 or bgr8 images).
    #[arg(long, value_name = "TOPIC", requires = "depth_topic")]
    pub rgb_topic: Option<String>,
    /// Perception settings and workspace (TOML, as for `robrl up`) of a stream; default: the
    /// recording's own config, else the embedded deploy/robrl.toml.
    #[arg(long = "config", value_name = "FILE", requires = "depth_topic")]
    pub config: Option<PathBuf>,
    /// The human the depth camera faces throughout a stream, from 0.
    #[arg(long, default_value_t = 0, requires = "depth_topic")]
    pub facing: usize,
}

/// Arguments of `robrl replay`.
#[derive(Debug, Args, Clone)]
pub struct ReplayArgs {
    /// The recording (MCAP) of `robrl up --record`.
    pub file: PathBuf,
    /// Repeat and check the searches from this step on (EPISODE:STEP, both from 0); the steps
    /// before it only rebuild the belief (recorded actions and observations, no search).
    #[arg(long, value_name = "E:S", value_parser = crate::inspect::parse_step)]
    pub from_step: Option<crate::inspect::StepKey>,
    /// Start the learner from one of the run's belief snapshots (`belief.snap` or
    /// `belief.snap.prev` of its output directory) instead of the recording's first step.
    #[arg(long, value_name = "FILE")]
    pub snapshot: Option<PathBuf>,
}

/// Arguments of `robrl inspect`.
#[derive(Debug, Args, Clone)]
pub struct InspectArgs {
    /// The recording (MCAP).
    pub file: PathBuf,
    /// Show one step: EPISODE:STEP, both from 0 (as on the wire).
    #[arg(long, value_name = "E:S", value_parser = crate::inspect::parse_step)]
    pub step: Option<crate::inspect::StepKey>,
    /// Also draw the run (returns, planning time, belief concentration) into this PNG.
    #[arg(long, value_name = "OUT.png")]
    pub plot: Option<PathBuf>,
}

/// The config of `robrl up` and `robrl check`: a file (or the embedded default) and the flags
/// that override its keys.
#[derive(Debug, Args, Clone, Default)]
pub struct ConfigArgs {
    /// Config file (TOML); default: the embedded deploy/robrl.toml.
    #[arg(long = "config", value_name = "FILE")]
    pub file: Option<PathBuf>,
    /// run.domain.
    #[arg(long)]
    pub domain: Option<DomainKind>,
    /// run.truth: a tool order (otd, e.g. 0,2,1; as many as run.tools) or two speeds (std,
    /// e.g. 10,20), comma-separated.
    #[arg(long, value_delimiter = ',', num_args = 1, value_parser = trimmed_u32)]
    pub truth: Option<Vec<u32>>,
    /// run.tools (otd only): the number of tools; --truth then has as many.
    #[arg(long)]
    pub tools: Option<u64>,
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
    /// planner.trees: root-parallel search trees, each with its share of the simulations.
    #[arg(long)]
    pub trees: Option<u64>,
    /// planner.kind: paper (uniform rollouts) or guided (the domain's rollout policy).
    #[arg(long, value_parser = parse_planner)]
    pub planner: Option<PlannerKind>,
    /// learner.particles.
    #[arg(long)]
    pub particles: Option<u64>,
    /// learner.prior_cache.
    #[arg(long)]
    pub prior_cache: Option<PathBuf>,
    /// world.mode: lockstep (deterministic) or realtime (with the wall clock).
    #[arg(long)]
    pub mode: Option<WorldMode>,
    /// world.observations: perception (the default) or ground-truth (a test path that bypasses
    /// the cameras and the perception actor, which then is not started unless the config file
    /// lists its own actors.start).
    #[arg(long)]
    pub observations: Option<ObservationMode>,
    /// run.human_clocks (experimental): the state carries the humans' clocks.
    #[arg(long)]
    pub human_clocks: bool,
}

impl ConfigArgs {
    /// The config overrides these flags make.
    pub fn overrides(&self) -> crate::config::Overrides {
        crate::config::Overrides {
            domain: self.domain.map(|d| d.name().to_owned()),
            truth: self.truth.clone(),
            tools: self.tools,
            episodes: self.episodes,
            seed: self.seed,
            out: self.out.clone(),
            sims: self.sims,
            deadline_ms: self.deadline_ms,
            exploration: self.exploration,
            trees: self.trees,
            kind: self.planner,
            particles: self.particles,
            prior_cache: self.prior_cache.clone(),
            mode: self.mode.map(|m| m.name().to_owned()),
            observations: self.observations.map(|o| o.name().to_owned()),
            human_clocks: self.human_clocks.then_some(true),
            ..Default::default()
        }
    }

    /// The checked config: the file (or the embedded default) with the flags applied.
    pub fn load(&self) -> Result<crate::config::Config, crate::config::ConfigError> {
        crate::config::Config::load(self.file.as_deref(), &self.overrides())
    }
}

/// Arguments of `robrl up`; each flag overrides its config key.
#[derive(Debug, Args, Clone)]
pub struct UpArgs {
    /// The config and its overrides.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// No progress bar while a prior trains.
    #[arg(long)]
    pub quiet: bool,
    /// Start over: move the journal of an earlier run in run.out aside instead of resuming
    /// or continuing it.
    #[arg(long)]
    pub fresh: bool,
    /// Record every wire stream of the run into FILE (MCAP, for Foxglove, `robrl inspect` and
    /// `robrl replay`).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Serve the channels of --record live at ADDR (IP:PORT; default 127.0.0.1:8765) over the
    /// Foxglove WebSocket protocol, for Foxglove Studio: the cameras, the observation, the plan
    /// and the belief as the robot acts.
    #[arg(
        long,
        value_name = "ADDR",
        num_args = 0..=1,
        default_missing_value = DEFAULT_LIVE
    )]
    pub live: Option<std::net::SocketAddr>,
}

/// Where `robrl up --live` listens without an address: this machine only.
pub const DEFAULT_LIVE: &str = "127.0.0.1:8765";

/// Arguments of `robrl check`: the config `robrl up` would run, with the same flags.
#[derive(Debug, Args, Clone)]
pub struct CheckArgs {
    /// The config and its overrides.
    #[command(flatten)]
    pub config: ConfigArgs,
}

/// Arguments of `robrl actor`.
#[derive(Debug, Args, Clone)]
pub struct ActorArgs {
    /// The actor to run.
    pub name: Actor,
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
    /// The domain.
    #[arg(long, default_value = "otd")]
    pub domain: DomainKind,
    /// Agents, comma-separated (pomcp-true: POMCP on the true model, the upper bound; random;
    /// factored, baddr, trans, obs: the Bayes-adaptive learners).
    #[arg(
        long,
        value_delimiter = ',',
        num_args = 1,
        default_value = "pomcp-true"
    )]
    pub agent: Vec<AgentKind>,
    /// The hidden truth: a tool order (otd, e.g. 0,2,1; as many as --tools) or two speeds
    /// (std, e.g. 10,20).
    #[arg(long, value_delimiter = ',', num_args = 1, value_parser = trimmed_u32)]
    pub truth: Option<Vec<u32>>,
    /// The number of tools (otd only; default 3); --truth then has as many.
    #[arg(long)]
    pub tools: Option<u64>,
    /// Independent runs per agent (seeds seed..seed+runs).
    #[arg(long, default_value_t = 1)]
    pub runs: u64,
    /// Episodes per run.
    #[arg(long, default_value_t = 5)]
    pub episodes: u64,
    /// POMCP simulations per step.
    #[arg(long, default_value_t = 1024)]
    pub sims: u64,
    /// UCB1 exploration constant (default: 300 for otd, 500 for std; with --planner guided 300).
    #[arg(long, allow_negative_numbers = true)]
    pub exploration: Option<f64>,
    /// Root-parallel search trees per step (learners), each with its share of --sims, on up to
    /// as many threads as cores; the result does not depend on the threads.
    #[arg(long, default_value_t = 1)]
    pub trees: u64,
    /// The planner: paper (uniform rollouts, a new tree every step: the paper's figures, and
    /// the default of `robrl up` too, so both give the same returns) or guided (the domain's
    /// rollout policy, the subtree kept between steps: near the optimum on every STD truth for
    /// pomcp-true; not yet measured for the learners).
    #[arg(long, default_value = "paper", value_parser = parse_planner)]
    pub planner: PlannerKind,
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
    /// Probability that the basket is observed correctly (otd only: its imperfect observation
    /// model; default 1).
    #[arg(long)]
    pub p_correct: Option<f64>,
    /// The same probability in the prior's training data (otd only; default: --p-correct).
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
    /// SGD steps per accepted particle and real step, each on the same tuple with a fresh
    /// dropout mask (docs/spec.md section 4: 1; more is not the paper's method, see the README's
    /// "Learning beyond the prior").
    #[arg(long, default_value_t = 1)]
    pub online_steps: u64,
    /// Chunks the belief update is split into, each with its own random stream, run on the
    /// cores at once (1: the paper's draws; the result depends on the chunks, never on the
    /// cores; README, "Performance").
    #[arg(long, default_value_t = 1)]
    pub update_chunks: u64,
    /// Experimental: the state carries each human's clock, steps since its stage began, which
    /// the networks read (a deviation from docs/spec.md sections 2 and 3; see the README).
    #[arg(long)]
    pub human_clocks: bool,
    /// The world's human stage duration in primitive steps (otd only; default docs/spec.md's
    /// 15): a held-out truth, the prior keeps 15.
    #[arg(long)]
    pub stage_duration: Option<u32>,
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
    /// The domain.
    #[arg(long, default_value = "otd")]
    pub domain: DomainKind,
    /// Model variant.
    #[arg(long, default_value = "factored")]
    pub variant: VariantName,
    /// Number of tools (otd only; default 3).
    #[arg(long)]
    pub tools: Option<u64>,
    /// Probability that the basket is observed correctly in the training data (otd only;
    /// default 1).
    #[arg(long)]
    pub p_correct: Option<f64>,
    /// Experimental: train on states that carry the humans' clocks.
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
    /// Also draws the files' curves on one figure (PNG; a log episode axis past 100 episodes,
    /// pomcp-true as the dashed upper bound).
    #[arg(long, value_name = "PNG")]
    pub plot: Option<PathBuf>,
}

/// Arguments of `robrl bench` (the figures and their JSON keys: docs/bench.md).
#[derive(Debug, Args, Clone)]
pub struct BenchArgs {
    /// Sections to run, in any order (none: all): planner (POMCP on the true simulators),
    /// learner (network passes, belief updates and planning on the OTD Bayes-adaptive model),
    /// prior (training the OTD prior ensemble), snapshot (belief snapshot write and restore),
    /// up (a short `robrl up` run: per-step phases, the learner's and planner's memory),
    /// record (that run without and with --record, alternated: what recording adds a step).
    #[arg(value_name = "SECTION")]
    pub sections: Vec<String>,
    /// One JSON object on stdout instead of the table (progress stays on stderr).
    #[arg(long)]
    pub json: bool,
    /// Particles of the belief (learner, snapshot, up).
    #[arg(long, default_value_t = 1024)]
    pub particles: usize,
    /// Particles of the small belief (learner: the p64 figure).
    #[arg(long, default_value_t = 64)]
    pub small_particles: usize,
    /// Real steps (belief update, then a search) of the learner section.
    #[arg(long, default_value_t = 8)]
    pub ba_steps: usize,
    /// Episodes of the up section's `robrl up` run.
    #[arg(long, default_value_t = 2)]
    pub up_episodes: u64,
    /// Prior training settings (the factored OTD prior, cached like experiments').
    #[command(flatten)]
    pub prior: PriorArgs,
    /// Directory of cached priors (learner, snapshot, up).
    #[arg(long, default_value = "out/priors")]
    pub prior_cache: PathBuf,
    /// Scratch directory for the snapshot files and the up run (removed afterwards; on the
    /// disk to measure, not a tmpfs).
    #[arg(long, default_value = "out/bench")]
    pub dir: PathBuf,
    /// Simulations per search.
    #[arg(long, default_value_t = 1024)]
    pub sims: u64,
    /// Root-parallel planning trees of the learner and up sections (default: one per core,
    /// both cores on a 2-core machine; the learner section also times one tree).
    #[arg(long)]
    pub trees: Option<u64>,
    /// Searches per domain (planner).
    #[arg(long, default_value_t = 20)]
    pub searches: u64,
}

impl ExperimentArgs {
    /// Checks every argument; the first bad one is named in the error. The ranges are the
    /// parameter sets' ([`crate::params`]), shared with the robot config.
    pub fn validate(&self) -> Result<ExperimentSpec, UsageError> {
        let domain = self.domain;
        let mut agents = Vec::new();
        for &agent in &self.agent {
            if agents.contains(&agent) {
                return Err(UsageError::new(
                    "agent",
                    format!("'{}' given twice", agent.name()),
                ));
            }
            agents.push(agent);
        }
        otd_only(Field::PCorrect, domain, self.p_correct.is_some())?;
        otd_only(Field::PriorPCorrect, domain, self.prior_p_correct.is_some())?;
        let p_correct = self.p_correct.unwrap_or(1.0);
        let run = RunParams {
            world: WorldParams {
                truth: self.truth.clone(),
                p_correct,
                human_clocks: self.human_clocks,
                stage_duration: self.stage_duration,
                ..WorldParams::new(domain)
            },
            tools: self.tools,
            episodes: self.episodes,
        }
        .check()?;
        let prior_params = WorldParams {
            p_correct: self.prior_p_correct.unwrap_or(p_correct),
            human_clocks: self.human_clocks,
            ..WorldParams::new(domain)
        };
        let (prior_world, _) = check_world(&prior_params, Field::PriorPCorrect)?;
        let runs = positive("runs", self.runs)?;
        let planner = PlannerParams {
            sims: Some(self.sims),
            deadline_ms: self.deadline_ms,
            exploration: self.exploration,
            trees: self.trees,
            kind: self.planner,
        }
        .check(domain)?;
        let belief = BeliefParams {
            particles: self.particles as u64,
            attempts: self.attempts,
            online_lr: self.online_lr,
            online_steps: self.online_steps,
            update_chunks: self.update_chunks,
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

/// One item of a comma-separated list of integers, spaces around it allowed (`0, 2, 1`).
/// A planner by name (`--planner`).
pub(crate) fn parse_planner(name: &str) -> Result<PlannerKind, UnknownPlanner> {
    name.parse()
}

pub(crate) fn trimmed_u32(item: &str) -> Result<u32, std::num::ParseIntError> {
    item.trim().parse()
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
        let domain = self.domain;
        otd_only(Field::PCorrect, domain, self.p_correct.is_some())?;
        // The prior covers every order of the tools: the truth only sets their number.
        let truth = resolve_truth(domain, None, self.tools)?;
        let params = WorldParams {
            truth,
            p_correct: self.p_correct.unwrap_or(1.0),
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
            variant: self.variant.0,
            training: self.prior.validate(domain)?,
            out: self.out.clone(),
            jobs: jobs_or_cores(self.jobs)?,
        })
    }
}

/// Which running `robrl up` `robrl status` and `robrl stop` talk to.
#[derive(Debug, Args, Clone)]
pub struct ControlTarget {
    /// The run's output directory (default: run.out of --config, or of the embedded default
    /// config).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The config whose run.out to use.
    #[arg(long, conflicts_with = "out")]
    pub config: Option<PathBuf>,
    /// The control socket itself (default: the one of the output directory in the runtime
    /// directory: $RUNTIME_DIRECTORY, $XDG_RUNTIME_DIR/robrl or /tmp/robrl-<uid>).
    #[arg(long)]
    pub socket: Option<PathBuf>,
}

/// Arguments of `robrl status`.
#[derive(Debug, Args, Clone)]
pub struct StatusArgs {
    /// Which run.
    #[command(flatten)]
    pub target: ControlTarget,
    /// The status as JSON (one object) instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `robrl stop`.
#[derive(Debug, Args, Clone)]
pub struct StopArgs {
    /// Which run.
    #[command(flatten)]
    pub target: ControlTarget,
    /// How long to wait for the run to stop (its control socket to go).
    #[arg(long, default_value_t = 60)]
    pub wait_secs: u64,
}
