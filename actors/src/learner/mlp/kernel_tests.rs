//! Every kernel path this CPU has gives bitwise the scalar path's results: on raw layers
//! (random shapes, widths that are not multiples of 8 or 16, zero and non-finite inputs, huge
//! magnitudes), on the backward kernels (dots, axpy) and on whole networks (forward, sampling,
//! log-probabilities, SGD steps in place and into another buffer, gradients, RNG use).

use rand::{Rng, RngCore, SeedableRng};
use rand_pcg::Pcg64Mcg;

use super::*;

fn rng(seed: u64) -> Pcg64Mcg {
    Pcg64Mcg::seed_from_u64(seed)
}

/// Values that stress the kernels: mostly ordinary, with zeros (both signs), non-finite values,
/// subnormals and huge magnitudes mixed in at `rate`.
fn nasty(r: &mut Pcg64Mcg, rate: f32) -> f32 {
    if r.random::<f32>() >= rate {
        return r.random_range(-2.0..2.0);
    }
    match r.random_range(0..9) {
        0 => 0.0,
        1 => -0.0,
        2 => f32::NAN,
        3 => f32::INFINITY,
        4 => f32::NEG_INFINITY,
        5 => 1e-40,
        6 => r.random_range(-1.0..1.0) * 3e38,
        7 => r.random_range(-1e-3..1e-3),
        _ => r.random_range(-9.0..9.0),
    }
}

/// The bits of `v`, every NaN as the canonical quiet NaN. Which of two NaN operands an add or
/// multiply returns is fixed by the hardware's operand order, and the compiler may swap the
/// operands of these commutative operations in the scalar code; so sign and payload of a NaN
/// result are not part of the guarantee, only that it is a NaN.
fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|&x| canonical(x)).collect()
}

fn canonical(x: f32) -> u32 {
    if x.is_nan() {
        f32::NAN.to_bits()
    } else {
        x.to_bits()
    }
}

fn others() -> Vec<Kernel> {
    Kernel::available()
        .into_iter()
        .filter(|k| k.path() != KernelPath::Scalar)
        .collect()
}

/// Runs one layer on `kernel`.
fn layer(kernel: Kernel, bias: &[f32], w: &[f32], x: &[f32], tanh: bool) -> Vec<f32> {
    let mut y = vec![f32::NAN; bias.len()];
    kernel.affine(&mut y, bias, w, x, tanh);
    y
}

#[test]
fn scalar_and_fastest_paths_are_always_available() {
    let available = Kernel::available();
    assert_eq!(available[0], Kernel::scalar());
    assert!(available.contains(&Kernel::fastest()));
    for path in KernelPath::ALL {
        assert_eq!(Kernel::new(path).is_ok(), path.is_available());
    }
}

#[test]
fn kernel_settings_are_parsed_and_checked() {
    assert_eq!(Kernel::from_setting(None), Ok(Kernel::fastest()));
    assert_eq!(Kernel::from_setting(Some("scalar")), Ok(Kernel::scalar()));
    for path in KernelPath::ALL {
        assert_eq!(path.name().parse::<KernelPath>(), Ok(path));
        let expected = if path.is_available() {
            Kernel::new(path)
        } else {
            Err(KernelError::Unavailable(path))
        };
        assert_eq!(Kernel::from_setting(Some(path.name())), expected);
    }
    for bad in ["", "AVX2", "sse2", "avx512 "] {
        let error = Kernel::from_setting(Some(bad)).unwrap_err();
        assert_eq!(error, KernelError::UnknownPath(bad.to_owned()));
        let line = error.to_string();
        assert!(line.contains(KERNEL_ENV) && !line.contains('\n'), "{line}");
    }
}

#[test]
fn layers_are_bitwise_identical_on_every_path() {
    let mut r = rng(1);
    let mut shapes = vec![(128, 128), (10, 128), (128, 12), (1, 1), (0, 5), (5, 0)];
    shapes.extend((0..200).map(|_| (r.random_range(1..300), r.random_range(1..160))));
    for (case, &(rows, cols)) in shapes.iter().enumerate() {
        let rate = [0.0, 0.05, 0.3][case % 3];
        let zero_rate = [0.0, 0.5, 0.9][case / 3 % 3];
        let bias: Vec<f32> = (0..rows).map(|_| nasty(&mut r, rate)).collect();
        let w: Vec<f32> = (0..rows * cols).map(|_| nasty(&mut r, rate)).collect();
        let x: Vec<f32> = (0..cols)
            .map(|_| {
                if r.random::<f32>() < zero_rate {
                    0.0
                } else {
                    nasty(&mut r, rate)
                }
            })
            .collect();
        for tanh in [false, true] {
            let want = bits(&layer(Kernel::scalar(), &bias, &w, &x, tanh));
            for kernel in others() {
                let got = bits(&layer(kernel, &bias, &w, &x, tanh));
                assert_eq!(got, want, "{kernel:?}, {rows}x{cols}, tanh {tanh}");
            }
        }
    }
}

