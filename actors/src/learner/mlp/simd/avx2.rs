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

use super::super::kernels::{TANH_CLAMP, TANH_P, TANH_Q, TANH_SMALL};

/// Floats per register.
const LANES: usize = 8;
/// Registers of row accumulators per block.
const BLOCK: usize = 8;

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
