//! AVX-512F single-sample kernels: the scalar kernels' operations, 16 rows per register.
//!
//! Guarantee: bitwise the results of [`super::super::kernels`] (see [`super`]): every lane does
//! the scalar code's multiply, then add, in the same order; rows past a multiple of 16 run in a
//! masked register (masked-off lanes are neither read nor written).

// Raw-pointer SIMD loads and stores need `unsafe`; each block states why it stays in bounds.
#![allow(unsafe_code)]

use std::arch::x86_64::*;

use super::super::kernels::{DropoutRule, TANH_CLAMP, TANH_P, TANH_Q, TANH_SMALL};

/// Floats per register.
const LANES: usize = 16;
/// Registers of row accumulators per block: 8 x 16 = 128 rows, a whole default hidden layer.
const BLOCK: usize = 8;
/// How many columns ahead the full blocks prefetch their weights into L1 (the weights of a
/// 128-wide network do not fit L1; measured: 16 gives about 10 % on warm and cold weights).
const PREFETCH_COLUMNS: usize = 16;

/// `y = bias + W x` (columns with `x[c] == 0` skipped), then `tanh` if `tanh`. The caller
/// checks `bias.len() == y.len()` and `w.len() == y.len() * x.len()`.
#[target_feature(enable = "avx512f")]
pub(super) fn affine(y: &mut [f32], bias: &[f32], w: &[f32], x: &[f32], tanh: bool) {
    let rows = y.len();
    let mut r0 = 0;
    while r0 + BLOCK * LANES <= rows {
        block::<BLOCK>(y, bias, w, x, r0, tanh);
        r0 += BLOCK * LANES;
    }
    if r0 + 4 * LANES <= rows {
        block::<4>(y, bias, w, x, r0, tanh);
        r0 += 4 * LANES;
    }
    if r0 + 2 * LANES <= rows {
        block::<2>(y, bias, w, x, r0, tanh);
        r0 += 2 * LANES;
    }
    if r0 + LANES <= rows {
        block::<1>(y, bias, w, x, r0, tanh);
        r0 += LANES;
    }
    if r0 < rows {
        masked_tail(y, bias, w, x, r0, tanh);
    }
}

/// Rows `r0..r0 + N * 16` of [`affine`], accumulated in `N` registers over all columns.
#[inline]
#[target_feature(enable = "avx512f")]
fn block<const N: usize>(y: &mut [f32], bias: &[f32], w: &[f32], x: &[f32], r0: usize, tanh: bool) {
    let rows = y.len();
    let span = r0..r0 + N * LANES;
    let b = &bias[span.clone()];
    // SAFETY: `b` holds N * 16 floats; load i reads b[16 i .. 16 i + 16].
    let mut acc: [__m512; N] =
        std::array::from_fn(|i| unsafe { _mm512_loadu_ps(b.as_ptr().add(i * LANES)) });
    for (col, &xc) in w.chunks_exact(rows).zip(x) {
        if N == BLOCK {
            let ahead = col.as_ptr().wrapping_add(PREFETCH_COLUMNS * rows + r0);
            // A prefetch is only a hint (it never faults): past the matrix it fetches what
            // follows in the parameters, the bias and the next layer's weights.
            for i in 0..N {
                _mm_prefetch::<_MM_HINT_T0>(ahead.wrapping_add(i * LANES).cast());
            }
        }
        if xc != 0.0 {
            let xv = _mm512_set1_ps(xc);
            let wc = &col[span.clone()];
            for (i, a) in acc.iter_mut().enumerate() {
                // SAFETY: `wc` holds N * 16 floats; this reads wc[16 i .. 16 i + 16].
                let wv = unsafe { _mm512_loadu_ps(wc.as_ptr().add(i * LANES)) };
                *a = _mm512_add_ps(*a, _mm512_mul_ps(xv, wv));
            }
        }
    }
    let out = &mut y[span];
    for (i, a) in acc.into_iter().enumerate() {
        let v = if tanh { tanh16(a) } else { a };
        // SAFETY: `out` holds N * 16 floats; this writes out[16 i .. 16 i + 16].
        unsafe { _mm512_storeu_ps(out.as_mut_ptr().add(i * LANES), v) };
    }
}