#[test]
fn backward_kernels_are_bitwise_identical_on_every_path() {
    let mut r = rng(3);
    let mut shapes = vec![
        (128, 128),
        (10, 128),
        (128, 10),
        (1, 1),
        (0, 3),
        (3, 0),
        (8, 8),
    ];
    shapes.extend((0..200).map(|_| (r.random_range(1..300), r.random_range(1..40))));
    for (case, &(rows, cols)) in shapes.iter().enumerate() {
        let rate = [0.0, 0.05, 0.3][case % 3];
        let w: Vec<f32> = (0..rows * cols).map(|_| nasty(&mut r, rate)).collect();
        let v: Vec<f32> = (0..rows).map(|_| nasty(&mut r, rate)).collect();
        let s: Vec<f32> = (0..rows).map(|_| nasty(&mut r, rate)).collect();
        let a = nasty(&mut r, rate);
        let run = |kernel: Kernel| {
            let mut dots = vec![f32::NAN; cols];
            kernel.dot_columns(&mut dots, &w, &v);
            let mut y = s.clone();
            kernel.axpy(&mut y, a, &v);
            let mut into = vec![f32::NAN; rows];
            kernel.axpy_into(&mut into, &s, a, &v);
            let input = &w[..cols.min(w.len())];
            let mut updated = vec![1.5; rows * input.len()];
            let first = rows.min(updated.len());
            updated[..first].fill(-0.0);
            let mut updated_into = vec![f32::NAN; updated.len()];
            kernel.rank1_into(&mut updated_into, &updated, a, input, &v);
            kernel.rank1(&mut updated, a, input, &v);
            let rank1 = (bits(&updated), bits(&updated_into));
            (bits(&dots), bits(&y), bits(&into), rank1)
        };
        let want = run(Kernel::scalar());
        assert_eq!(want.3.0, want.3.1, "rank1_into is a copy, then rank1");
        let direct: Vec<u32> = (0..cols)
            .map(|c| canonical(kernels::dot(&w[c * rows..(c + 1) * rows], &v)))
            .collect();
        assert_eq!(want.0, direct, "{rows}x{cols}");
        for kernel in others() {
            assert_eq!(run(kernel), want, "{kernel:?}, {rows}x{cols}");
        }
    }
}

#[test]
fn dropout_factors_are_draw_keep_on_every_path() {
    let mut r = rng(4);
    for p in [1e-9, 0.1, 0.5, 0.9, 1.0 - f32::EPSILON / 2.0, 1.0] {
        for n in (1..40).chain([128, 129, 200]) {
            let a: Vec<f32> = (0..n).map(|_| nasty(&mut r, 0.3)).collect();
            let seed = r.next_u64();
            let mut want_keep = vec![f32::NAN; n];
            let mut want_rng = rng(seed);
            kernels::draw_keep(&mut want_keep, p, &mut want_rng);
            let want_d: Vec<f32> = a.iter().zip(&want_keep).map(|(a, k)| a * k).collect();
            for kernel in Kernel::available() {
                let mut got_rng = rng(seed);
                let mut draws = vec![0u32; n];
                kernels::draw_units(&mut draws, &mut got_rng);
                let (mut keep, mut d) = (vec![f32::NAN; n], vec![f32::NAN; n]);
                let rule = kernels::DropoutRule::new(p);
                kernel.dropout(&mut keep, &mut d, &a, &draws, rule);
                assert_eq!(bits(&keep), bits(&want_keep), "{kernel:?}, p {p}, n {n}");
                assert_eq!(bits(&d), bits(&want_d), "{kernel:?}, p {p}, n {n}");
                assert_eq!(got_rng.next_u64(), want_rng.clone().next_u64());
            }
        }
    }
}

