//! Run-time choice of the single-sample kernels (scalar / AVX2 / AVX-512) and the dispatch to
//! them.
//!
//! Guarantee: every path computes every output element with the same IEEE operations in the
//! same order as the scalar kernels of [`super::kernels`] (separate multiply and add, never
//! FMA; `y[r]` receives `x[c] * W[r, c]` one term at a time in increasing `c`, columns with
//! `x[c] == 0` skipped; the dot product keeps its 8 interleaved partial sums; `tanh` evaluates
//! the same rational approximation with the same clamp and NaN propagation). Results are
//! therefore bitwise identical whichever path runs; only the speed differs.
//!
//! A [`Kernel`] can only be built for a path the CPU supports (detected once with
//! `is_x86_feature_detected!`), which is what makes calling the `#[target_feature]` functions
//! sound. [`Kernel::selected`] is the process-wide default: the fastest available path, or the
//! one named by the environment variable [`KERNEL_ENV`] (`scalar`, `avx2`, `avx512`), read once.

use std::fmt;
use std::str::FromStr;
use std::sync::OnceLock;

use super::kernels::{self, DropoutRule};

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;

/// The environment variable that forces a kernel path (`scalar`, `avx2` or `avx512`).
pub const KERNEL_ENV: &str = "ROBRL_KERNEL";

/// A family of single-sample kernels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum KernelPath {
    /// Portable fixed-order loops (SSE2 on x86-64 by the compiler's auto-vectorisation).
    Scalar,
    /// 256-bit AVX2 kernels (16 registers: 64-row blocks).
    Avx2,
    /// 512-bit AVX-512F kernels (128-row blocks, masked tails; the dot product is AVX2's).
    Avx512,
}

impl KernelPath {
    /// Every path, slowest first.
    pub const ALL: [KernelPath; 3] = [KernelPath::Scalar, KernelPath::Avx2, KernelPath::Avx512];

    /// The name used by [`KERNEL_ENV`].
    pub fn name(self) -> &'static str {
        match self {
            KernelPath::Scalar => "scalar",
            KernelPath::Avx2 => "avx2",
            KernelPath::Avx512 => "avx512",
        }
    }

    /// Whether this CPU can run the path.
    pub fn is_available(self) -> bool {
        match self {
            KernelPath::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx512 => {
                // The AVX-512 path reuses the AVX2 dot product (its 8 partial sums fix the
                // width), so it needs both.
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx2")
            }
            #[cfg(not(target_arch = "x86_64"))]
            KernelPath::Avx2 | KernelPath::Avx512 => false,
        }
    }
}

impl fmt::Display for KernelPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for KernelPath {
    type Err = KernelError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        KernelPath::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| KernelError::UnknownPath(s.to_owned()))
    }
}

/// Why a kernel path cannot be used.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum KernelError {
    /// The name is not one of `scalar`, `avx2`, `avx512`.
    #[error("{KERNEL_ENV}={0:?} is not a kernel path (expected scalar, avx2 or avx512)")]
    UnknownPath(String),
    /// The CPU lacks the instructions of the path.
    #[error("the {0} kernels need CPU features this machine does not have")]
    Unavailable(KernelPath),
    /// The variable is set but not valid Unicode.
    #[error("{KERNEL_ENV} is not valid Unicode")]
    NotUnicode,
}

/// A kernel path this CPU supports (the only way to reach the SIMD functions).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Kernel(KernelPath);

impl Kernel {
    /// The kernel of `path`, if this CPU supports it.
    pub fn new(path: KernelPath) -> Result<Self, KernelError> {
        if path.is_available() {
            Ok(Self(path))
        } else {
            Err(KernelError::Unavailable(path))
        }
    }

    /// The portable kernel (always available).
    pub fn scalar() -> Self {
        Self(KernelPath::Scalar)
    }

    /// The fastest path this CPU supports.
    pub fn fastest() -> Self {
        KernelPath::ALL
            .into_iter()
            .rev()
            .find(|p| p.is_available())
            .map_or(Self::scalar(), Self)
    }

    /// Every path this CPU supports, slowest first.
    pub fn available() -> Vec<Self> {
        KernelPath::ALL
            .into_iter()
            .filter_map(|p| Self::new(p).ok())
            .collect()
    }

    /// The kernel named by `value` (a [`KERNEL_ENV`] value), or the fastest for `None`.
    pub fn from_setting(value: Option<&str>) -> Result<Self, KernelError> {
        match value {
            None => Ok(Self::fastest()),
            Some(name) => Self::new(name.parse()?),
        }
    }

    /// The kernel [`KERNEL_ENV`] asks for (the fastest when unset). Binaries call this at
    /// start-up to report a bad value as an error.
    pub fn from_env() -> Result<Self, KernelError> {
        match std::env::var(KERNEL_ENV) {
            Ok(value) => Self::from_setting(Some(&value)),
            Err(std::env::VarError::NotPresent) => Self::from_setting(None),
            Err(std::env::VarError::NotUnicode(_)) => Err(KernelError::NotUnicode),
        }
    }

