//! AVX-512F single-sample kernels: the scalar kernels' operations, 16 rows per register.
//!
//! Guarantee: bitwise the results of [`super::super::kernels`] (see [`super`]): every lane does
//! the scalar code's multiply, then add, in the same order; rows past a multiple of 16 run in a
//! masked register (masked-off lanes are neither read nor written).

// Raw-pointer SIMD loads and stores need `unsafe`; each block states why it stays in bounds.
#![allow(unsafe_code)]

use std::arch::x86_64::*;

use super::super::kernels::{TANH_CLAMP, TANH_P, TANH_Q, TANH_SMALL};

/// Floats per register.
const LANES: usize = 16;
/// Registers of row accumulators per block: 8 x 16 = 128 rows, a whole default hidden layer.
const BLOCK: usize = 8;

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
