use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

use super::kernels;
use super::*;

fn rng(seed: u64) -> Pcg64Mcg {
    Pcg64Mcg::seed_from_u64(seed)
}

fn small_shape(dropout: f32) -> MlpShape {
    MlpShape {
        input: 5,
        hidden: 8,
        heads: vec![2, 3],
        dropout,
    }
}

/// Random batch of `n` samples for `shape` (inputs in [-1, 1), some exact zeros).
fn random_batch(shape: &MlpShape, n: usize, seed: u64) -> (Vec<f32>, Vec<u8>) {
    let mut r = rng(seed);
    let xs = (0..n * shape.input)
        .map(|_| {
            if r.random::<f32>() < 0.2 {
                0.0
            } else {
                r.random_range(-1.0..1.0)
            }
        })
        .collect();
    let ts = (0..n)
        .flat_map(|_| {
            shape
                .heads
                .iter()
                .map(|&k| r.random_range(0..k) as u8)
                .collect::<Vec<_>>()
        })
        .collect();
    (xs, ts)
}

/// Synthetic "transition" data: raw features room (0..4), basket (0..2), stage (0..3) plus a
/// one-hot action (4); heads: next room (4 classes), next stage (3 classes). 96 samples.
fn synthetic() -> (Vec<f32>, Vec<u8>) {
    let (mut xs, mut ts) = (Vec::new(), Vec::new());
    for room in 0..4u8 {
        for basket in 0..2u8 {
            for stage in 0..3u8 {
                for action in 0..4u8 {
                    xs.extend([f32::from(room), f32::from(basket), f32::from(stage)]);
                    xs.extend((0..4).map(|a| if a == action { 1.0 } else { 0.0 }));
                    let next_room = if action == 3 {
                        room
                    } else {
                        (room + action + basket) % 4
                    };
                    let next_stage = if action == 3 && room == stage {
                        (stage + 1) % 3
                    } else {
                        stage
                    };
                    ts.extend([next_room, next_stage]);
                }
            }
        }
    }
    (xs, ts)
}