    /// The process-wide default: [`Kernel::from_env`], evaluated once.
    ///
    /// # Panics
    /// If [`KERNEL_ENV`] holds a bad value (binaries check it first with
    /// [`Kernel::from_env`], so they report it as an error instead).
    pub fn selected() -> Self {
        static SELECTED: OnceLock<Result<Kernel, KernelError>> = OnceLock::new();
        match SELECTED.get_or_init(Self::from_env) {
            Ok(kernel) => *kernel,
            Err(error) => panic!("{error}"),
        }
    }

    /// The path.
    pub fn path(self) -> KernelPath {
        self.0
    }

    /// `y = bias + W x`, then `tanh` elementwise if `tanh` (see [`kernels::gemv_acc`] for the
    /// order of the terms). `W` is column-major `y.len() x x.len()`.
    ///
    /// # Panics
    /// If `bias.len() != y.len()` or `w.len() != y.len() * x.len()`.
    #[inline]
    #[allow(unsafe_code)]
    pub(super) fn affine(self, y: &mut [f32], bias: &[f32], w: &[f32], x: &[f32], tanh: bool) {
        assert_eq!(bias.len(), y.len(), "affine: bias.len() != rows");
        assert_eq!(w.len(), y.len() * x.len(), "affine: w.len() != rows * cols");
        match self.0 {
            KernelPath::Scalar => {
                y.copy_from_slice(bias);
                kernels::gemv_acc(y, w, x);
                if tanh {
                    kernels::tanh_in_place(y);
                }
            }
            // SAFETY: a `Kernel` of this path exists only if the CPU has AVX2 (`Kernel::new`).
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx2 => unsafe { avx2::affine(y, bias, w, x, tanh) },
            // SAFETY: a `Kernel` of this path exists only if the CPU has AVX-512F.
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx512 => unsafe { avx512::affine(y, bias, w, x, tanh) },
            #[cfg(not(target_arch = "x86_64"))]
            KernelPath::Avx2 | KernelPath::Avx512 => unreachable!("no SIMD kernels here"),
        }
    }

    /// `out[c] = dot(W[.., c], v)` for every column of `W` (column-major `v.len() x
    /// out.len()`), each exactly [`kernels::dot`].
    ///
    /// # Panics
    /// If `w.len() != v.len() * out.len()`.
    #[inline]
    #[allow(unsafe_code)]
    pub(super) fn dot_columns(self, out: &mut [f32], w: &[f32], v: &[f32]) {
        assert_eq!(
            w.len(),
            v.len() * out.len(),
            "dot_columns: w.len() != rows * cols"
        );
        if v.is_empty() {
            out.fill(0.0);
            return;
        }
        match self.0 {
            KernelPath::Scalar => {
                for (o, col) in out.iter_mut().zip(w.chunks_exact(v.len())) {
                    *o = kernels::dot(col, v);
                }
            }
            // SAFETY: a `Kernel` of either path exists only if the CPU has AVX2.
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx2 | KernelPath::Avx512 => unsafe { avx2::dot_columns(out, w, v) },
            #[cfg(not(target_arch = "x86_64"))]
            KernelPath::Avx2 | KernelPath::Avx512 => unreachable!("no SIMD kernels here"),
        }
    }

    /// `y[i] += a * x[i]`, as [`kernels::axpy`].
    ///
    /// # Panics
    /// If `x.len() != y.len()`.
    #[inline]
    #[allow(unsafe_code)]
    pub(super) fn axpy(self, y: &mut [f32], a: f32, x: &[f32]) {
        assert_eq!(x.len(), y.len(), "axpy: x.len() != y.len()");
        match self.0 {
            KernelPath::Scalar => kernels::axpy(y, a, x),
            // SAFETY: a `Kernel` of this path exists only if the CPU has AVX2.
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx2 => unsafe { avx2::axpy(y, a, x) },
            // SAFETY: a `Kernel` of this path exists only if the CPU has AVX-512F.
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx512 => unsafe { avx512::axpy(y, a, x) },
            #[cfg(not(target_arch = "x86_64"))]
            KernelPath::Avx2 | KernelPath::Avx512 => unreachable!("no SIMD kernels here"),
        }
    }

    /// `y[i] = s[i] + a * x[i]`, as [`kernels::axpy_into`].
    ///
    /// # Panics
    /// If `s.len()` or `x.len()` differ from `y.len()`.
    #[inline]
    #[allow(unsafe_code)]
    pub(super) fn axpy_into(self, y: &mut [f32], s: &[f32], a: f32, x: &[f32]) {
        assert_eq!(s.len(), y.len(), "axpy_into: s.len() != y.len()");
        assert_eq!(x.len(), y.len(), "axpy_into: x.len() != y.len()");
        match self.0 {
            KernelPath::Scalar => kernels::axpy_into(y, s, a, x),
            // SAFETY: a `Kernel` of this path exists only if the CPU has AVX2.
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx2 => unsafe { avx2::axpy_into(y, s, a, x) },
            // SAFETY: a `Kernel` of this path exists only if the CPU has AVX-512F.
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx512 => unsafe { avx512::axpy_into(y, s, a, x) },
            #[cfg(not(target_arch = "x86_64"))]
            KernelPath::Avx2 | KernelPath::Avx512 => unreachable!("no SIMD kernels here"),
        }
    }

