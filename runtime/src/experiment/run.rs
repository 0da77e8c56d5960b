//! Runs a checked experiment: every agent, every run, every episode, in parallel over runs.
//!
//! Runs are independent (each has its own seed and its own agent), so running them on several
//! threads changes nothing in the results: a run is a pure function of its seed and budget.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use robrl_actors::agent::{Agent, BeliefConfig, PomcpTrueAgent, RandomAgent, run_episode};
use robrl_actors::clock::MonotonicClock;
use robrl_actors::learner::Variant;
use robrl_actors::learner::agent::BaAgent;
use robrl_actors::learner::prior::{PriorEnsemble, expected_header};
use robrl_actors::planner::TreeSplit;
use robrl_baselines::{DrqnAgent, DrqnSettings, RppoAgent, RppoSettings};
use robrl_domains::FactoredPomdp;

use super::spec::{AgentKind, ExperimentSpec};
use crate::domain::World;
use crate::results::{ExperimentResults, ResultsError, RunResult};
use crate::store::prior::{PriorStoreError, Provenance, load_or_train, read_prior};

/// Why an experiment could not run to its results.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// A prior could not be read, checked or trained.
    #[error(transparent)]
    Prior(#[from] PriorStoreError),
    /// A run's worker ended without its returns (a worker panicked).
    #[error("run {0} did not finish")]
    RunMissing(usize),
    /// The runs' returns do not make a results set.
    #[error("collecting results")]
    Results(#[source] ResultsError),
}

/// Called as work finishes (for progress bars).
pub trait Progress: Sync {
    /// Training of a prior with `epochs` epochs in all begins.
    fn prior_started(&self, variant: Variant, epochs: u64);
    /// One more epoch of prior training finished.
    fn prior_epoch(&self);
    /// A prior is ready.
    fn prior_ready(&self, path: &Path, provenance: Provenance);
    /// One more episode of `agent` finished with discounted return `ret`.
    fn episode_done(&self, agent: AgentKind, run_seed: u64, episode: u64, ret: f64);
}

/// Progress that reports nothing.
pub struct Silent;

impl Progress for Silent {
    fn prior_started(&self, _: Variant, _: u64) {}
    fn prior_epoch(&self) {}
    fn prior_ready(&self, _: &Path, _: Provenance) {}
    fn episode_done(&self, _: AgentKind, _: u64, _: u64, _: f64) {}
}

/// Runs every agent of `spec` and collects one results set per agent.
pub fn run_experiment(
    spec: &ExperimentSpec,
    progress: &dyn Progress,
) -> Result<Vec<ExperimentResults>, ExperimentError> {
    spec.agents
        .iter()
        .map(|&agent| match (&spec.world, &spec.prior_world) {
            (World::Otd(world), World::Otd(prior)) => {
                run_agent(spec, world, prior, agent, progress)
            }
            (World::Std(world), World::Std(prior)) => {
                run_agent(spec, world, prior, agent, progress)
            }
            _ => unreachable!("the prior world is built from the same domain"),
        })
        .collect()
}

/// The prior of `variant` for `spec`: the file given with `--prior` (checked against what
/// this experiment needs), else from the cache, else trained and cached.
pub fn prior_for<D: FactoredPomdp + Sync>(
    spec: &ExperimentSpec,
    prior_domain: &D,
    variant: Variant,
    progress: &dyn Progress,
) -> Result<(PriorEnsemble, PathBuf), ExperimentError> {
    if let Some(path) = &spec.prior_file {
        let expected = expected_header(
            prior_domain,
            variant,
            &spec.prior,
            spec.prior_world.prior_params(),
        );
        let prior = read_prior(path, &expected)?;
        progress.prior_ready(path, Provenance::Cached);
        return Ok((prior, path.clone()));
    }
    let members = prior_domain.prior_hypotheses().len() as u64;
    progress.prior_started(variant, 2 * members * spec.prior.epochs as u64);
    let (prior, path, provenance) = load_or_train(
        prior_domain,
        variant,
        &spec.prior,
        spec.prior_world.prior_params(),
        &spec.prior_cache,
        spec.jobs,
        &|| progress.prior_epoch(),
    )?;
    progress.prior_ready(&path, provenance);
    Ok((prior, path))
}

/// The configuration recorded in `results.json`.
pub fn config_json(
    spec: &ExperimentSpec,
    agent: AgentKind,
    prior: Option<&Path>,
) -> serde_json::Value {
    let learner = matches!(agent, AgentKind::Learner(_));
    let mut config = serde_json::json!({
        "prior": prior.map(|p| p.display().to_string()),
        "prior_training": learner.then(|| crate::results::prior_training_json(&spec.prior)),
        "attempts_per_particle": learner.then_some(spec.belief.attempts_per_particle),
        "reward_evidence": learner.then_some(spec.belief.reward_evidence),
        "learning_rate": learner.then(|| crate::results::f32_setting(spec.belief.learning_rate)),
        "sgd_steps": learner.then_some(spec.belief.sgd_steps),
        "update_chunks": learner.then_some(spec.belief.update_chunks),
        "human_clocks": spec.world.human_clocks(),
        "p_correct": spec.world.p_correct(),
        "stage_duration": spec.world.stage_duration(),
        "prior_p_correct": spec.prior_world.p_correct(),
        "runs": spec.runs,
        "episodes": spec.episodes,
        "sims": if agent == AgentKind::Random || agent.model_free() { None } else { spec.planner.sims },
        "exploration": spec.planner.exploration,
        "planner": (agent != AgentKind::Random).then(|| spec.planner.kind.name()),
        "trees": learner.then_some(spec.planner.trees),
        "particles": spec.belief.particles,
        "seed": spec.seed,
        "deadline_ms": spec.planner.deadline.map(|d| d.as_millis() as u64),
        "horizon": robrl_domains::otd::HORIZON,
        "discount": robrl_domains::otd::GAMMA,
    });
    if let (Some(settings), Some(object)) = (model_free_settings(agent), config.as_object_mut()) {
        object.insert("model_free".to_owned(), settings);
    }
    config
}

/// The hyper-parameters of a model-free baseline, as recorded in `results.json`.
fn model_free_settings(agent: AgentKind) -> Option<serde_json::Value> {
    match agent {
        AgentKind::Drqn => serde_json::to_value(DrqnSettings::default()).ok(),
        AgentKind::Rppo => serde_json::to_value(RppoSettings::default()).ok(),
        _ => None,
    }
}

fn build_agent<D: FactoredPomdp + Sync + 'static>(
    spec: &ExperimentSpec,
    world: &D,
    prior_domain: &D,
    kind: AgentKind,
    prior: Option<&PriorEnsemble>,
) -> Box<dyn Agent> {
    let planner = spec.planner.kind.config(
        spec.planner.exploration,
        spec.planner.sims,
        spec.planner.deadline,
    );
    match (kind, prior) {
        (AgentKind::Random, _) => Box::new(RandomAgent::new(world.num_actions())),
        (AgentKind::PomcpTrue, _) => {
            let belief = BeliefConfig {
                particles: spec.belief.particles,
                attempts_per_particle: spec.belief.attempts_per_particle,
            };
            Box::new(PomcpTrueAgent::new(world.clone(), planner, belief))
        }
        (AgentKind::Learner(_), Some(prior)) => Box::new(
            BaAgent::new(prior_domain.clone(), prior, planner, spec.belief.clone())
                .with_trees(TreeSplit::trees(spec.planner.trees)),
        ),
        (AgentKind::Learner(_), None) => {
            unreachable!("a learner's prior is loaded before its runs")
        }
        (AgentKind::Drqn, _) => Box::new(DrqnAgent::new(world, DrqnSettings::default())),
        (AgentKind::Rppo, _) => Box::new(RppoAgent::new(world, RppoSettings::default())),
    }
}

