//! POMCP benchmarks: one 1024-simulation search from the initial state on the true OTD and STD
//! simulators, and on the factored Bayes-adaptive OTD model with a small trained prior.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use robrl_actors::clock::MonotonicClock;
use robrl_actors::learner::prior::{PriorTraining, train_ensemble};
use robrl_actors::learner::{BaModel, Belief, BeliefSettings, NetSpec, Variant};
use robrl_actors::planner::{Pomcp, PomcpConfig};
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

fn bayes_adaptive_model(c: &mut Criterion) {
    let otd = Otd::with_order([0, 1, 2]);
    let training = PriorTraining {
        samples: 500,
        epochs: 200,
        ..PriorTraining::default()
    };
    let prior =
        train_ensemble(&otd, Variant::Factored, &training, vec![], 2, &|| {}).expect("trains");
    let model = BaModel::new(
        otd.clone(),
        NetSpec::new(&otd, Variant::Factored),
        prior.particles(),
    );
    let mut rng = Pcg64Mcg::seed_from_u64(2);
    let belief = Belief::from_prior(&model, 1024, &mut rng);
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
                tree.search(&model, |r| belief.sample(r), 20, &config, &clock, &mut rng)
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

criterion_group!(benches, true_model, bayes_adaptive_model);
criterion_main!(benches);
