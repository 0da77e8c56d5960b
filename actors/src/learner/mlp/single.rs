//! Single-sample forward / backward on a borrowed parameter slice (the planner's hot path).

use rand::Rng;

use super::kernels::{DropoutRule, cross_entropy_in_place, draw_units};
use super::simd::Kernel;
use super::{LayerLayout, MlpShape};

pub(super) use super::kernels::sample_heads;

/// Reusable buffers for single-sample passes, and the [`Kernel`] they run with. Any `Scratch`
/// works with any shape (it resizes itself on the first use with a new shape); once sized,
/// forward, sampling and SGD steps do not allocate. Every kernel gives bitwise the same results.
#[derive(Clone, Debug)]
pub struct Scratch {
    /// The kernel path of every pass run with this scratch.
    pub(super) kernel: Kernel,
    /// First hidden layer after tanh, before dropout.
    pub(super) a1: Vec<f32>,
    /// The 32-bit dropout draws of the last forward pass, in unit order.
    pub(super) draws: Vec<u32>,
    /// Dropout keep factors (`0` or `1/(1-p)`).
    pub(super) keep: Vec<f32>,
    /// First hidden layer after dropout.
    pub(super) d1: Vec<f32>,
    pub(super) a2: Vec<f32>,
    pub(super) a3: Vec<f32>,
    /// Output logits of the last forward pass.
    pub(super) logits: Vec<f32>,
    /// Softmax scratch.
    pub(super) probs: Vec<f32>,
    /// Backward deltas (d loss / d pre-activation) of layers 4, 3, 2, 1.
    pub(super) g4: Vec<f32>,
    pub(super) g3: Vec<f32>,
    pub(super) g2: Vec<f32>,
    pub(super) g1: Vec<f32>,
}

impl Default for Scratch {
    /// Empty buffers and [`Kernel::selected`].
    ///
    /// # Panics
    /// As [`Kernel::selected`], on a bad `ROBRL_KERNEL` value.
    fn default() -> Self {
        Self::with_kernel(Kernel::selected())
    }
}

impl Scratch {
    /// Buffers sized for `shape`, with [`Kernel::selected`].
    ///
    /// # Panics
    /// As [`Kernel::selected`], on a bad `ROBRL_KERNEL` value.
    pub fn new(shape: &MlpShape) -> Self {
        let mut s = Self::default();
        s.prepare(shape.hidden, shape.output());
        s
    }

    /// Empty buffers that run with `kernel` (they size themselves on first use).
    pub fn with_kernel(kernel: Kernel) -> Self {
        Self {
            kernel,
            a1: Vec::new(),
            draws: Vec::new(),
            keep: Vec::new(),
            d1: Vec::new(),
            a2: Vec::new(),
            a3: Vec::new(),
            logits: Vec::new(),
            probs: Vec::new(),
            g4: Vec::new(),
            g3: Vec::new(),
            g2: Vec::new(),
            g1: Vec::new(),
        }
    }

    /// The kernel this scratch runs with.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// Logits of the last forward pass.
    pub fn logits(&self) -> &[f32] {
        &self.logits
    }

    fn prepare(&mut self, h: usize, o: usize) {
        if self.a1.len() != h {
            self.draws.resize(h, 0);
            for v in [
                &mut self.a1,
                &mut self.keep,
                &mut self.d1,
                &mut self.a2,
                &mut self.a3,
                &mut self.g3,
                &mut self.g2,
                &mut self.g1,
            ] {
                v.resize(h, 0.0);
            }
        }
        if self.logits.len() != o {
            for v in [&mut self.logits, &mut self.probs, &mut self.g4] {
                v.resize(o, 0.0);
            }
        }
    }
}

/// `y = b + W x` for one layer, then `tanh` if `tanh`.
#[inline]
fn affine(kernel: Kernel, y: &mut [f32], params: &[f32], l: LayerLayout, x: &[f32], tanh: bool) {
    let (w, b) = (&params[l.weight_range()], &params[l.bias_range()]);
    kernel.affine(y, b, w, x, tanh);
}

/// Panics unless `targets` has one in-range class per head.
pub(super) fn check_targets(heads: &[usize], targets: &[u8]) {
    assert_eq!(
        targets.len(),
        heads.len(),
        "targets.len() != number of heads"
    );
    for (&k, &t) in heads.iter().zip(targets) {
        assert!(
            usize::from(t) < k,
            "target class {t} out of range for a head of size {k}"
        );
    }
}

/// Forward pass with a fresh dropout mask; leaves activations and logits in `s`.
pub(super) fn forward<R: Rng + ?Sized>(
    shape: &MlpShape,
    params: &[f32],
    x: &[f32],
    rng: &mut R,
    s: &mut Scratch,
) {
    assert_eq!(x.len(), shape.input, "x.len() != shape.input");
    s.prepare(shape.hidden, shape.output());
    let [l1, l2, l3, l4] = shape.layout().layers;
    let k = s.kernel;
    affine(k, &mut s.a1, params, l1, x, true);
    if shape.dropout == 0.0 {
        s.keep.fill(1.0);
        for ((d, a), k) in s.d1.iter_mut().zip(&s.a1).zip(&s.keep) {
            *d = a * k;
        }
    } else {
        // The draws stay serial (the RNG's order); the keep factors and `d1 = a1 * keep` are
        // one vector pass: bitwise `kernels::draw_keep` and the same products.
        draw_units(&mut s.draws, rng);
        let rule = DropoutRule::new(shape.dropout);
        k.dropout(&mut s.keep, &mut s.d1, &s.a1, &s.draws, rule);
    }
    affine(k, &mut s.a2, params, l2, &s.d1, true);
    affine(k, &mut s.a3, params, l3, &s.a2, true);
    affine(k, &mut s.logits, params, l4, &s.a3, false);
}