/// The last `rows - r0 < 16` rows of [`affine`] in one masked register.
#[inline]
#[target_feature(enable = "avx512f")]
fn masked_tail(y: &mut [f32], bias: &[f32], w: &[f32], x: &[f32], r0: usize, tanh: bool) {
    let rows = y.len();
    let n = rows - r0;
    debug_assert!(n < LANES);
    let mask: __mmask16 = (1u16 << n) - 1;
    let b = &bias[r0..];
    // SAFETY: lanes `0..n` of the mask lie in `b` (n floats); masked-off lanes are not read.
    let mut acc = unsafe { _mm512_maskz_loadu_ps(mask, b.as_ptr()) };
    for (col, &xc) in w.chunks_exact(rows).zip(x) {
        if xc != 0.0 {
            let wc = &col[r0..];
            // SAFETY: as above, `wc` holds n floats.
            let wv = unsafe { _mm512_maskz_loadu_ps(mask, wc.as_ptr()) };
            acc = _mm512_add_ps(acc, _mm512_mul_ps(_mm512_set1_ps(xc), wv));
        }
    }
    let v = if tanh { tanh16(acc) } else { acc };
    let out = &mut y[r0..];
    // SAFETY: only lanes `0..n` are written, and `out` holds n floats.
    unsafe { _mm512_mask_storeu_ps(out.as_mut_ptr(), mask, v) };
}

/// [`super::super::kernels::tanh`] on 16 lanes: the same clamp (NaN passes through), the same
/// polynomial steps and the same small-argument shortcut.
#[inline]
#[target_feature(enable = "avx512f")]
fn tanh16(x: __m512) -> __m512 {
    // max(lo, x) is `lo > x ? lo : x` and min(hi, x) is `hi < x ? hi : x`: a NaN `x` is
    // returned as is, like `f32::clamp`.
    let xc = _mm512_min_ps(
        _mm512_set1_ps(TANH_CLAMP),
        _mm512_max_ps(_mm512_set1_ps(-TANH_CLAMP), x),
    );
    let x2 = _mm512_mul_ps(xc, xc);
    let step = |p: __m512, c: f32| _mm512_add_ps(_mm512_mul_ps(p, x2), _mm512_set1_ps(c));
    let mut p = _mm512_set1_ps(TANH_P[0]);
    for &c in &TANH_P[1..] {
        p = step(p, c);
    }
    p = _mm512_mul_ps(p, xc);
    let mut q = _mm512_set1_ps(TANH_Q[0]);
    for &c in &TANH_Q[1..] {
        q = step(q, c);
    }
    let small = _mm512_cmp_ps_mask::<_CMP_LT_OQ>(_mm512_abs_ps(xc), _mm512_set1_ps(TANH_SMALL));
    _mm512_mask_blend_ps(small, _mm512_div_ps(p, q), xc)
}

/// `W += alpha * g input^T` for `W` column-major `g.len() x input.len()`: every column with
/// `input[c] != 0` gets [`axpy`] with `a = alpha * input[c]` (computed as the scalar code
/// does), in one call for the whole layer. The caller checks the lengths.
#[target_feature(enable = "avx512f")]
pub(super) fn rank1(w: &mut [f32], alpha: f32, input: &[f32], g: &[f32]) {
    for (col, &xc) in w.chunks_exact_mut(g.len()).zip(input) {
        if xc != 0.0 {
            axpy(col, alpha * xc, g);
        }
    }
}

/// `dst = src + alpha * g input^T` (column-major `g.len() x input.len()`), every element
/// written once: columns with `input[c] == 0` copied, the others [`axpy_into`] with
/// `a = alpha * input[c]`. The caller checks the lengths.
#[target_feature(enable = "avx512f")]
pub(super) fn rank1_into(dst: &mut [f32], src: &[f32], alpha: f32, input: &[f32], g: &[f32]) {
    let rows = g.len();
    let cols = dst.chunks_exact_mut(rows).zip(src.chunks_exact(rows));
    for ((col, scol), &xc) in cols.zip(input) {
        if xc == 0.0 {
            col.copy_from_slice(scol);
        } else {
            axpy_into(col, scol, alpha * xc, g);
        }
    }
}

