//! Full-batch forward / backward with matrix-matrix products (nalgebra gemm).
//!
//! Activations are `features x n` column-major matrices (one column per sample), which is
//! exactly the sample-major layout of the caller's `xs`.

use nalgebra::{DMatrixView, DMatrixViewMut, Dyn, MatrixView};
use rand::Rng;

use super::kernels::{cross_entropy_in_place, draw_keep, tanh_in_place};
use super::single::check_targets;
use super::{LayerLayout, MlpShape};

/// A dynamically sized view with arbitrary strides (used for in-place transposes).
type StridedView<'a> = MatrixView<'a, f32, Dyn, Dyn, Dyn, Dyn>;

/// Reusable buffers for batch passes. Grows to the largest batch seen and is then reused
/// without allocation; works with any shape.
#[derive(Clone, Debug, Default)]
pub struct BatchScratch {
    /// First hidden layer after tanh and dropout (`H x n`).
    d1: Vec<f32>,
    /// `keep * (1 - a1^2)`: the dropout-and-tanh derivative of layer 1 (`H x n`).
    f1: Vec<f32>,
    a2: Vec<f32>,
    a3: Vec<f32>,
    /// Logits, then the output deltas (`O x n`).
    z4: Vec<f32>,
    /// Deltas of layers 3, 2, 1 (`H x n`).
    g3: Vec<f32>,
    g2: Vec<f32>,
    g1: Vec<f32>,
    /// Bias-gradient accumulator.
    bsum: Vec<f32>,
    /// Transposed weights of one layer.
    wt: Vec<f32>,
}

impl BatchScratch {
    /// Empty buffers (they grow on first use).
    pub fn new() -> Self {
        Self::default()
    }

    /// Buffers pre-sized for batches of `n` samples of `shape`.
    pub fn with_capacity(shape: &MlpShape, n: usize) -> Self {
        let mut b = Self::default();
        b.prepare(shape.hidden, shape.output(), n);
        b
    }

    fn prepare(&mut self, h: usize, o: usize, n: usize) {
        for v in [
            &mut self.d1,
            &mut self.f1,
            &mut self.a2,
            &mut self.a3,
            &mut self.g3,
            &mut self.g2,
            &mut self.g1,
        ] {
            v.resize(h * n, 0.0);
        }
        self.z4.resize(o * n, 0.0);
        self.bsum.resize(h.max(o), 0.0);
    }
}

/// Checks the batch against the shape and returns the number of samples.
pub(super) fn check_batch(shape: &MlpShape, xs: &[f32], targets: &[u8]) -> usize {
    assert_eq!(
        xs.len() % shape.input,
        0,
        "xs.len() is not a multiple of shape.input"
    );
    let n = xs.len() / shape.input;
    let nh = shape.heads.len();
    assert_eq!(
        targets.len(),
        n * nh,
        "targets.len() != n * number of heads"
    );
    for t in targets.chunks_exact(nh) {
        check_targets(&shape.heads, t);
    }
    n
}

/// `out = b 1^T + W input` (`fan_out x n`).
fn affine(out: &mut [f32], params: &[f32], l: LayerLayout, input: &[f32], n: usize) {
    let bias = &params[l.bias_range()];
    for col in out.chunks_exact_mut(l.fan_out) {
        col.copy_from_slice(bias);
    }
    let w = DMatrixView::from_slice(&params[l.weight_range()], l.fan_out, l.fan_in);
    let x = DMatrixView::from_slice(input, l.fan_in, n);
    let mut y = DMatrixViewMut::from_slice(out, l.fan_out, n);
    y.gemm(1.0, &w, &x, 1.0);
}

/// `out = W^T g` (`fan_in x n`) for `W` of layer `l` and `g` (`fan_out x n`). `wt` receives a
/// contiguous copy of `W^T` (cheap: one layer's weights): nalgebra 0.35's small-dimension gemm
/// fallback mishandles a row-strided left operand, so no transposed *view* is used as `a`.
fn back(out: &mut [f32], params: &[f32], l: LayerLayout, g: &[f32], n: usize, wt: &mut Vec<f32>) {
    wt.resize(l.fan_in * l.fan_out, 0.0);
    let w = &params[l.weight_range()];
    for (i, col) in w.chunks_exact(l.fan_out).enumerate() {
        for (j, &v) in col.iter().enumerate() {
            wt[i + j * l.fan_in] = v;
        }
    }
    let wt = DMatrixView::from_slice(wt, l.fan_in, l.fan_out);
    let g = DMatrixView::from_slice(g, l.fan_out, n);
    let mut y = DMatrixViewMut::from_slice(out, l.fan_in, n);
    y.gemm(1.0, &wt, &g, 0.0);
}

