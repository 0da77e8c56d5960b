//! Dropout MLP benchmarks for the default 128-wide network (input 12, heads summing to 10):
//! per kernel path this CPU has (`scalar`, `avx2`, `avx512`), single-sample forward on warm
//! weights (one network) and on cold ones (cycling through 64 networks, 9 MiB: more than L2),
//! sampling and one SGD step; then one full-batch epoch on 1000 samples.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use robrl_actors::learner::mlp::{BatchScratch, Kernel, Mlp, MlpShape, Scratch};

const INPUT: usize = 12;
/// Networks cycled through by the cold-weights forward.
const COLD_NETS: usize = 64;

fn shape() -> MlpShape {
    MlpShape::new(INPUT, vec![4, 3, 3])
}

/// A few raw features followed by a one-hot action, like the learner's inputs.
fn input(rng: &mut Pcg64Mcg) -> Vec<f32> {
    let mut x: Vec<f32> = (0..4).map(|_| rng.random_range(0..4) as f32).collect();
    let a = rng.random_range(0..INPUT - 4);
    x.extend((0..INPUT - 4).map(|i| if i == a { 1.0 } else { 0.0 }));
    x
}

fn targets(rng: &mut Pcg64Mcg, heads: &[usize]) -> Vec<u8> {
    heads
        .iter()
        .map(|&k| rng.random_range(0..k) as u8)
        .collect()
}

fn benches(c: &mut Criterion) {
    let shape = shape();
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    let mut net = Mlp::new(shape.clone(), &mut rng).unwrap();
    let x = input(&mut rng);
    let t = targets(&mut rng, &shape.heads);
    let mut out = vec![0u8; shape.heads.len()];

    let mut g = c.benchmark_group("mlp");
    g.measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1))
        .sample_size(20);

    let cold: Vec<Mlp> = (0..COLD_NETS)
        .map(|_| Mlp::new(shape.clone(), &mut rng).unwrap())
        .collect();
    for kernel in Kernel::available() {
        let path = kernel.path();
        let mut scratch = Scratch::with_kernel(kernel);
        g.bench_function(format!("forward_single/{path}"), |b| {
            b.iter(|| black_box(net.forward(black_box(&x), &mut rng, &mut scratch)[0]))
        });
        let mut next = 0;
        g.bench_function(format!("forward_single_cold/{path}"), |b| {
            b.iter(|| {
                next = (next + 1) % COLD_NETS;
                black_box(cold[next].forward(black_box(&x), &mut rng, &mut scratch)[0])
            })
        });
        g.bench_function(format!("sample_single/{path}"), |b| {
            b.iter(|| {
                net.sample(black_box(&x), &mut rng, &mut scratch, &mut out);
                black_box(out[0])
            })
        });
        g.bench_function(format!("sgd_step_single/{path}"), |b| {
            b.iter(|| black_box(net.sgd_step(black_box(&x), &t, 1e-3, &mut rng, &mut scratch)))
        });
    }

    let n = 1000;
    let mut data_rng = Pcg64Mcg::seed_from_u64(2);
    let xs: Vec<f32> = (0..n).flat_map(|_| input(&mut data_rng)).collect();
    let ts: Vec<u8> = (0..n)
        .flat_map(|_| targets(&mut data_rng, &shape.heads))
        .collect();
    let mut batch = BatchScratch::with_capacity(&shape, n);
    g.bench_function("full_batch_epoch_1000", |b| {
        b.iter(|| black_box(net.train_full_batch_epoch(&xs, &ts, 0.1, &mut rng, &mut batch)))
    });
    g.finish();
}

criterion_group!(mlp, benches);
criterion_main!(mlp);
