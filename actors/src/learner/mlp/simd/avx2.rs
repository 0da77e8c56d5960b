//! AVX2 single-sample kernels: the scalar kernels' operations, 8 rows per register.
//!
//! Guarantee: bitwise the results of [`super::super::kernels`] (see [`super`]): every lane does
//! the scalar code's multiply, then add, in the same order (AVX2 code, never FMA); rows past a
//! multiple of 8 run in a masked register (masked-off lanes are neither read nor written).
//! Blocks hold 8 accumulators (64 rows): with the broadcast input and the product they fit the
//! 16 registers of AVX2 without spills.

// Raw-pointer SIMD loads and stores need `unsafe`; each block states why it stays in bounds.
#![allow(unsafe_code)]

use std::arch::x86_64::*;

use super::super::kernels::{DropoutRule, TANH_CLAMP, TANH_P, TANH_Q, TANH_SMALL};

/// Floats per register.
const LANES: usize = 8;
/// Registers of row accumulators per block.
const BLOCK: usize = 8;
/// How many columns ahead the full blocks prefetch their weights into L1.
const PREFETCH_COLUMNS: usize = 16;

/// `y = bias + W x` (columns with `x[c] == 0` skipped), then `tanh` if `tanh`. The caller
/// checks `bias.len() == y.len()` and `w.len() == y.len() * x.len()`.
#[target_feature(enable = "avx2")]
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

/// Rows `r0..r0 + N * 8` of [`affine`], accumulated in `N` registers over all columns.
#[inline]
#[target_feature(enable = "avx2")]
fn block<const N: usize>(y: &mut [f32], bias: &[f32], w: &[f32], x: &[f32], r0: usize, tanh: bool) {
    let rows = y.len();
    let span = r0..r0 + N * LANES;
    let b = &bias[span.clone()];
    // SAFETY: `b` holds N * 8 floats; load i reads b[8 i .. 8 i + 8].
    let mut acc: [__m256; N] =
        std::array::from_fn(|i| unsafe { _mm256_loadu_ps(b.as_ptr().add(i * LANES)) });
    for (col, &xc) in w.chunks_exact(rows).zip(x) {
        if N == BLOCK {
            // A prefetch is only a hint (it never faults): see the AVX-512 kernel. One line
            // per two registers.
            let ahead = col.as_ptr().wrapping_add(PREFETCH_COLUMNS * rows + r0);
            for i in (0..N).step_by(2) {
                _mm_prefetch::<_MM_HINT_T0>(ahead.wrapping_add(i * LANES).cast());
            }
        }
        if xc != 0.0 {
            let xv = _mm256_set1_ps(xc);
            let wc = &col[span.clone()];
            for (i, a) in acc.iter_mut().enumerate() {
                // SAFETY: `wc` holds N * 8 floats; this reads wc[8 i .. 8 i + 8].
                let wv = unsafe { _mm256_loadu_ps(wc.as_ptr().add(i * LANES)) };
                *a = _mm256_add_ps(*a, _mm256_mul_ps(xv, wv));
            }
        }
    }
    let out = &mut y[span];
    for (i, a) in acc.into_iter().enumerate() {
        let v = if tanh { tanh8(a) } else { a };
        // SAFETY: `out` holds N * 8 floats; this writes out[8 i .. 8 i + 8].
        unsafe { _mm256_storeu_ps(out.as_mut_ptr().add(i * LANES), v) };
    }
}

/// The lane mask of the first `n < 8` lanes.
#[inline]
#[target_feature(enable = "avx2")]
fn first_lanes(n: usize) -> __m256i {
    _mm256_cmpgt_epi32(
        _mm256_set1_epi32(n as i32),
        _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
    )
}

/// The last `rows - r0 < 8` rows of [`affine`] in one masked register.
#[inline]
#[target_feature(enable = "avx2")]
fn masked_tail(y: &mut [f32], bias: &[f32], w: &[f32], x: &[f32], r0: usize, tanh: bool) {
    let rows = y.len();
    let n = rows - r0;
    debug_assert!(n < LANES);
    let mask = first_lanes(n);
    let b = &bias[r0..];
    // SAFETY: lanes `0..n` of the mask lie in `b` (n floats); masked-off lanes are not read.
    let mut acc = unsafe { _mm256_maskload_ps(b.as_ptr(), mask) };
    for (col, &xc) in w.chunks_exact(rows).zip(x) {
        if xc != 0.0 {
            let wc = &col[r0..];
            // SAFETY: as above, `wc` holds n floats.
            let wv = unsafe { _mm256_maskload_ps(wc.as_ptr(), mask) };
            acc = _mm256_add_ps(acc, _mm256_mul_ps(_mm256_set1_ps(xc), wv));
        }
    }
    let v = if tanh { tanh8(acc) } else { acc };
    let out = &mut y[r0..];
    // SAFETY: only lanes `0..n` are written, and `out` holds n floats.
    unsafe { _mm256_maskstore_ps(out.as_mut_ptr(), mask, v) };
}