fn synthetic_shape() -> MlpShape {
    MlpShape::new(7, vec![4, 3])
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

fn max_abs(a: &[f32]) -> f32 {
    a.iter().map(|x| x.abs()).fold(0.0, f32::max)
}

#[test]
fn layout_and_num_params() {
    let s = small_shape(0.0);
    let (i, h, o) = (5, 8, 5);
    assert_eq!(s.num_params(), h * (i + 2 * h + o + 3) + o);
    let [l1, l2, l3, l4] = s.layout().layers;
    assert_eq!(
        (l1.weight, l1.bias, l1.fan_in, l1.fan_out),
        (0, h * i, i, h)
    );
    assert_eq!((l2.weight, l2.bias), (h * i + h, h * i + h + h * h));
    assert_eq!(
        (l3.weight, l3.bias),
        (h * i + 2 * h + h * h, h * i + 2 * h + 2 * h * h)
    );
    assert_eq!(l4.weight, h * i + 3 * h + 2 * h * h);
    assert_eq!(l4.bias, l4.weight + o * h);
    assert_eq!(l4.end(), s.num_params());
    for w in [l1, l2, l3, l4].windows(2) {
        assert_eq!(w[0].end(), w[1].weight);
    }
    let d = MlpShape::new(12, vec![4, 6]);
    assert_eq!(d.num_params(), 128 * (12 + 256 + 10 + 3) + 10);
}

#[test]
fn invalid_shapes_are_rejected() {
    let ok = small_shape(0.1);
    let cases = [
        MlpShape {
            input: 0,
            ..ok.clone()
        },
        MlpShape {
            hidden: 0,
            ..ok.clone()
        },
        MlpShape {
            heads: vec![],
            ..ok.clone()
        },
        MlpShape {
            heads: vec![2, 0],
            ..ok.clone()
        },
        MlpShape {
            heads: vec![257],
            ..ok.clone()
        },
        MlpShape {
            dropout: 1.0,
            ..ok.clone()
        },
        MlpShape {
            dropout: -0.1,
            ..ok.clone()
        },
        MlpShape {
            dropout: f32::NAN,
            ..ok.clone()
        },
        MlpShape {
            hidden: usize::MAX / 2,
            ..ok.clone()
        },
        MlpShape {
            heads: vec![256, usize::MAX],
            ..ok.clone()
        },
    ];
    for s in cases {
        assert!(
            matches!(s.validate(), Err(MlpError::InvalidShape(_))),
            "{s:?}"
        );
        assert!(Mlp::new(s.clone(), &mut rng(0)).is_err());
        let _ = s.num_params(); // never panics
    }
    assert!(
        MlpShape {
            heads: vec![256],
            ..ok.clone()
        }
        .validate()
        .is_ok()
    );
    let n = ok.num_params();
    assert!(matches!(
        MlpRef::new(&ok, &vec![0.0; n - 1]),
        Err(MlpError::ParamCount { expected, actual }) if expected == n && actual == n - 1
    ));
    assert!(MlpRef::new(&ok, &vec![0.0; n]).is_ok());
    assert!(Mlp::from_parts(ok.clone(), vec![0.0; n + 1]).is_err());
}

#[test]
fn init_is_uniform_within_fan_in_bounds() {
    let shape = MlpShape::new(12, vec![4, 6]);
    let net = Mlp::new(shape.clone(), &mut rng(3)).unwrap();
    for l in shape.layout().layers {
        let bound = 1.0 / (l.fan_in as f32).sqrt();
        let block = &net.params()[l.weight..l.end()];
        assert!(block.iter().all(|p| p.abs() <= bound));
        // Roughly uniform: mean ~ 0, max close to the bound.
        let mean = block.iter().sum::<f32>() / block.len() as f32;
        assert!(mean.abs() < 0.1 * bound, "mean {mean} bound {bound}");
        assert!(max_abs(block) > 0.9 * bound);
    }
}

#[test]
fn fast_tanh_is_accurate() {
    let mut worst = 0.0f64;
    let mut x = -12.0f32;
    while x < 12.0 {
        let t = kernels::tanh(x);
        assert!(t.abs() <= 1.0);
        assert_eq!(t, -kernels::tanh(-x));
        worst = worst.max((f64::from(t) - f64::from(x).tanh()).abs());
        x += 1.3e-4;
    }
    assert!(worst < 1e-6, "max abs error {worst}");
    for x in [0.0f32, 1e-30, 3e-4, 5e-4, 1e-3, 0.1] {
        let (t, e) = (f64::from(kernels::tanh(x)), f64::from(x).tanh());
        assert!((t - e).abs() <= 1e-6 * e.abs(), "x {x}: {t} vs {e}");
    }
    assert!((kernels::tanh(f32::INFINITY) - 1.0).abs() < 1e-6);
    assert!((kernels::tanh(f32::NEG_INFINITY) + 1.0).abs() < 1e-6);
    assert!(kernels::tanh(f32::NAN).is_nan());
}

#[test]
fn dropout_mask_rate_and_rng_use() {
    let mut r = rng(5);
    let mut keep = vec![0.0; 129];
    let mut dropped = 0usize;
    for _ in 0..200 {
        kernels::draw_keep(&mut keep, 0.1, &mut r);
        for &k in &keep {
            assert!(k == 0.0 || k == 1.0 / 0.9);
        }
        dropped += keep.iter().filter(|&&k| k == 0.0).count();
    }
    let rate = dropped as f64 / (200.0 * 129.0);
    assert!((rate - 0.1).abs() < 0.01, "drop rate {rate}");
    // 129 units -> 65 u64 draws per mask.
    let (mut a, mut b) = (rng(9), rng(9));
    kernels::draw_keep(&mut keep, 0.1, &mut a);
    for _ in 0..65 {
        rand::RngCore::next_u64(&mut b);
    }
    assert_eq!(a.random::<u64>(), b.random::<u64>());
    // p == 0 draws nothing.
    let (mut a, mut b) = (rng(9), rng(9));
    kernels::draw_keep(&mut keep, 0.0, &mut a);
    assert!(keep.iter().all(|&k| k == 1.0));
    assert_eq!(a.random::<u64>(), b.random::<u64>());
}

/// Central differences of the batch loss (same RNG seed for every evaluation, hence the same
/// dropout masks) against the analytic batch gradient, plus the single-sample gradients.
fn check_gradient(dropout: f32) {
    let shape = small_shape(dropout);
    let mut net = Mlp::new(shape.clone(), &mut rng(11)).unwrap();
    // Larger weights than the init, so that the tanh units are not all linear.
    for p in net.params_mut() {
        *p *= 2.0;
    }
    let n = 7;
    let (xs, ts) = random_batch(&shape, n, 12);
    let mut b = BatchScratch::new();
    let mask_seed = 13;
    let (loss, grad) = net.loss_and_grad(&xs, &ts, &mut rng(mask_seed), &mut b);
    assert!(loss.is_finite() && loss > 0.0);

    let mut worst = 0.0f64;
    for (i, &an) in grad.iter().enumerate() {
        let p0 = net.params()[i];
        let eps = 1e-2f32;
        net.params_mut()[i] = p0 + eps;
        let lp = net.loss_and_grad(&xs, &ts, &mut rng(mask_seed), &mut b).0;
        net.params_mut()[i] = p0 - eps;
        let lm = net.loss_and_grad(&xs, &ts, &mut rng(mask_seed), &mut b).0;
        net.params_mut()[i] = p0;
        let h = f64::from(p0 + eps) - f64::from(p0 - eps);
        let fd = (f64::from(lp) - f64::from(lm)) / h;
        let an = f64::from(an);
        let rel = (an - fd).abs() / an.abs().max(fd.abs()).max(1e-2);
        worst = worst.max(rel);
    }
    eprintln!("dropout {dropout}: max relative gradient error {worst:.2e}");
    assert!(
        worst < 1e-2,
        "dropout {dropout}: max relative gradient error {worst}"
    );

    // Single-sample gradients with the same RNG stream draw the same masks.
    let mut acc = vec![0.0; net.params().len()];
    let mut s = Scratch::default();
    let mut r = rng(mask_seed);
    let mut single_loss = 0.0;
    for (x, t) in xs
        .chunks_exact(shape.input)
        .zip(ts.chunks_exact(shape.heads.len()))
    {
        single_loss += net
            .as_ref()
            .accumulate_grad(x, t, 1.0 / n as f32, &mut r, &mut s, &mut acc);
    }
    assert!((single_loss / n as f32 - loss).abs() < 1e-5);
    let diff = max_abs_diff(&acc, &grad);
    assert!(
        diff < 1e-5 * max_abs(&grad).max(1.0),
        "single vs batch grad diff {diff}"
    );
}

#[test]
fn gradient_matches_finite_differences_without_dropout() {
    check_gradient(0.0);
}

#[test]
fn gradient_matches_finite_differences_with_fixed_mask() {
    check_gradient(0.3);
}

#[test]
fn single_and_batch_gradients_agree_on_default_shape() {
    let shape = MlpShape::new(12, vec![4, 6]);
    let net = Mlp::new(shape.clone(), &mut rng(21)).unwrap();
    let n = 40;
    let (xs, ts) = random_batch(&shape, n, 22);
    let (loss, grad) = net.loss_and_grad(&xs, &ts, &mut rng(23), &mut BatchScratch::new());
    let mut acc = vec![0.0; shape.num_params()];
    let (mut s, mut r, mut single_loss) = (Scratch::new(&shape), rng(23), 0.0);
    for (x, t) in xs.chunks_exact(12).zip(ts.chunks_exact(2)) {
        single_loss += net
            .as_ref()
            .accumulate_grad(x, t, 1.0 / n as f32, &mut r, &mut s, &mut acc);
    }
    assert!((single_loss / n as f32 - loss).abs() < 1e-5);
    let diff = max_abs_diff(&acc, &grad);
    assert!(
        diff < 1e-5 * max_abs(&grad),
        "diff {diff} vs max {}",
        max_abs(&grad)
    );
}

/// Tiny and mixed dimensions exercise both of nalgebra's gemm paths (matrixmultiply above 5 in
/// every dimension, a gemv loop otherwise).
#[test]
fn batch_matches_single_for_small_and_odd_dimensions() {
    for (input, hidden, heads, n) in [
        (1, 1, vec![1], 1),
        (2, 3, vec![2], 3),
        (5, 6, vec![2, 3], 5),
        (6, 5, vec![7], 6),
        (3, 9, vec![1, 1, 4], 9),
        (13, 7, vec![3, 3], 2),
    ] {
        let shape = MlpShape {
            input,
            hidden,
            heads,
            dropout: 0.25,
        };
        let net = Mlp::new(shape.clone(), &mut rng(90)).unwrap();
        let (xs, ts) = random_batch(&shape, n, 91);
        let (loss, grad) = net.loss_and_grad(&xs, &ts, &mut rng(92), &mut BatchScratch::new());
        let mut acc = vec![0.0; shape.num_params()];
        let (mut s, mut r, mut single_loss) = (Scratch::default(), rng(92), 0.0);
        for (x, t) in xs
            .chunks_exact(input)
            .zip(ts.chunks_exact(shape.heads.len()))
        {
            single_loss +=
                net.as_ref()
                    .accumulate_grad(x, t, 1.0 / n as f32, &mut r, &mut s, &mut acc);
        }
        assert!((single_loss / n as f32 - loss).abs() < 1e-5, "{shape:?}");
        assert!(
            max_abs_diff(&acc, &grad) < 1e-5 * max_abs(&grad).max(1.0),
            "{shape:?}"
        );
    }
}

#[test]
fn sgd_step_and_epoch_apply_minus_lr_times_gradient() {
    let shape = MlpShape::new(12, vec![4, 6]);
    let net = Mlp::new(shape.clone(), &mut rng(31)).unwrap();
    let (xs, ts) = random_batch(&shape, 30, 32);
    let lr = 0.1;

    let mut grad = vec![0.0; shape.num_params()];
    let mut s = Scratch::default();
    let l0 =
        net.as_ref()
            .accumulate_grad(&xs[..12], &ts[..2], 1.0, &mut rng(33), &mut s, &mut grad);
    let mut stepped = net.clone();
    let l1 = stepped.sgd_step(&xs[..12], &ts[..2], lr, &mut rng(33), &mut s);
    assert_eq!(l0, l1);
    let expected: Vec<f32> = net
        .params()
        .iter()
        .zip(&grad)
        .map(|(p, g)| p - lr * g)
        .collect();
    assert!(max_abs_diff(stepped.params(), &expected) < 1e-6);
    assert_eq!(l1, -net.log_prob(&xs[..12], &ts[..2], &mut rng(33), &mut s));

    let mut b = BatchScratch::new();
    let (loss, grad) = net.loss_and_grad(&xs, &ts, &mut rng(34), &mut b);
    let mut trained = net.clone();
    let l2 = trained.train_full_batch_epoch(&xs, &ts, lr, &mut rng(34), &mut b);
    assert_eq!(loss, l2);
    let expected: Vec<f32> = net
        .params()
        .iter()
        .zip(&grad)
        .map(|(p, g)| p - lr * g)
        .collect();
    assert!(max_abs_diff(trained.params(), &expected) < 1e-6);

    // In place on a borrowed slice gives the same result.
    let mut params = net.params().to_vec();
    let mut m = MlpMut::new(&shape, &mut params).unwrap();
    m.train_full_batch_epoch(&xs, &ts, lr, &mut rng(34), &mut b);
    assert_eq!(params, trained.params());
    // Empty batch: no change.
    assert_eq!(
        trained
            .clone()
            .train_full_batch_epoch(&[], &[], lr, &mut rng(1), &mut b),
        0.0
    );
}

#[test]
fn training_drives_loss_down() {
    let (xs, ts) = synthetic();
    let shape = synthetic_shape();
    let mut r = rng(1);
    let mut net = Mlp::new(shape.clone(), &mut r).unwrap();
    let mut b = BatchScratch::with_capacity(&shape, 96);
    let first = net.train_full_batch_epoch(&xs, &ts, 0.1, &mut r, &mut b);
    let chance = (4.0f32).ln() + (3.0f32).ln();
    assert!(
        (first - chance).abs() < 0.3,
        "initial loss {first}, chance {chance}"
    );
    for _ in 0..1500 {
        net.train_full_batch_epoch(&xs, &ts, 0.1, &mut r, &mut b);
    }
    // Mean loss over fresh masks (dropout stays on).
    let mut s = Scratch::new(&shape);
    let mut loss = 0.0;
    let mut correct = 0;
    let reps = 10;
    let mut out = [0u8; 2];
    for _ in 0..reps {
        for (x, t) in xs.chunks_exact(7).zip(ts.chunks_exact(2)) {
            loss -= net.log_prob(x, t, &mut r, &mut s);
            net.sample(x, &mut r, &mut s, &mut out);
            correct += usize::from(out == t);
        }
    }
    let mean = loss / (reps * 96) as f32;
    let acc = correct as f32 / (reps * 96) as f32;
    assert!(mean < 0.1, "mean loss after training {mean}");
    assert!(acc > 0.95, "sampled accuracy {acc}");
}

#[test]
fn online_sgd_steps_reduce_loss_on_a_sample() {
    let shape = synthetic_shape();
    let (xs, ts) = synthetic();
    let mut r = rng(2);
    let mut net = Mlp::new(shape.clone(), &mut r).unwrap();
    let mut s = Scratch::default();
    let (x, t) = (&xs[7 * 17..7 * 18], &ts[2 * 17..2 * 18]);
    let before = -net.log_prob(x, t, &mut rng(50), &mut s);
    for _ in 0..100 {
        net.sgd_step(x, t, 0.05, &mut r, &mut s);
    }
    let after = -net.log_prob(x, t, &mut rng(50), &mut s);
    assert!(after < 0.2 * before, "{before} -> {after}");
}

#[test]
fn same_seed_gives_bitwise_identical_results() {
    let run = |seed: u64| {
        let shape = synthetic_shape();
        let (xs, ts) = synthetic();
        let mut r = rng(seed);
        let mut net = Mlp::new(shape.clone(), &mut r).unwrap();
        let mut b = BatchScratch::new();
        for _ in 0..30 {
            net.train_full_batch_epoch(&xs, &ts, 0.1, &mut r, &mut b);
        }
        let mut s = Scratch::default();
        for (x, t) in xs.chunks_exact(7).zip(ts.chunks_exact(2)).take(20) {
            net.sgd_step(x, t, 0.01, &mut r, &mut s);
        }
        let mut samples = Vec::new();
        let mut out = [0u8; 2];
        for x in xs.chunks_exact(7) {
            net.sample(x, &mut r, &mut s, &mut out);
            samples.extend(out);
        }
        let bits: Vec<u32> = net.params().iter().map(|p| p.to_bits()).collect();
        (bits, samples, r.random::<u64>())
    };
    let a = run(7);
    assert_eq!(a, run(7));
    let c = run(8);
    assert_ne!(a.0, c.0);
}

#[test]
fn forward_is_independent_of_scratch_history() {
    let shape = MlpShape::new(12, vec![4, 6]);
    let net = Mlp::new(shape.clone(), &mut rng(40)).unwrap();
    let other = Mlp::new(small_shape(0.1), &mut rng(41)).unwrap();
    let x: Vec<f32> = (0..12).map(|i| i as f32 / 12.0).collect();
    let fresh = net
        .forward(&x, &mut rng(42), &mut Scratch::new(&shape))
        .to_vec();
    let mut s = Scratch::default();
    other.forward(&[0.5; 5], &mut rng(43), &mut s);
    assert_eq!(net.forward(&x, &mut rng(42), &mut s), &fresh[..]);
    assert_eq!(s.logits(), &fresh[..]);
    // Borrowed parameters (e.g. in an arena) give the same logits.
    let arena: Vec<f32> = net.params().to_vec();
    let view = MlpRef::new(&shape, &arena).unwrap();
    assert_eq!(view.forward(&x, &mut rng(42), &mut s), &fresh[..]);
    // A fresh mask per pass: different RNG states give different logits.
    assert_ne!(net.forward(&x, &mut rng(44), &mut s), &fresh[..]);
}

#[test]
fn sample_frequencies_match_softmax() {
    let shape = synthetic_shape();
    let (xs, ts) = synthetic();
    let mut r = rng(60);
    let mut net = Mlp::new(shape.clone(), &mut r).unwrap();
    let mut b = BatchScratch::new();
    for _ in 0..300 {
        net.train_full_batch_epoch(&xs, &ts, 0.1, &mut r, &mut b);
    }
    let mut s = Scratch::new(&shape);
    let n = 20_000;
    for x in [&xs[..7], &xs[7 * 50..7 * 51]] {
        let mut counts = [0usize; 7];
        let mut probs = [0.0f64; 7];
        let mut out = [0u8; 2];
        for _ in 0..n {
            // The clone draws the same mask as the sampling pass.
            let logits = net.forward(x, &mut r.clone(), &mut s).to_vec();
            for (lo, k) in [(0, 4), (4, 3)] {
                let blk = &logits[lo..lo + k];
                let m = blk.iter().fold(f32::NEG_INFINITY, |a, &v| a.max(v));
                let z: f64 = blk.iter().map(|&v| f64::from(v - m).exp()).sum();
                for (j, &v) in blk.iter().enumerate() {
                    probs[lo + j] += f64::from(v - m).exp() / z;
                }
            }
            net.sample(x, &mut r, &mut s, &mut out);
            counts[usize::from(out[0])] += 1;
            counts[4 + usize::from(out[1])] += 1;
        }
        let mut spread = 0.0f64;
        for j in 0..7 {
            let (f, p) = (counts[j] as f64 / n as f64, probs[j] / n as f64);
            assert!(
                (f - p).abs() < 0.015,
                "class {j}: frequency {f} vs probability {p}"
            );
            spread = spread.max(p.min(1.0 - p));
        }
        assert!(spread > 0.05, "probabilities too peaked to test anything");
    }
}

#[test]
fn log_probs_of_all_outcomes_sum_to_one() {
    let shape = small_shape(0.1);
    let net = Mlp::new(shape, &mut rng(70)).unwrap();
    let x = [0.3, -0.2, 0.0, 1.0, 0.5];
    let mut s = Scratch::default();
    let mut total = 0.0f64;
    for a in 0..2u8 {
        for c in 0..3u8 {
            total += f64::from(net.log_prob(&x, &[a, c], &mut rng(71), &mut s)).exp();
        }
    }
    assert!((total - 1.0).abs() < 1e-5, "{total}");
}

#[test]
fn sgd_step_into_is_bitwise_the_clone_then_step() {
    for (seed, dropout) in [(41, 0.0), (42, 0.1), (43, 0.5)] {
        let shape = MlpShape {
            dropout,
            ..MlpShape::new(13, vec![4, 7, 1])
        };
        let net = Mlp::new(shape.clone(), &mut rng(seed)).unwrap();
        let (xs, ts) = random_batch(&shape, 6, seed + 100);
        let mut s = Scratch::default();
        let mut stepped = net.clone();
        let mut dst = vec![f32::NAN; shape.num_params()];
        for (x, t) in xs
            .chunks_exact(shape.input)
            .zip(ts.chunks_exact(shape.heads.len()))
        {
            let (mut r1, mut r2) = (rng(seed + 7), rng(seed + 7));
            let before = stepped.clone();
            let l1 = stepped.sgd_step(x, t, 0.05, &mut r1, &mut s);
            dst.fill(f32::NAN);
            let l2 = before
                .as_ref()
                .sgd_step_into(x, t, 0.05, &mut r2, &mut s, &mut dst);
            assert_eq!(l1.to_bits(), l2.to_bits());
            let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&dst), bits(stepped.params()), "dropout {dropout}");
            assert_eq!(r1.random::<u64>(), r2.random::<u64>(), "same RNG use");
            assert_ne!(
                bits(&dst),
                bits(before.params()),
                "the step changed something"
            );
        }
    }
}

#[test]
fn of_valid_borrows_like_new_and_refuses_a_wrong_length() {
    let shape = small_shape(0.1);
    let net = Mlp::new(shape.clone(), &mut rng(5)).unwrap();
    let checked = MlpRef::new(&shape, net.params()).unwrap();
    let trusted = MlpRef::of_valid(&shape, net.params());
    let (mut a, mut b) = (Scratch::default(), Scratch::default());
    let x = [0.5, -1.0, 0.0, 2.0, 1.0];
    assert_eq!(
        checked.forward(&x, &mut rng(6), &mut a),
        trusted.forward(&x, &mut rng(6), &mut b)
    );
    let short = &net.params()[1..];
    assert!(std::panic::catch_unwind(|| MlpRef::of_valid(&shape, short)).is_err());
}
