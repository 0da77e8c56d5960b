//! Scalar kernels shared by the single-sample and batch paths: tanh, dropout masks, softmax
//! cross-entropy, and small fixed-order vector loops.

use rand::{Rng, RngCore};

/// Inputs beyond this magnitude give `tanh(x) = +-1` to f32 precision; the rational
/// approximation is clamped here.
pub(super) const TANH_CLAMP: f32 = 7.998_811_7;
/// Numerator coefficients of [`tanh`] (odd polynomial in `x`, Horner in `x^2`, highest first).
pub(super) const TANH_P: [f32; 7] = [
    -2.760_768_5e-16,
    2.000_188e-13,
    -8.604_672e-11,
    5.122_297e-8,
    1.485_722_4e-5,
    6.372_619_3e-4,
    4.893_524_6e-3,
];
/// Denominator coefficients of [`tanh`] (even polynomial, Horner in `x^2`, highest first).
pub(super) const TANH_Q: [f32; 4] = [1.198_258_4e-6, 1.185_347e-4, 2.268_434_6e-3, 4.893_525e-3];
/// Below this magnitude [`tanh`] returns its (clamped) argument.
pub(super) const TANH_SMALL: f32 = 4e-4;

/// `tanh` via a [13/6] odd rational approximation (the coefficients of Eigen's
/// `generic_fast_tanh_float`), max absolute error < 1e-6 on all of `f32`. Pure arithmetic in a
/// fixed order: bitwise reproducible everywhere. NaN propagates. The SIMD paths
/// ([`super::simd`]) evaluate exactly these steps per lane.
#[inline(always)]
pub(super) fn tanh(x: f32) -> f32 {
    let xc = x.clamp(-TANH_CLAMP, TANH_CLAMP);
    let x2 = xc * xc;
    let mut p = TANH_P[0];
    for c in &TANH_P[1..] {
        p = p * x2 + c;
    }
    p *= xc;
    let mut q = TANH_Q[0];
    for c in &TANH_Q[1..] {
        q = q * x2 + c;
    }
    if xc.abs() < TANH_SMALL { xc } else { p / q }
}

/// `v[i] = tanh(v[i])`.
#[inline]
pub(super) fn tanh_in_place(v: &mut [f32]) {
    for e in v {
        *e = tanh(*e);
    }
}