    /// `W += alpha * g input^T` (column-major `g.len() x input.len()`): [`Kernel::axpy`] with
    /// `alpha * input[c]` on every column whose input is not zero, as the scalar update does.
    ///
    /// # Panics
    /// If `w.len() != g.len() * input.len()`.
    #[inline]
    #[allow(unsafe_code)]
    pub(super) fn rank1(self, w: &mut [f32], alpha: f32, input: &[f32], g: &[f32]) {
        assert_eq!(
            w.len(),
            g.len() * input.len(),
            "rank1: w.len() != rows * cols"
        );
        if g.is_empty() {
            return;
        }
        match self.0 {
            KernelPath::Scalar => {
                for (col, &xc) in w.chunks_exact_mut(g.len()).zip(input) {
                    if xc != 0.0 {
                        kernels::axpy(col, alpha * xc, g);
                    }
                }
            }
            // SAFETY: a `Kernel` of this path exists only if the CPU has AVX2.
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx2 => unsafe { avx2::rank1(w, alpha, input, g) },
            // SAFETY: a `Kernel` of this path exists only if the CPU has AVX-512F.
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx512 => unsafe { avx512::rank1(w, alpha, input, g) },
            #[cfg(not(target_arch = "x86_64"))]
            KernelPath::Avx2 | KernelPath::Avx512 => unreachable!("no SIMD kernels here"),
        }
    }

    /// `dst = src + alpha * g input^T`, every element written once: bitwise a copy of `src`
    /// followed by [`Kernel::rank1`].
    ///
    /// # Panics
    /// If `dst.len()` or `src.len()` differ from `g.len() * input.len()`.
    #[inline]
    #[allow(unsafe_code)]
    pub(super) fn rank1_into(
        self,
        dst: &mut [f32],
        src: &[f32],
        alpha: f32,
        input: &[f32],
        g: &[f32],
    ) {
        assert_eq!(
            dst.len(),
            g.len() * input.len(),
            "rank1_into: dst.len() != rows * cols"
        );
        assert_eq!(src.len(), dst.len(), "rank1_into: src.len() != dst.len()");
        if g.is_empty() {
            return;
        }
        match self.0 {
            KernelPath::Scalar => {
                let cols = dst.chunks_exact_mut(g.len()).zip(src.chunks_exact(g.len()));
                for ((col, scol), &xc) in cols.zip(input) {
                    if xc == 0.0 {
                        col.copy_from_slice(scol);
                    } else {
                        kernels::axpy_into(col, scol, alpha * xc, g);
                    }
                }
            }
            // SAFETY: a `Kernel` of this path exists only if the CPU has AVX2.
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx2 => unsafe { avx2::rank1_into(dst, src, alpha, input, g) },
            // SAFETY: a `Kernel` of this path exists only if the CPU has AVX-512F.
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx512 => unsafe { avx512::rank1_into(dst, src, alpha, input, g) },
            #[cfg(not(target_arch = "x86_64"))]
            KernelPath::Avx2 | KernelPath::Avx512 => unreachable!("no SIMD kernels here"),
        }
    }

    /// `keep[i] = rule.keep(draws[i])` and `d[i] = a[i] * keep[i]` (inverted dropout of the
    /// first hidden layer), as the scalar loops do.
    ///
    /// # Panics
    /// If the four lengths differ.
    #[inline]
    #[allow(unsafe_code)]
    pub(super) fn dropout(
        self,
        keep: &mut [f32],
        d: &mut [f32],
        a: &[f32],
        draws: &[u32],
        rule: DropoutRule,
    ) {
        let n = keep.len();
        assert!(
            d.len() == n && a.len() == n && draws.len() == n,
            "dropout: lengths differ"
        );
        // A threshold of 2^32 (p within 2^-33 of 1) drops every unit: no u32 compare says so.
        let path = if rule.threshold > u64::from(u32::MAX) {
            KernelPath::Scalar
        } else {
            self.0
        };
        match path {
            KernelPath::Scalar => {
                for (((k, d), a), &u) in keep.iter_mut().zip(d).zip(a).zip(draws) {
                    *k = rule.keep(u);
                    *d = a * *k;
                }
            }
            // SAFETY: a `Kernel` of this path exists only if the CPU has AVX2.
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx2 => unsafe { avx2::dropout(keep, d, a, draws, rule) },
            // SAFETY: a `Kernel` of this path exists only if the CPU has AVX-512F.
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx512 => unsafe { avx512::dropout(keep, d, a, draws, rule) },
            #[cfg(not(target_arch = "x86_64"))]
            KernelPath::Avx2 | KernelPath::Avx512 => unreachable!("no SIMD kernels here"),
        }
    }
}
