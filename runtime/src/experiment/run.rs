//! Runs a checked experiment: every agent, every run, every episode, in parallel over runs.
//!
//! Runs are independent (each has its own seed and its own agent), so running them on several
//! threads changes nothing in the results: a run is a pure function of its seed and budget.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::{Context, Result};
use robrl_actors::agent::{Agent, BeliefConfig, PomcpTrueAgent, RandomAgent, run_episode};
use robrl_actors::clock::MonotonicClock;
use robrl_actors::planner::PomcpConfig;
use robrl_domains::FactoredPomdp;

use super::spec::{AgentKind, ExperimentSpec, World};
use crate::results::{ExperimentResults, RunResult};

/// Called after every finished episode (for progress bars).
pub trait Progress: Sync {
    /// One more episode of `agent` finished with discounted return `ret`.
    fn episode_done(&self, agent: AgentKind, run_seed: u64, episode: u64, ret: f64);
}

/// Progress that reports nothing.
pub struct Silent;

impl Progress for Silent {
    fn episode_done(&self, _: AgentKind, _: u64, _: u64, _: f64) {}
}

/// Runs every agent of `spec` and collects one results set per agent.
pub fn run_experiment(
    spec: &ExperimentSpec,
    progress: &dyn Progress,
) -> Result<Vec<ExperimentResults>> {
    spec.agents
        .iter()
        .map(|&agent| match &spec.world {
            World::Otd(world) => run_agent(spec, world, agent, progress),
            World::Std(world) => run_agent(spec, world, agent, progress),
        })
        .collect()
}

/// The configuration recorded in `results.json`.
pub fn config_json(spec: &ExperimentSpec, agent: AgentKind) -> serde_json::Value {
    serde_json::json!({
        "runs": spec.runs,
        "episodes": spec.episodes,
        "sims": if agent == AgentKind::Random { None } else { Some(spec.sims) },
        "exploration": spec.exploration,
        "particles": spec.particles,
        "seed": spec.seed,
        "deadline_ms": spec.deadline.map(|d| d.as_millis() as u64),
        "horizon": robrl_domains::otd::HORIZON,
        "discount": robrl_domains::otd::GAMMA,
    })
}

fn build_agent<D: FactoredPomdp + 'static>(
    spec: &ExperimentSpec,
    world: &D,
    kind: AgentKind,
) -> Box<dyn Agent> {
    match kind {
        AgentKind::Random => Box::new(RandomAgent::new(world.num_actions())),
        AgentKind::PomcpTrue => {
            let planner = PomcpConfig {
                exploration: spec.exploration,
                max_simulations: Some(spec.sims),
                deadline: spec.deadline,
            };
            let belief = BeliefConfig {
                particles: spec.particles,
                ..BeliefConfig::default()
            };
            Box::new(PomcpTrueAgent::new(world.clone(), planner, belief))
        }
    }
}

fn run_agent<D: FactoredPomdp + Sync + 'static>(
    spec: &ExperimentSpec,
    world: &D,
    kind: AgentKind,
    progress: &dyn Progress,
) -> Result<ExperimentResults> {
    let next = AtomicUsize::new(0);
    let runs: Mutex<Vec<Option<RunResult>>> = Mutex::new(vec![None; spec.runs as usize]);
    std::thread::scope(|scope| {
        for _ in 0..spec.jobs.min(spec.runs as usize).max(1) {
            scope.spawn(|| {
                loop {
                    let r = next.fetch_add(1, Ordering::Relaxed);
                    if r >= spec.runs as usize {
                        break;
                    }
                    let seed = spec.seed + r as u64;
                    let mut agent = build_agent(spec, world, kind);
                    let clock = MonotonicClock::start();
                    let returns = (0..spec.episodes)
                        .map(|episode| {
                            let record = run_episode(world, agent.as_mut(), seed, episode, &clock);
                            progress.episode_done(kind, seed, episode, record.discounted_return);
                            record.discounted_return
                        })
                        .collect();
                    let mut runs = runs.lock().expect("no worker panicked");
                    runs[r] = Some(RunResult { seed, returns });
                }
            });
        }
    });
    let runs: Vec<RunResult> = runs
        .into_inner()
        .expect("no worker panicked")
        .into_iter()
        .collect::<Option<_>>()
        .context("a run did not finish")?;
    ExperimentResults::from_runs(
        world.name(),
        kind.name(),
        spec.truth.clone(),
        config_json(spec, kind),
        runs,
    )
    .context("collecting results")
}