/// [`super::super::kernels::tanh`] on 8 lanes: the same clamp (NaN passes through), the same
/// polynomial steps and the same small-argument shortcut.
#[inline]
#[target_feature(enable = "avx2")]
fn tanh8(x: __m256) -> __m256 {
    // max(lo, x) is `lo > x ? lo : x` and min(hi, x) is `hi < x ? hi : x`: a NaN `x` is
    // returned as is, like `f32::clamp`.
    let xc = _mm256_min_ps(
        _mm256_set1_ps(TANH_CLAMP),
        _mm256_max_ps(_mm256_set1_ps(-TANH_CLAMP), x),
    );
    let x2 = _mm256_mul_ps(xc, xc);
    let step = |p: __m256, c: f32| _mm256_add_ps(_mm256_mul_ps(p, x2), _mm256_set1_ps(c));
    let mut p = _mm256_set1_ps(TANH_P[0]);
    for &c in &TANH_P[1..] {
        p = step(p, c);
    }
    p = _mm256_mul_ps(p, xc);
    let mut q = _mm256_set1_ps(TANH_Q[0]);
    for &c in &TANH_Q[1..] {
        q = step(q, c);
    }
    let abs = _mm256_andnot_ps(_mm256_set1_ps(-0.0), xc);
    let small = _mm256_cmp_ps::<_CMP_LT_OQ>(abs, _mm256_set1_ps(TANH_SMALL));
    _mm256_blendv_ps(_mm256_div_ps(p, q), xc, small)
}

/// `out[c] = dot(W[.., c], v)` for every column of `W` (column-major `v.len() x out.len()`),
/// each dot exactly [`super::super::kernels::dot`]: 8 interleaved partial sums (one register),
/// reduced in the same order, then the tail serially. Eight columns run at once to hide the
/// add latency. The AVX-512 path uses this too: the 8-sum order fixes the register width.
#[target_feature(enable = "avx2")]
pub(super) fn dot_columns(out: &mut [f32], w: &[f32], v: &[f32]) {
    let rows = v.len();
    for (o, wg) in out.chunks_mut(BLOCK).zip(w.chunks(BLOCK * rows)) {
        if o.len() == BLOCK {
            dot_group::<BLOCK>(o, wg, v);
        } else {
            for (oc, col) in o.iter_mut().zip(wg.chunks_exact(rows)) {
                dot_group::<1>(std::slice::from_mut(oc), col, v);
            }
        }
    }
}

/// [`dot_columns`] of exactly `N` columns.
#[inline]
#[target_feature(enable = "avx2")]
fn dot_group<const N: usize>(out: &mut [f32], w: &[f32], v: &[f32]) {
    let rows = v.len();
    let whole = rows / LANES * LANES;
    debug_assert_eq!(w.len(), N * rows);
    let mut acc = [_mm256_setzero_ps(); N];
    for i in (0..whole).step_by(LANES) {
        // SAFETY: i + 8 <= whole <= rows = v.len().
        let vv = unsafe { _mm256_loadu_ps(v.as_ptr().add(i)) };
        for (j, a) in acc.iter_mut().enumerate() {
            // SAFETY: column j is w[j * rows .. (j + 1) * rows] (w holds N columns) and
            // i + 8 <= rows.
            let wv = unsafe { _mm256_loadu_ps(w.as_ptr().add(j * rows + i)) };
            *a = _mm256_add_ps(*a, _mm256_mul_ps(wv, vv));
        }
    }
    for ((o, a), col) in out.iter_mut().zip(acc).zip(w.chunks_exact(rows)) {
        // ((s0 + s4) + (s1 + s5)) + ((s2 + s6) + (s3 + s7)), as the scalar dot.
        let s = _mm_add_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps::<1>(a));
        let t = _mm_add_ps(s, _mm_movehdup_ps(s));
        let mut sum = _mm_cvtss_f32(_mm_add_ss(t, _mm_movehl_ps(t, t)));
        for (u, x) in col[whole..].iter().zip(&v[whole..]) {
            sum += u * x;
        }
        *o = sum;
    }
}