#[test]
fn tanh_is_bitwise_identical_on_every_path_for_special_values() {
    let mut special = vec![
        0.0,
        -0.0,
        f32::NAN,
        -f32::NAN,
        f32::from_bits(0x7fc0_1234),
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::MAX,
        f32::MIN,
        f32::MIN_POSITIVE,
        1e-45,
        -1e-45,
        kernels::TANH_CLAMP,
        -kernels::TANH_CLAMP,
        kernels::TANH_SMALL,
        -kernels::TANH_SMALL,
    ];
    for v in [kernels::TANH_CLAMP, kernels::TANH_SMALL, 1.0] {
        special.extend([v.next_up(), v.next_down(), -v.next_up(), -v.next_down()]);
    }
    let mut r = rng(2);
    special.extend((0..4096).map(|_| f32::from_bits(r.next_u32())));
    special.extend((0..4096).map(|_| r.random_range(-10.0..10.0)));
    // No columns: the layer is tanh(bias).
    let want = bits(&layer(Kernel::scalar(), &special, &[], &[], true));
    let direct: Vec<u32> = special
        .iter()
        .map(|&v| canonical(kernels::tanh(v)))
        .collect();
    assert_eq!(want, direct);
    for kernel in others() {
        assert_eq!(
            bits(&layer(kernel, &special, &[], &[], true)),
            want,
            "{kernel:?}"
        );
    }
}

/// Everything a network pass produces on one kernel, as bits.
#[derive(Debug, PartialEq)]
struct Outcome {
    logits: Vec<u32>,
    classes: Vec<u8>,
    log_prob: u32,
    losses: Vec<u32>,
    params: Vec<u32>,
    stepped_into: Vec<u32>,
    grad: Vec<u32>,
    rng_after: u64,
}

fn run_network(kernel: Kernel, shape: &MlpShape, seed: u64, huge: bool) -> Outcome {
    let mut r = rng(seed);
    let mut net = Mlp::new(shape.clone(), &mut r).unwrap();
    if huge {
        for p in net.params_mut().iter_mut().step_by(7) {
            *p *= 1e4;
        }
    }
    let xs: Vec<Vec<f32>> = (0..6)
        .map(|j| {
            (0..shape.input)
                .map(|i| match (i + j) % 4 {
                    0 => 0.0,
                    1 => r.random_range(-3.0..3.0),
                    2 => f32::from(u8::from(i == j)),
                    _ => r.random_range(0.0..4.0),
                })
                .collect()
        })
        .collect();
    let targets: Vec<u8> = shape.heads.iter().map(|&k| (k - 1) as u8).collect();
    let mut s = Scratch::with_kernel(kernel);
    let logits = bits(net.forward(&xs[0], &mut r, &mut s));
    let mut classes = vec![0u8; shape.heads.len()];
    net.sample(&xs[1], &mut r, &mut s, &mut classes);
    let log_prob = canonical(net.log_prob(&xs[2], &targets, &mut r, &mut s));
    let losses = xs
        .iter()
        .map(|x| canonical(net.sgd_step(x, &targets, 0.05, &mut r, &mut s)))
        .collect();
    let mut stepped_into = vec![f32::NAN; net.params().len()];
    net.as_ref()
        .sgd_step_into(&xs[4], &targets, 0.05, &mut r, &mut s, &mut stepped_into);
    let mut grad = vec![0.0; net.params().len()];
    net.as_ref()
        .accumulate_grad(&xs[3], &targets, 0.5, &mut r, &mut s, &mut grad);
    Outcome {
        logits,
        classes,
        log_prob,
        losses,
        params: bits(net.params()),
        stepped_into: bits(&stepped_into),
        grad: bits(&grad),
        rng_after: r.next_u64(),
    }
}

#[test]
fn networks_are_bitwise_identical_on_every_path() {
    let shapes = [
        MlpShape::new(12, vec![4, 3, 3]),
        MlpShape {
            input: 7,
            hidden: 13,
            heads: vec![2, 5],
            dropout: 0.3,
        },
        MlpShape {
            input: 33,
            hidden: 130,
            heads: vec![17, 1, 3],
            dropout: 0.0,
        },
        MlpShape {
            input: 1,
            hidden: 37,
            heads: vec![9],
            dropout: 0.5,
        },
        MlpShape {
            input: 20,
            hidden: 200,
            heads: vec![16, 16],
            dropout: 0.1,
        },
    ];
    for (i, shape) in shapes.iter().enumerate() {
        for huge in [false, true] {
            let seed = 10 + i as u64;
            let want = run_network(Kernel::scalar(), shape, seed, huge);
            for kernel in others() {
                let got = run_network(kernel, shape, seed, huge);
                assert_eq!(got, want, "{kernel:?}, {shape:?}, huge {huge}");
            }
        }
    }
}