/// Batch forward pass (per-sample masks, drawn in sample order), mean loss, and the deltas of
/// all layers (already divided by `n`). Returns the mean loss.
pub(super) fn forward_backward<R: Rng + ?Sized>(
    shape: &MlpShape,
    params: &[f32],
    xs: &[f32],
    targets: &[u8],
    n: usize,
    rng: &mut R,
    b: &mut BatchScratch,
) -> f32 {
    let (h, o) = (shape.hidden, shape.output());
    b.prepare(h, o, n);
    let [l1, l2, l3, l4] = shape.layout().layers;

    affine(&mut b.d1, params, l1, xs, n);
    for (dcol, fcol) in b.d1.chunks_exact_mut(h).zip(b.f1.chunks_exact_mut(h)) {
        tanh_in_place(dcol);
        draw_keep(fcol, shape.dropout, rng);
        for (d, f) in dcol.iter_mut().zip(fcol.iter_mut()) {
            let (a, k) = (*d, *f);
            *d = a * k;
            *f = k * (1.0 - a * a);
        }
    }
    affine(&mut b.a2, params, l2, &b.d1, n);
    tanh_in_place(&mut b.a2);
    affine(&mut b.a3, params, l3, &b.a2, n);
    tanh_in_place(&mut b.a3);
    affine(&mut b.z4, params, l4, &b.a3, n);

    let inv_n = 1.0 / n as f32;
    let mut total = 0.0f64;
    for (z, t) in
        b.z4.chunks_exact_mut(o)
            .zip(targets.chunks_exact(shape.heads.len()))
    {
        total += f64::from(cross_entropy_in_place(&shape.heads, z, t, inv_n));
    }

    back(&mut b.g3, params, l4, &b.z4, n, &mut b.wt);
    for (g, a) in b.g3.iter_mut().zip(&b.a3) {
        *g *= 1.0 - a * a;
    }
    back(&mut b.g2, params, l3, &b.g3, n, &mut b.wt);
    for (g, a) in b.g2.iter_mut().zip(&b.a2) {
        *g *= 1.0 - a * a;
    }
    back(&mut b.g1, params, l2, &b.g2, n, &mut b.wt);
    for (g, f) in b.g1.iter_mut().zip(&b.f1) {
        *g *= f;
    }
    (total / n as f64) as f32
}

/// `dst[W] = beta * dst[W] + alpha * g input^T`, same for the bias with `g 1`.
#[allow(clippy::too_many_arguments)]
fn outer(
    dst: &mut [f32],
    l: LayerLayout,
    alpha: f32,
    beta: f32,
    input: &[f32],
    g: &[f32],
    n: usize,
    bsum: &mut [f32],
) {
    let (w, bias) = dst[l.weight..l.end()].split_at_mut(l.bias - l.weight);
    // input^T viewed in place: element (j, i) = input[i, j] at i + j * fan_in. As the right
    // operand this is safe on both nalgebra paths (matrixmultiply takes the strides; the
    // small-dimension fallback reads the right operand's columns element by element).
    let it = StridedView::from_slice_with_strides(input, n, l.fan_in, l.fan_in, 1);
    let gm = DMatrixView::from_slice(g, l.fan_out, n);
    let mut wm = DMatrixViewMut::from_slice(w, l.fan_out, l.fan_in);
    wm.gemm(alpha, &gm, &it, beta);

    let bsum = &mut bsum[..l.fan_out];
    bsum.fill(0.0);
    for col in g.chunks_exact(l.fan_out) {
        for (s, v) in bsum.iter_mut().zip(col) {
            *s += v;
        }
    }
    for (bi, s) in bias.iter_mut().zip(bsum.iter()) {
        *bi = if beta == 0.0 {
            alpha * s
        } else {
            beta * *bi + alpha * s
        };
    }
}

/// `dst = beta * dst + alpha * mean gradient` of the last `forward_backward` (flat layout).
/// `dst` may be the parameters themselves (`alpha = -lr`, `beta = 1`).
pub(super) fn apply(
    shape: &MlpShape,
    dst: &mut [f32],
    alpha: f32,
    beta: f32,
    xs: &[f32],
    n: usize,
    b: &mut BatchScratch,
) {
    let [l1, l2, l3, l4] = shape.layout().layers;
    outer(dst, l4, alpha, beta, &b.a3, &b.z4, n, &mut b.bsum);
    outer(dst, l3, alpha, beta, &b.a2, &b.g3, n, &mut b.bsum);
    outer(dst, l2, alpha, beta, &b.d1, &b.g2, n, &mut b.bsum);
    outer(dst, l1, alpha, beta, xs, &b.g1, n, &mut b.bsum);
}
