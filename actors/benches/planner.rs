//! POMCP benchmarks: one 1024-simulation search from the initial state on the true OTD and STD
//! simulators, and on the factored Bayes-adaptive OTD model with a small trained prior; and the
//! planning step (`plan_on`) after a real update, when every particle has its own networks, at
//! P = 64 (warm caches) and P = 1024 (each simulation's root brings cold weights), with one tree
//! and two.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use robrl_actors::clock::MonotonicClock;
use robrl_actors::episode::StepContext;
use robrl_actors::learner::prior::{PriorTraining, train_ensemble};
use robrl_actors::learner::{
    BaModel, Belief, BeliefSets, BeliefSettings, NetSpec, SetModel, Variant, plan_on,
};
use robrl_actors::planner::{Forest, Pomcp, PomcpConfig, TreeSplit};
use robrl_domains::{FeatureVec, Otd, Pomdp, Speedy};

const SIMS: u64 = 1024;

fn true_model(c: &mut Criterion) {
    let mut group = c.benchmark_group("pomcp_true_model");
    group.throughput(Throughput::Elements(SIMS));
    group
        .measurement_time(Duration::from_secs(3))
        .sample_size(20);
    let config = PomcpConfig::with_simulations(SIMS, 112.0);
    let clock = MonotonicClock::start();
    let otd = Otd::with_order([0, 1, 2]);
    let s0 = otd.sample_initial_state(&mut Pcg64Mcg::seed_from_u64(0));
    let mut tree = Pomcp::<FeatureVec>::new();
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    group.bench_function("otd_1024_sims", |b| {
        b.iter(|| {
            black_box(
                tree.search(&otd, |_| s0, 20, &config, &clock, &mut rng)
                    .action,
            )
        })
    });
    let speedy = Speedy::new(&[10, 20]).expect("valid");
    let s0 = speedy.sample_initial_state(&mut rng);
    group.bench_function("std_1024_sims", |b| {
        b.iter(|| {
            black_box(
                tree.search(&speedy, |_| s0, 20, &config, &clock, &mut rng)
                    .action,
            )
        })
    });
    group.finish();
}

/// The factored OTD model on a small prior (500 samples, 200 epochs: quick to train, the
/// networks' full width).
fn small_otd_model() -> BaModel<Otd> {
    let otd = Otd::with_order([0, 1, 2]);
    let training = PriorTraining {
        samples: 500,
        epochs: 200,
        ..PriorTraining::default()
    };
    let prior =
        train_ensemble(&otd, Variant::Factored, &training, vec![], 2, &|| {}).expect("trains");
    BaModel::new(
        otd.clone(),
        NetSpec::new(&otd, Variant::Factored),
        prior.particles(),
    )
}

fn bayes_adaptive_model(c: &mut Criterion) {
    let model = small_otd_model();
    let mut rng = Pcg64Mcg::seed_from_u64(2);
    let belief = Belief::from_prior(&model, 1024, &mut rng);
    let sets = BeliefSets::of(&belief);
    let on_sets = SetModel::new(&model, &sets);
    let config = PomcpConfig::with_simulations(SIMS, 112.0);
    let clock = MonotonicClock::start();
    let mut tree = Pomcp::<FeatureVec>::new();
    let mut group = c.benchmark_group("pomcp_bayes_adaptive");
    group.throughput(Throughput::Elements(SIMS));
    group
        .measurement_time(Duration::from_secs(5))
        .sample_size(10);
    group.bench_function("otd_factored_1024_sims", |b| {
        b.iter(|| {
            black_box(
                tree.search(
                    &on_sets,
                    |r| on_sets.sample_root(r),
                    20,
                    &config,
                    &clock,
                    &mut rng,
                )
                .action,
            )
        })
    });
    group.finish();
    let mut group = c.benchmark_group("belief_update");
    group
        .measurement_time(Duration::from_secs(5))
        .sample_size(10);
    let settings = BeliefSettings::default();
    let obs = FeatureVec::from_slice(&[0, 1, 0, 0, 0]);
    group.bench_function("otd_factored_p1024_get0", |b| {
        b.iter(|| {
            let mut fresh = belief.clone();
            black_box(fresh.update(&model, 0, &obs, &settings, &mut rng).accepted)
        })
    });
    group.finish();
}

/// This thread's CPU time so far (Linux: `/proc/thread-self/schedstat`; zero elsewhere).
fn thread_cpu() -> Duration {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").unwrap_or_default();
    let ns = text.split_whitespace().next().and_then(|n| n.parse().ok());
    Duration::from_nanos(ns.unwrap_or(0))
}

fn plan_after_update(c: &mut Criterion) {
    let model = small_otd_model();
    let config = PomcpConfig::with_simulations(SIMS, 300.0);
    let clock = MonotonicClock::start();
    let mut group = c.benchmark_group("plan_after_update");
    group.throughput(Throughput::Elements(SIMS));
    group
        .measurement_time(Duration::from_secs(6))
        .sample_size(10);
    // Get-Tool(0) from the start, observed in the tool room with tool 0: every accepted
    // particle gets its own networks.
    let obs = FeatureVec::from_slice(&[0, 1, 0, 0, 0]);
    for particles in [64, 1024] {
        let mut rng = Pcg64Mcg::seed_from_u64(2);
        let mut belief = Belief::from_prior(&model, particles, &mut rng);
        let settings = BeliefSettings {
            particles,
            ..BeliefSettings::default()
        };
        belief.update(&model, 0, &obs, &settings, &mut rng);
        let sets = BeliefSets::of(&belief);
        for trees in [1, 2] {
            let mut forest = Forest::new(TreeSplit::trees(trees));
            let mut step = 0;
            let mut search = || {
                step += 1;
                let ctx = StepContext {
                    run_seed: 0,
                    episode: 0,
                    step,
                    steps_left: 19,
                };
                black_box(plan_on(&mut forest, &model, &sets, &ctx, &config, &clock).0);
            };
            if trees == 1 {
                // One thread: its CPU time, which the other load of a shared machine barely moves.
                let name = format!("otd_p{particles}_1_tree_1024_sims_thread_cpu");
                group.bench_function(name, |b| {
                    b.iter_custom(|iters| {
                        let started = thread_cpu();
                        (0..iters).for_each(|_| search());
                        thread_cpu().saturating_sub(started)
                    })
                });
            } else {
                let name = format!("otd_p{particles}_{trees}_trees_1024_sims_wall");
                group.bench_function(name, |b| b.iter(&mut search));
            }
        }
    }
    group.finish();
}

criterion_group!(benches, true_model, bayes_adaptive_model, plan_after_update);
criterion_main!(benches);