/// Sum over heads of `ln softmax[target]` for the logits of the last forward pass.
pub(super) fn log_prob_of_last(heads: &[usize], targets: &[u8], s: &mut Scratch) -> f32 {
    s.probs.copy_from_slice(&s.logits);
    -cross_entropy_in_place(heads, &mut s.probs, targets, 1.0)
}

/// Forward pass, loss, and the deltas of all layers (w.r.t. the current `params`). Returns the
/// loss; `apply` then turns the deltas into a parameter update.
pub(super) fn forward_backward<R: Rng + ?Sized>(
    shape: &MlpShape,
    params: &[f32],
    x: &[f32],
    targets: &[u8],
    rng: &mut R,
    s: &mut Scratch,
) -> f32 {
    check_targets(&shape.heads, targets);
    forward(shape, params, x, rng, s);
    s.g4.copy_from_slice(&s.logits);
    let loss = cross_entropy_in_place(&shape.heads, &mut s.g4, targets, 1.0);
    let [_, l2, l3, l4] = shape.layout().layers;
    let k = s.kernel;
    k.dot_columns(&mut s.g3, &params[l4.weight_range()], &s.g4);
    for (g, a) in s.g3.iter_mut().zip(&s.a3) {
        *g *= 1.0 - a * a;
    }
    k.dot_columns(&mut s.g2, &params[l3.weight_range()], &s.g3);
    for (g, a) in s.g2.iter_mut().zip(&s.a2) {
        *g *= 1.0 - a * a;
    }
    // The dots of dropped units are computed too (no side effects) and replaced by 0.
    k.dot_columns(&mut s.g1, &params[l2.weight_range()], &s.g2);
    for (g, (a, keep)) in s.g1.iter_mut().zip(s.a1.iter().zip(&s.keep)) {
        *g = if *keep == 0.0 {
            0.0
        } else {
            *g * (keep * (1.0 - a * a))
        };
    }
    loss
}

/// `dst[W] += alpha * g input^T`, `dst[b] += alpha * g` for one layer.
#[inline]
fn outer(k: Kernel, dst: &mut [f32], l: LayerLayout, alpha: f32, input: &[f32], g: &[f32]) {
    let (w, b) = dst[l.weight..l.end()].split_at_mut(l.bias - l.weight);
    k.rank1(w, alpha, input, g);
    k.axpy(b, alpha, g);
}

/// `dst[W] = src[W] + alpha * g input^T`, `dst[b] = src[b] + alpha * g` for one layer: every
/// element of `dst` in the layer written once, with exactly the arithmetic of [`outer`] applied to
/// a copy of `src` (columns with a zero input are copied unchanged).
#[inline]
fn outer_into(
    k: Kernel,
    src: &[f32],
    dst: &mut [f32],
    l: LayerLayout,
    alpha: f32,
    input: &[f32],
    g: &[f32],
) {
    let (w, b) = dst[l.weight..l.end()].split_at_mut(l.bias - l.weight);
    let (sw, sb) = src[l.weight..l.end()].split_at(l.bias - l.weight);
    k.rank1_into(w, sw, alpha, input, g);
    k.axpy_into(b, sb, alpha, g);
}

/// `dst = src + alpha * gradient` of the last `forward_backward` (flat layout), every element
/// of `dst` written once: bitwise what copying `src` into `dst` and then [`apply`] give.
pub(super) fn apply_into(
    shape: &MlpShape,
    src: &[f32],
    dst: &mut [f32],
    alpha: f32,
    x: &[f32],
    s: &Scratch,
) {
    let [l1, l2, l3, l4] = shape.layout().layers;
    outer_into(s.kernel, src, dst, l4, alpha, &s.a3, &s.g4);
    outer_into(s.kernel, src, dst, l3, alpha, &s.a2, &s.g3);
    outer_into(s.kernel, src, dst, l2, alpha, &s.d1, &s.g2);
    outer_into(s.kernel, src, dst, l1, alpha, x, &s.g1);
}

/// `dst += alpha * gradient` of the last `forward_backward` (flat layout). `dst` may be the
/// parameters themselves (SGD with `alpha = -lr`): the deltas were computed beforehand.
pub(super) fn apply(shape: &MlpShape, dst: &mut [f32], alpha: f32, x: &[f32], s: &Scratch) {
    let [l1, l2, l3, l4] = shape.layout().layers;
    outer(s.kernel, dst, l4, alpha, &s.a3, &s.g4);
    outer(s.kernel, dst, l3, alpha, &s.a2, &s.g3);
    outer(s.kernel, dst, l2, alpha, &s.d1, &s.g2);
    outer(s.kernel, dst, l1, alpha, x, &s.g1);
}
