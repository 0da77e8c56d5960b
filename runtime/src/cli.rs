//! The `robrl` command line: argument types and their validation into checked settings.

use std::path::PathBuf;
use std::time::Duration;

use clap::{Args, Parser, Subcommand};

use crate::experiment::spec::{parse_list, positive};
use crate::experiment::{AgentKind, DomainKind, ExperimentSpec, UsageError, World};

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
    /// Prints throughput figures of the cores.
    Bench(BenchArgs),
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
    /// UCB1 exploration constant (default: 112 for otd, 500 for std).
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
}

/// Arguments of `robrl bench`.
#[derive(Debug, Args, Clone)]
pub struct BenchArgs {
    /// What to measure: planner.
    pub target: String,
    /// Simulations per search.
    #[arg(long, default_value_t = 1024)]
    pub sims: u64,
    /// Searches per domain.
    #[arg(long, default_value_t = 20)]
    pub searches: u64,
}

impl ExperimentArgs {
    /// Checks every argument; the first bad one is named in the error.
    pub fn validate(&self) -> Result<ExperimentSpec, UsageError> {
        let domain = DomainKind::parse(&self.domain)?;
        let mut agents = Vec::new();
        for name in self.agent.split(',') {
            let agent = AgentKind::parse(name.trim())?;
            if agents.contains(&agent) {
                return Err(UsageError::new("agent", format!("'{name}' given twice")));
            }
            agents.push(agent);
        }
        let truth = match &self.truth {
            Some(text) => parse_list("truth", text)?,
            None => domain.default_truth(),
        };
        let world = World::build(domain, &truth)?;
        let runs = positive("runs", self.runs)?;
        let episodes = positive("episodes", self.episodes)?;
        if episodes > 10_000 {
            return Err(UsageError::new("episodes", "at most 10000"));
        }
        let sims = positive("sims", self.sims)?;
        let exploration = self.exploration.unwrap_or(domain.default_exploration());
        if !(exploration.is_finite() && exploration > 0.0) {
            return Err(UsageError::new(
                "exploration",
                "must be a positive finite number",
            ));
        }
        let particles = positive("particles", self.particles as u64)? as usize;
        let deadline = match self.deadline_ms {
            Some(ms) => Some(Duration::from_millis(positive("deadline-ms", ms)?)),
            None => None,
        };
        let jobs = match self.jobs {
            Some(jobs) => positive("jobs", jobs as u64)? as usize,
            None => std::thread::available_parallelism().map_or(1, |n| n.get()),
        };
        Ok(ExperimentSpec {
            domain,
            world,
            truth,
            agents,
            runs,
            episodes,
            sims,
            exploration,
            particles,
            seed: self.seed,
            deadline,
            jobs,
            out: self.out.clone(),
        })
    }
}