/// `y += a * x` (elementwise, in index order).
#[inline]
pub(super) fn axpy(y: &mut [f32], a: f32, x: &[f32]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

/// `y = s + a * x` (elementwise, in index order): [`axpy`] on a copy of `s`, written once.
#[inline]
pub(super) fn axpy_into(y: &mut [f32], s: &[f32], a: f32, x: &[f32]) {
    for ((yi, si), xi) in y.iter_mut().zip(s).zip(x) {
        *yi = si + a * xi;
    }
}

/// `y += W x` for `W` column-major `y.len() x x.len()`; columns with `x[c] == 0` are skipped
/// (one-hot inputs and dropped units cost nothing). Every `y[r]` receives its terms
/// `x[c] * W[r, c]` one at a time in increasing `c`: the row blocking below (partial sums kept in
/// registers) changes speed, not results.
#[inline]
pub(super) fn gemv_acc(y: &mut [f32], w: &[f32], x: &[f32]) {
    let rows = y.len();
    let mut r0 = 0;
    while r0 + 32 <= rows {
        gemv_block::<32>(y, w, x, r0);
        r0 += 32;
    }
    while r0 + 8 <= rows {
        gemv_block::<8>(y, w, x, r0);
        r0 += 8;
    }
    if r0 < rows {
        for (col, &xc) in w.chunks_exact(rows).zip(x) {
            if xc != 0.0 {
                axpy(&mut y[r0..], xc, &col[r0..]);
            }
        }
    }
}

/// Rows `r0..r0 + B` of [`gemv_acc`].
#[inline(always)]
fn gemv_block<const B: usize>(y: &mut [f32], w: &[f32], x: &[f32], r0: usize) {
    let rows = y.len();
    let mut acc = [0.0f32; B];
    acc.copy_from_slice(&y[r0..r0 + B]);
    for (col, &xc) in w.chunks_exact(rows).zip(x) {
        if xc != 0.0 {
            for (a, wi) in acc.iter_mut().zip(&col[r0..r0 + B]) {
                *a += xc * wi;
            }
        }
    }
    y[r0..r0 + B].copy_from_slice(&acc);
}

/// Dot product with 8 interleaved partial sums (fixed order, vectorisable).
#[inline]
pub(super) fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (xa, xb) in ca.zip(cb) {
        for ((s, u), v) in acc.iter_mut().zip(xa).zip(xb) {
            *s += u * v;
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (u, v) in ra.iter().zip(rb) {
        s += u * v;
    }
    s
}

/// The inverted-dropout rule of rate `p`: a unit with 32-bit draw `u` is dropped iff
/// `u < threshold` (`threshold = round(p * 2^32)`), kept ones are scaled by `scale = 1/(1-p)`.
#[derive(Clone, Copy, Debug)]
pub(super) struct DropoutRule {
    pub(super) threshold: u64,
    pub(super) scale: f32,
}

impl DropoutRule {
    #[inline]
    pub(super) fn new(p: f32) -> Self {
        Self {
            threshold: (f64::from(p) * 4_294_967_296.0).round() as u64,
            scale: 1.0 / (1.0 - p),
        }
    }

    /// The keep factor of a unit drawn `u`.
    #[inline]
    pub(super) fn keep(self, u: u32) -> f32 {
        if u64::from(u) < self.threshold {
            0.0
        } else {
            self.scale
        }
    }
}

/// The 32-bit draws of [`draw_keep`], in unit order (low then high half of each `next_u64`),
/// without turning them into keep factors: `ceil(draws.len() / 2)` calls.
#[inline]
pub(super) fn draw_units<R: Rng + ?Sized>(draws: &mut [u32], rng: &mut R) {
    for pair in draws.chunks_mut(2) {
        let r = RngCore::next_u64(rng);
        pair[0] = r as u32;
        if let Some(u) = pair.get_mut(1) {
            *u = (r >> 32) as u32;
        }
    }
}

/// Fills `keep` with a fresh inverted-dropout mask: `0` (dropped) or `1 / (1 - p)`. Unit `i`
/// is dropped iff its 32-bit draw is `< round(p * 2^32)`; draws come two per `next_u64` (low
/// half for even units, high half for odd ones). `p == 0` draws nothing and keeps all (`1`).
#[inline]
pub(super) fn draw_keep<R: Rng + ?Sized>(keep: &mut [f32], p: f32, rng: &mut R) {
    if p == 0.0 {
        keep.fill(1.0);
        return;
    }
    let rule = DropoutRule::new(p);
    let unit = |u: u32| rule.keep(u);
    for pair in keep.chunks_mut(2) {
        let r = RngCore::next_u64(rng);
        pair[0] = unit(r as u32);
        if let Some(k) = pair.get_mut(1) {
            *k = unit((r >> 32) as u32);
        }
    }
}

/// Largest element (`-inf` for an empty slice; NaNs are ignored).
#[inline]
fn max(v: &[f32]) -> f32 {
    v.iter().fold(f32::NEG_INFINITY, |m, &x| m.max(x))
}

/// Turns the logits `z` (all heads) in place into `scale * (softmax - onehot(target))` per head
/// and returns the summed cross-entropy `sum_h (logsumexp(z_h) - z_h[t_h])`. Targets must be in
/// range (checked by the callers).
#[inline]
pub(super) fn cross_entropy_in_place(
    heads: &[usize],
    z: &mut [f32],
    targets: &[u8],
    scale: f32,
) -> f32 {
    let mut loss = 0.0f32;
    let mut off = 0;
    for (&k, &t) in heads.iter().zip(targets) {
        let blk = &mut z[off..off + k];
        let t = usize::from(t);
        let m = max(blk);
        let zt = blk[t];
        let mut sum = 0.0f32;
        for v in blk.iter_mut() {
            *v = (*v - m).exp();
            sum += *v;
        }
        loss += sum.ln() + (m - zt);
        let c = scale / sum;
        for v in blk.iter_mut() {
            *v *= c;
        }
        blk[t] -= scale;
        off += k;
    }
    loss
}

/// Samples one class per head from `softmax(logits)`: per head, in order, one
/// `rng.random::<f32>()` `u`, and the first class whose cumulative (unnormalised) probability
/// exceeds `u * sum` (the last class with non-zero probability if rounding runs past the end).
/// `probs` receives the unnormalised probabilities.
#[inline]
pub(super) fn sample_heads<R: Rng + ?Sized>(
    heads: &[usize],
    logits: &[f32],
    probs: &mut [f32],
    rng: &mut R,
    out: &mut [u8],
) {
    let mut off = 0;
    for (&k, o) in heads.iter().zip(out.iter_mut()) {
        let z = &logits[off..off + k];
        let e = &mut probs[off..off + k];
        let m = max(z);
        let mut sum = 0.0f32;
        for (ej, &zj) in e.iter_mut().zip(z) {
            *ej = (zj - m).exp();
            sum += *ej;
        }
        let u = rng.random::<f32>() * sum;
        *o = pick(e, u);
        off += k;
    }
}

/// Inverse CDF over unnormalised probabilities (at most 256 of them).
#[inline]
fn pick(e: &[f32], u: f32) -> u8 {
    let mut acc = 0.0f32;
    let mut last = 0usize;
    for (j, &p) in e.iter().enumerate() {
        if p > 0.0 {
            last = j;
            acc += p;
            if u < acc {
                return j as u8;
            }
        }
    }
    last as u8
}
