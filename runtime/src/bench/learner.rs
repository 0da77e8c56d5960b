//! The learner section on the factored OTD model: network passes, and real steps of the
//! learning agent (its belief update, then its POMCP search on the updated belief) at `P`
//! particles and at a small `P`, with the bench's planning trees (and with one tree besides,
//! when that is more than one).
//!
//! Guarantees: the agent is the one `robrl experiment` runs ([`BaAgent`]: the same update, the
//! same `plan_on` search, seeded by `(run, episode, step)`), acting in the true OTD world of
//! order (0, 1, 2); only the searches that follow a real update are timed (the first search of
//! an episode plans on the prior's few shared network sets, the cheap case). Every step's work
//! is a pure function of the seeds and budgets; only its time varies.

use std::time::Instant;

use robrl_actors::agent::Agent;
use robrl_actors::clock::MonotonicClock;
use robrl_actors::episode::StepContext;
use robrl_actors::learner::agent::BaAgent;
use robrl_actors::learner::mlp::Scratch;
use robrl_actors::learner::prior::PriorEnsemble;
use robrl_actors::learner::{BeliefSettings, NetSpec, Variant};
use robrl_actors::planner::{PomcpConfig, TreeSplit};
use robrl_actors::seed::{Purpose, rng_for};
use robrl_domains::{Otd, Pomdp};

use super::{BenchError, BenchSettings, Figures, Progress, fields};
use crate::actors::timing::median;
use crate::domain::{DomainKind, World};

/// The factored OTD prior of `settings.training`, from the cache (trained and cached when
/// missing).
pub fn cached_prior(
    settings: &BenchSettings,
    progress: Progress<'_>,
) -> Result<PriorEnsemble, BenchError> {
    let otd = Otd::with_order([0, 1, 2]);
    let params = World::Otd(otd.clone()).prior_params();
    progress(&format!(
        "bench: the factored OTD prior from {} (trained there if missing)",
        settings.prior_cache.display()
    ));
    let (prior, path, _) = crate::store::prior::load_or_train(
        &otd,
        Variant::Factored,
        &settings.training,
        params,
        &settings.prior_cache,
        settings.threads,
        &|| {},
    )?;
    progress(&format!("bench: prior {}", path.display()));
    Ok(prior)
}

/// What the real steps of one episode measured.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EpisodeTimes {
    /// Each belief update, nanoseconds, in step order.
    pub update_ns: Vec<u64>,
    /// Acceptance rate of each update.
    pub acceptance: Vec<f64>,
    /// Each search after an update, nanoseconds.
    pub search_ns: Vec<u64>,
    /// Simulations of each of those searches.
    pub simulations: Vec<u64>,
    /// Network bytes of the belief after the first update.
    pub network_bytes_after_first: Option<usize>,
}

impl EpisodeTimes {
    /// Simulations per second over the timed searches.
    pub fn sims_per_s(&self) -> f64 {
        let ns: u64 = self.search_ns.iter().sum();
        self.simulations.iter().sum::<u64>() as f64 / (ns as f64 / 1e9)
    }
}

/// Up to `steps` real steps of the learning agent with `particles` particles updated in
/// `update_chunks` chunks and `sims` simulations per search split over `trees` root-parallel
/// trees, in one episode of the true OTD world (0, 1, 2) seeded by `seed`.
pub fn episode_times(
    prior: &PriorEnsemble,
    particles: usize,
    update_chunks: u32,
    sims: u64,
    trees: usize,
    steps: usize,
    seed: u64,
) -> EpisodeTimes {
    let truth = Otd::with_order([0, 1, 2]);
    let planner = PomcpConfig::with_simulations(sims, DomainKind::Otd.default_exploration());
    let settings = BeliefSettings {
        particles,
        update_chunks,
        ..BeliefSettings::default()
    };
    let mut agent =
        BaAgent::new(truth.clone(), prior, planner, settings).with_trees(TreeSplit::trees(trees));
    let clock = MonotonicClock::start();
    let mut world_rng = rng_for(seed, 0, 0, Purpose::World);
    let mut state = truth.sample_initial_state(&mut world_rng);
    agent.begin_episode(seed, 0);
    let mut times = EpisodeTimes::default();
    let horizon = truth.horizon();
    let ctx = |step: usize| StepContext {
        run_seed: seed,
        episode: 0,
        step: step as u64,
        steps_left: horizon - step,
    };
    let (mut action, _) = agent.act(&ctx(0), &clock);
    for step in 0..steps.min(horizon - 1) {
        let next = truth.step(&state, action, &mut world_rng);
        if next.terminal {
            break;
        }
        let started = Instant::now();
        agent.observe(&ctx(step), action, &next.obs, next.reward);
        times.update_ns.push(started.elapsed().as_nanos() as u64);
        if let Some(stats) = agent.last_update() {
            times.acceptance.push(stats.acceptance_rate());
        }
        if times.network_bytes_after_first.is_none() {
            times.network_bytes_after_first = agent.belief().map(|b| b.network_bytes());
        }
        let started = Instant::now();
        let (chosen, stats) = agent.act(&ctx(step + 1), &clock);
        times.search_ns.push(started.elapsed().as_nanos() as u64);
        times.simulations.push(stats.map_or(0, |s| s.simulations));
        action = chosen;
        state = next.state;
    }
    times
}