/// `y[i] += a * x[i]`, as [`super::super::kernels::axpy`]. The caller checks the lengths.
#[inline]
#[target_feature(enable = "avx512f")]
pub(super) fn axpy(y: &mut [f32], a: f32, x: &[f32]) {
    let av = _mm512_set1_ps(a);
    let mut yc = y.chunks_exact_mut(LANES);
    let mut xc = x.chunks_exact(LANES);
    for (yb, xb) in (&mut yc).zip(&mut xc) {
        // SAFETY: both chunks hold 16 floats.
        unsafe {
            let r = _mm512_add_ps(
                _mm512_loadu_ps(yb.as_ptr()),
                _mm512_mul_ps(av, _mm512_loadu_ps(xb.as_ptr())),
            );
            _mm512_storeu_ps(yb.as_mut_ptr(), r);
        }
    }
    let (yt, xt) = (yc.into_remainder(), xc.remainder());
    if yt.is_empty() {
        return;
    }
    let mask: __mmask16 = (1u16 << yt.len()) - 1;
    // SAFETY: the mask covers the `yt.len() == xt.len() < 16` tail floats only.
    unsafe {
        let r = _mm512_add_ps(
            _mm512_maskz_loadu_ps(mask, yt.as_ptr()),
            _mm512_mul_ps(av, _mm512_maskz_loadu_ps(mask, xt.as_ptr())),
        );
        _mm512_mask_storeu_ps(yt.as_mut_ptr(), mask, r);
    }
}

/// `y[i] = s[i] + a * x[i]`, as [`super::super::kernels::axpy_into`]. The caller checks the
/// lengths.
#[inline]
#[target_feature(enable = "avx512f")]
pub(super) fn axpy_into(y: &mut [f32], s: &[f32], a: f32, x: &[f32]) {
    let av = _mm512_set1_ps(a);
    let mut yc = y.chunks_exact_mut(LANES);
    let (mut sc, mut xc) = (s.chunks_exact(LANES), x.chunks_exact(LANES));
    for ((yb, sb), xb) in (&mut yc).zip(&mut sc).zip(&mut xc) {
        // SAFETY: all three chunks hold 16 floats.
        unsafe {
            let r = _mm512_add_ps(
                _mm512_loadu_ps(sb.as_ptr()),
                _mm512_mul_ps(av, _mm512_loadu_ps(xb.as_ptr())),
            );
            _mm512_storeu_ps(yb.as_mut_ptr(), r);
        }
    }
    let (yt, st, xt) = (yc.into_remainder(), sc.remainder(), xc.remainder());
    if yt.is_empty() {
        return;
    }
    let mask: __mmask16 = (1u16 << yt.len()) - 1;
    // SAFETY: the mask covers the `yt.len() == st.len() == xt.len() < 16` tail floats only.
    unsafe {
        let r = _mm512_add_ps(
            _mm512_maskz_loadu_ps(mask, st.as_ptr()),
            _mm512_mul_ps(av, _mm512_maskz_loadu_ps(mask, xt.as_ptr())),
        );
        _mm512_mask_storeu_ps(yt.as_mut_ptr(), mask, r);
    }
}

/// `keep[i] = rule.keep(draws[i])`, `d[i] = a[i] * keep[i]`, 16 units per register (the
/// unsigned compare of the scalar rule; `rule.threshold <= u32::MAX`, checked by the caller
/// with the lengths).
#[target_feature(enable = "avx512f")]
pub(super) fn dropout(
    keep: &mut [f32],
    d: &mut [f32],
    a: &[f32],
    draws: &[u32],
    rule: DropoutRule,
) {
    let (thr, scale) = (
        _mm512_set1_epi32(rule.threshold as u32 as i32),
        _mm512_set1_ps(rule.scale),
    );
    let n = keep.len();
    for i in (0..n).step_by(LANES) {
        let m = n - i;
        let mask: __mmask16 = if m >= LANES {
            u16::MAX
        } else {
            (1u16 << m) - 1
        };
        // SAFETY: the mask covers lanes i .. min(i + 16, n) of slices of length n only.
        unsafe {
            let u = _mm512_maskz_loadu_epi32(mask, draws.as_ptr().add(i).cast());
            let dropped = _mm512_cmplt_epu32_mask(u, thr);
            let k = _mm512_mask_blend_ps(dropped, scale, _mm512_setzero_ps());
            let av = _mm512_maskz_loadu_ps(mask, a.as_ptr().add(i));
            _mm512_mask_storeu_ps(keep.as_mut_ptr().add(i), mask, k);
            _mm512_mask_storeu_ps(d.as_mut_ptr().add(i), mask, _mm512_mul_ps(av, k));
        }
    }
}