fn run_agent<D: FactoredPomdp + Sync + 'static>(
    spec: &ExperimentSpec,
    world: &D,
    prior_domain: &D,
    kind: AgentKind,
    progress: &dyn Progress,
) -> Result<ExperimentResults, ExperimentError> {
    let prior = match kind {
        AgentKind::Learner(variant) => Some(prior_for(spec, prior_domain, variant, progress)?),
        _ => None,
    };
    let prior_ref = prior.as_ref().map(|(p, _)| p);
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
                    let mut agent = build_agent(spec, world, prior_domain, kind, prior_ref);
                    let clock = MonotonicClock::start();
                    let returns = (0..spec.episodes)
                        .map(|episode| {
                            let record = run_episode(world, agent.as_mut(), seed, episode, &clock);
                            progress.episode_done(kind, seed, episode, record.discounted_return);
                            record.discounted_return
                        })
                        .collect();
                    let belief_digest = agent.belief_digest().map(|d| format!("{d:016x}"));
                    let mut runs = runs.lock().expect("no worker panicked");
                    runs[r] = Some(RunResult {
                        seed,
                        returns,
                        belief_digest,
                    });
                }
            });
        }
    });
    let runs: Vec<RunResult> = runs
        .into_inner()
        .expect("no worker panicked")
        .into_iter()
        .enumerate()
        .map(|(r, run)| run.ok_or(ExperimentError::RunMissing(r)))
        .collect::<Result<_, _>>()?;
    ExperimentResults::from_runs(
        world.name(),
        kind.name(),
        spec.truth.clone(),
        config_json(spec, kind, prior.as_ref().map(|(_, path)| path.as_path())),
        runs,
    )
    .map_err(ExperimentError::Results)
}