/// Microseconds per call of `pass`, over `passes` calls.
fn per_call_us(passes: u32, mut pass: impl FnMut()) -> f64 {
    let started = Instant::now();
    for _ in 0..passes {
        pass();
    }
    started.elapsed().as_secs_f64() * 1e6 / f64::from(passes)
}

/// The learner figures.
pub fn figures(settings: &BenchSettings, prior: &PriorEnsemble, progress: Progress<'_>) -> Figures {
    let mut figures = Figures::default();
    let otd = Otd::with_order([0, 1, 2]);
    let spec = NetSpec::new(&otd, Variant::Factored);
    let mut rng = rng_for(0, 0, 0, Purpose::Plan);
    if let Some(member) = prior.members.first() {
        let nets = &member.nets;
        let mut scratch = Scratch::default();
        let x: Vec<f32> = (0..spec.transition_input())
            .map(|i| (i % 3) as f32)
            .collect();
        let targets = vec![0u8; spec.transition.len()];
        let forward = per_call_us(20_000, || {
            std::hint::black_box(nets.transition.forward(&x, &mut rng, &mut scratch)[0]);
        });
        figures.number(fields::MLP_FORWARD_US, forward);
        let mut copy = nets.transition.clone();
        let sgd = per_call_us(20_000, || {
            std::hint::black_box(copy.sgd_step(&x, &targets, 0.001, &mut rng, &mut scratch));
        });
        figures.number(fields::MLP_SGD_STEP_US, sgd);
        let bytes = nets.num_params() * std::mem::size_of::<f32>();
        figures.number(fields::PARTICLE_NETWORKS_KIB, bytes as f64 / 1024.0);
    }

    progress(&format!(
        "bench: learner: {} real steps at P = {}, {} sims each, {} tree(s)",
        settings.ba_steps, settings.particles, settings.sims, settings.trees
    ));
    let large = episode_times(
        prior,
        settings.particles,
        1,
        settings.sims,
        settings.trees,
        settings.ba_steps,
        0,
    );
    let first = large.update_ns.first().copied();
    figures.set(fields::BELIEF_UPDATES, large.update_ns.len() as u64);
    if let Some(first) = first {
        figures.number(fields::BELIEF_UPDATE_P1024_FIRST_MS, first as f64 / 1e6);
        figures.number(
            fields::BELIEF_UPDATE_P1024_MS,
            median(large.update_ns.clone()) as f64 / 1e6,
        );
    }
    if !large.acceptance.is_empty() {
        let mean = large.acceptance.iter().sum::<f64>() / large.acceptance.len() as f64;
        figures.number(fields::BELIEF_UPDATE_ACCEPTANCE_PCT, mean * 100.0);
    }
    if let Some(bytes) = large.network_bytes_after_first {
        figures.number(
            fields::BELIEF_NETWORKS_AFTER_UPDATE_MIB,
            bytes as f64 / super::snapshot::MIB,
        );
    }
    if !large.search_ns.is_empty() {
        figures.number(
            fields::OTD_BA_PLAN_1024_SIMS_MS,
            median(large.search_ns.clone()) as f64 / 1e6,
        );
        figures.number(fields::OTD_BA_SIMS_PER_S_P1024, large.sims_per_s());
    }
    figures.set(fields::OTD_BA_PLAN_TREES, settings.trees as u64);
    let one_tree = if settings.trees == 1 {
        large
    } else {
        progress(&format!(
            "bench: learner: the same at P = {} with one tree",
            settings.particles
        ));
        episode_times(
            prior,
            settings.particles,
            1,
            settings.sims,
            1,
            settings.ba_steps,
            0,
        )
    };
    if !one_tree.search_ns.is_empty() {
        figures.number(
            fields::OTD_BA_PLAN_1024_SIMS_ONE_TREE_MS,
            median(one_tree.search_ns) as f64 / 1e6,
        );
    }

    let cores = std::thread::available_parallelism().map_or(1, usize::from) as u32;
    progress(&format!(
        "bench: learner: the same at P = {} with the update in {cores} chunks",
        settings.particles
    ));
    let chunked = episode_times(
        prior,
        settings.particles,
        cores,
        settings.sims,
        settings.trees,
        settings.ba_steps,
        0,
    );
    figures.set(fields::BELIEF_UPDATE_CHUNKS, u64::from(cores));
    if !chunked.update_ns.is_empty() {
        figures.number(
            fields::BELIEF_UPDATE_P1024_CHUNKED_MS,
            median(chunked.update_ns) as f64 / 1e6,
        );
    }

    progress(&format!(
        "bench: learner: {} real steps at P = {}, {} tree(s)",
        settings.ba_steps, settings.small_particles, settings.trees
    ));
    let small = episode_times(
        prior,
        settings.small_particles,
        1,
        settings.sims,
        settings.trees,
        settings.ba_steps,
        0,
    );
    if !small.search_ns.is_empty() {
        figures.number(fields::OTD_BA_SIMS_PER_S_P64, small.sims_per_s());
    }
    figures
}