/// `W += alpha * g input^T` for `W` column-major `g.len() x input.len()`: every column with
/// `input[c] != 0` gets [`axpy`] with `a = alpha * input[c]` (computed as the scalar code
/// does), in one call for the whole layer. The caller checks the lengths.
#[target_feature(enable = "avx2")]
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
#[target_feature(enable = "avx2")]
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
#[target_feature(enable = "avx2")]
pub(super) fn axpy(y: &mut [f32], a: f32, x: &[f32]) {
    let av = _mm256_set1_ps(a);
    let mut yc = y.chunks_exact_mut(LANES);
    let mut xc = x.chunks_exact(LANES);
    for (yb, xb) in (&mut yc).zip(&mut xc) {
        // SAFETY: both chunks hold 8 floats.
        unsafe {
            let r = _mm256_add_ps(
                _mm256_loadu_ps(yb.as_ptr()),
                _mm256_mul_ps(av, _mm256_loadu_ps(xb.as_ptr())),
            );
            _mm256_storeu_ps(yb.as_mut_ptr(), r);
        }
    }
    for (yi, xi) in yc.into_remainder().iter_mut().zip(xc.remainder()) {
        *yi += a * xi;
    }
}

/// `y[i] = s[i] + a * x[i]`, as [`super::super::kernels::axpy_into`]. The caller checks the
/// lengths.
#[inline]
#[target_feature(enable = "avx2")]
pub(super) fn axpy_into(y: &mut [f32], s: &[f32], a: f32, x: &[f32]) {
    let av = _mm256_set1_ps(a);
    let mut yc = y.chunks_exact_mut(LANES);
    let (mut sc, mut xc) = (s.chunks_exact(LANES), x.chunks_exact(LANES));
    for ((yb, sb), xb) in (&mut yc).zip(&mut sc).zip(&mut xc) {
        // SAFETY: all three chunks hold 8 floats.
        unsafe {
            let r = _mm256_add_ps(
                _mm256_loadu_ps(sb.as_ptr()),
                _mm256_mul_ps(av, _mm256_loadu_ps(xb.as_ptr())),
            );
            _mm256_storeu_ps(yb.as_mut_ptr(), r);
        }
    }
    let tail = yc.into_remainder().iter_mut().zip(sc.remainder());
    for ((yi, si), xi) in tail.zip(xc.remainder()) {
        *yi = si + a * xi;
    }
}

/// `keep[i] = rule.keep(draws[i])`, `d[i] = a[i] * keep[i]`, 8 units per register (the
/// unsigned compare of the scalar rule; `rule.threshold <= u32::MAX`, checked by the caller
/// with the lengths).
#[target_feature(enable = "avx2")]
pub(super) fn dropout(
    keep: &mut [f32],
    d: &mut [f32],
    a: &[f32],
    draws: &[u32],
    rule: DropoutRule,
) {
    // Unsigned u < t as signed (u ^ 2^31) < (t ^ 2^31).
    let flip = _mm256_set1_epi32(i32::MIN);
    let thr = _mm256_xor_si256(_mm256_set1_epi32(rule.threshold as u32 as i32), flip);
    let scale = _mm256_set1_ps(rule.scale);
    let n = keep.len();
    let whole = n / LANES * LANES;
    for i in (0..whole).step_by(LANES) {
        // SAFETY: i + 8 <= n, the length of all four slices.
        unsafe {
            let u = _mm256_loadu_si256(draws.as_ptr().add(i).cast());
            let dropped = _mm256_cmpgt_epi32(thr, _mm256_xor_si256(u, flip));
            let k = _mm256_andnot_ps(_mm256_castsi256_ps(dropped), scale);
            let av = _mm256_loadu_ps(a.as_ptr().add(i));
            _mm256_storeu_ps(keep.as_mut_ptr().add(i), k);
            _mm256_storeu_ps(d.as_mut_ptr().add(i), _mm256_mul_ps(av, k));
        }
    }
    for i in whole..n {
        keep[i] = rule.keep(draws[i]);
        d[i] = a[i] * keep[i];
    }
}
