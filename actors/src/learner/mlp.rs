//! Dropout MLP used for the learned transition and observation networks (docs/spec.md section 4).
//!
//! # Architecture
//!
//! `input -> hidden tanh -> dropout(p) -> hidden tanh -> hidden tanh -> output`, `f32`, with
//! `hidden` defaulting to [`DEFAULT_HIDDEN`] (128) and `p` to [`DEFAULT_DROPOUT`] (0.1). The output
//! is the concatenation of several categorical heads (one softmax block per head, sizes
//! [`MlpShape::heads`]); the loss of a sample is the sum over heads of the cross-entropy of its
//! target class. Training is plain SGD (no momentum): single-sample ([`Mlp::sgd_step`]) or
//! full-batch with the mean gradient over the batch ([`Mlp::train_full_batch_epoch`]).
//!
//! `tanh` is evaluated with a pure-Rust rational approximation (absolute error < 1e-6, no libm
//! call), which makes results independent of the platform's math library and is ~15x faster
//! than `f32::tanh`.
//!
//! # Dropout is always active
//!
//! There is no "eval mode": every forward pass (inference, sampling, training) draws a fresh
//! inverted-dropout mask from the caller's RNG. Unit `i` of the first hidden layer is dropped iff
//! its 32-bit draw `u < round(p * 2^32)`, kept units are scaled by `1 / (1 - p)`. The draws come
//! from `RngCore::next_u64`, two units per call (low 32 bits for the even unit, high 32 bits for
//! the odd one): `ceil(hidden / 2)` calls per forward pass. With `p == 0` nothing is drawn.
//! [`MlpRef::sample`] then draws exactly one `rng.random::<f32>()` per head, in head order, and
//! inverts the head's softmax CDF. A batch pass draws the masks of its samples in sample order,
//! so it consumes the RNG exactly like the same samples fed one at a time.
//!
//! # Determinism
//!
//! Nothing here reads a global RNG, a clock or the environment: for a given shape, parameter
//! vector, input and RNG state, every function returns bitwise-identical results (and leaves the
//! RNG in the same state) on every run of the same build on the same machine. The single-sample
//! paths use fixed-order loops (no FMA contraction; only `exp`/`ln` in the softmax come from the
//! platform's libm), and their results do not depend on the kernel path (below). The batch
//! paths use nalgebra's gemm
//! (matrixmultiply), whose kernel is chosen at run time from the CPU features, so between
//! different CPUs batch results may differ in the last bits.
//!
//! # Kernel paths
//!
//! The single-sample passes (forward, backward, SGD steps in place and into another buffer) run
//! on one of three kernel paths ([`KernelPath`]): `scalar` (portable loops, SSE2 on x86-64),
//! `avx2` and `avx512` (`#[target_feature]` functions in `simd/`). The forward layers keep their
//! rows in registers over all columns (AVX-512: a 128-wide layer in 8 zmm; AVX2: 64-row blocks
//! of 8 ymm, what 16 registers hold without spills; masked tails), load the bias straight into
//! them, prefetch the weights 16 columns ahead and apply `tanh` before the store; the dropout
//! keep factors and `a1 * keep` are one vector pass over the serial draws; the backward dots run
//! 8 columns at once (each in its own 8-lane register) and the rank-1 updates one layer per
//! call. The batch paths (prior training) do not use them. A [`Scratch`] carries its
//! [`Kernel`]; by default the fastest this CPU has ([`Kernel::selected`]), or the one named by
//! the environment variable `ROBRL_KERNEL` (`scalar|avx2|avx512`, read once; a bad or
//! unsupported value is an error, never a silent fallback), or any available one through
//! [`Scratch::with_kernel`] (benchmarks, tests).
//!
//! Bitwise guarantee: all paths do the same IEEE operations in the same order for every output
//! element (separate multiply and add, never FMA; `y[r]` receives its terms `x[c] * W[r, c]` one
//! at a time in increasing `c`, skipping columns with `x[c] == 0`; `tanh` with the same clamp,
//! polynomial steps and shortcut; the dot's 8 interleaved partial sums reduced in the same
//! order; the dropout rule's unsigned compare), so every logit, sample, loss, gradient and
//! updated parameter is bitwise the same on every path, and the RNG is used identically. The one thing left open is which NaN a NaN result carries
//! (IEEE 754 lets the operand order of a commutative add pick it, and the compiler may swap
//! operands in the scalar code): a NaN on one path is a NaN on all. `kernel_tests` checks all
//! of this on every path the CPU has.
//!
//! # Parameter layout
//!
//! All parameters of one network live in ONE contiguous `[f32]` (see [`MlpShape::layout`]).
//! With `I = input`, `H = hidden`, `O = sum(heads)`, layer `l` maps `fan_in_l -> fan_out_l`
//! (`I -> H`, `H -> H`, `H -> H`, `H -> O`) and is stored as its weight matrix (`fan_out x fan_in`,
//! column-major: `W[r, c]` at `weight + r + c * fan_out`) immediately followed by its bias
//! (`fan_out` values). Layers follow each other without padding:
//!
//! | block | offset                 | length |
//! |-------|------------------------|--------|
//! | `W1`  | `0`                    | `H*I`  |
//! | `b1`  | `H*I`                  | `H`    |
//! | `W2`  | `H*I + H`              | `H*H`  |
//! | `b2`  | `H*I + H + H*H`        | `H`    |
//! | `W3`  | `H*I + 2H + H*H`       | `H*H`  |
//! | `b3`  | `H*I + 2H + 2*H*H`     | `H`    |
//! | `W4`  | `H*I + 3H + 2*H*H`     | `O*H`  |
//! | `b4`  | `H*I + 3H + 2*H*H + O*H` | `O`  |
//!
//! Total [`MlpShape::num_params`] `= H*(I + 2H + O + 3) + O`. Gradients ([`Mlp::loss_and_grad`],
//! [`MlpRef::accumulate_grad`]) use the same layout. Inference only needs a borrowed slice
//! ([`MlpRef`]), so weights can live in a shared arena and be used in place; [`MlpMut`] trains a
//! borrowed slice in place.
//!
//! Init ([`Mlp::new`]): in layout order, every weight and bias of layer `l` is drawn uniformly in
//! `[-1/sqrt(fan_in_l), 1/sqrt(fan_in_l))` with `rng.random_range`.
//!
//! Batch inputs are `n * input` values, sample-major (sample `j` at `xs[j*I..(j+1)*I]`); batch
//! targets are `n * heads.len()` class indices, sample-major.

mod batch;
mod codec;
#[cfg(test)]
mod kernel_tests;
mod kernels;
mod shape;
mod simd;
mod single;
#[cfg(test)]
mod tests;

use rand::Rng;
use serde::Serialize;

pub use batch::BatchScratch;
pub use codec::{MLP_FORMAT_VERSION, MLP_MAGIC};
pub use shape::{
    DEFAULT_DROPOUT, DEFAULT_HIDDEN, LayerLayout, MAX_HEAD_SIZE, MlpError, MlpLayout, MlpShape,
    NUM_LAYERS,
};
pub use simd::{KERNEL_ENV, Kernel, KernelError, KernelPath};
pub use single::Scratch;

/// An owned network: its shape and its flat parameter vector (`params.len() == num_params()`).
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
#[serde(try_from = "codec::RawMlp")]
pub struct Mlp {
    shape: MlpShape,
    params: Vec<f32>,
}

/// A borrowed, read-only network: the inference API on a parameter slice (e.g. in an arena).
#[derive(Clone, Copy, Debug)]
pub struct MlpRef<'a> {
    shape: &'a MlpShape,
    params: &'a [f32],
}

/// A borrowed, mutable network: trains a parameter slice in place.
#[derive(Debug)]
pub struct MlpMut<'a> {
    shape: &'a MlpShape,
    params: &'a mut [f32],
}

impl Mlp {
    /// A freshly initialised network (see the module doc for the init distribution and order).
    pub fn new<R: Rng + ?Sized>(shape: MlpShape, rng: &mut R) -> Result<Self, MlpError> {
        shape.validate()?;
        let mut params = Vec::with_capacity(shape.num_params());
        for l in shape.layout().layers {
            let bound = 1.0 / (l.fan_in as f32).sqrt();
            params.extend(
                (0..l.fan_in * l.fan_out + l.fan_out).map(|_| rng.random_range(-bound..bound)),
            );
        }
        debug_assert_eq!(params.len(), shape.num_params());
        Ok(Self { shape, params })
    }

    /// Wraps an existing parameter vector, checking the shape and the length.
    pub fn from_parts(shape: MlpShape, params: Vec<f32>) -> Result<Self, MlpError> {
        shape.check_params(params.len())?;
        Ok(Self { shape, params })
    }

    /// Splits into shape and parameters.
    pub fn into_parts(self) -> (MlpShape, Vec<f32>) {
        (self.shape, self.params)
    }

    /// The shape.
    pub fn shape(&self) -> &MlpShape {
        &self.shape
    }

    /// The flat parameters (layout in the module doc).
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// The flat parameters, mutable (the length cannot change).
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// Read-only borrowed view.
    pub fn as_ref(&self) -> MlpRef<'_> {
        MlpRef {
            shape: &self.shape,
            params: &self.params,
        }
    }

    /// Mutable borrowed view.
    pub fn as_mut(&mut self) -> MlpMut<'_> {
        MlpMut {
            shape: &self.shape,
            params: &mut self.params,
        }
    }

    /// See [`MlpRef::forward`].
    pub fn forward<'s, R: Rng + ?Sized>(
        &self,
        x: &[f32],
        rng: &mut R,
        scratch: &'s mut Scratch,
    ) -> &'s [f32] {
        self.as_ref().forward(x, rng, scratch)
    }

    /// See [`MlpRef::sample`].
    pub fn sample<R: Rng + ?Sized>(
        &self,
        x: &[f32],
        rng: &mut R,
        scratch: &mut Scratch,
        out: &mut [u8],
    ) {
        self.as_ref().sample(x, rng, scratch, out);
    }

    /// See [`MlpRef::log_prob`].
    pub fn log_prob<R: Rng + ?Sized>(
        &self,
        x: &[f32],
        targets: &[u8],
        rng: &mut R,
        scratch: &mut Scratch,
    ) -> f32 {
        self.as_ref().log_prob(x, targets, rng, scratch)
    }

    /// See [`MlpMut::sgd_step`].
    pub fn sgd_step<R: Rng + ?Sized>(
        &mut self,
        x: &[f32],
        targets: &[u8],
        lr: f32,
        rng: &mut R,
        scratch: &mut Scratch,
    ) -> f32 {
        self.as_mut().sgd_step(x, targets, lr, rng, scratch)
    }

    /// See [`MlpMut::train_full_batch_epoch`].
    pub fn train_full_batch_epoch<R: Rng + ?Sized>(
        &mut self,
        xs: &[f32],
        targets: &[u8],
        lr: f32,
        rng: &mut R,
        batch: &mut BatchScratch,
    ) -> f32 {
        self.as_mut()
            .train_full_batch_epoch(xs, targets, lr, rng, batch)
    }

    /// See [`MlpRef::loss_and_grad`].
    pub fn loss_and_grad<R: Rng + ?Sized>(
        &self,
        xs: &[f32],
        targets: &[u8],
        rng: &mut R,
        batch: &mut BatchScratch,
    ) -> (f32, Vec<f32>) {
        self.as_ref().loss_and_grad(xs, targets, rng, batch)
    }
}

impl<'a> MlpRef<'a> {
    /// Borrows `params` as a network of `shape`, checking the shape and the length.
    pub fn new(shape: &'a MlpShape, params: &'a [f32]) -> Result<Self, MlpError> {
        shape.check_params(params.len())?;
        Ok(Self { shape, params })
    }

    /// Borrows `params` as a network of `shape`, a shape the caller validated once before (a
    /// set store's or a belief arena's layout): only the parameter count is checked, so the
    /// planner's borrow at every simulated step skips re-validating the shape.
    ///
    /// # Panics
    /// If `params.len() != shape.num_params()` (debug builds also validate the shape).
    pub fn of_valid(shape: &'a MlpShape, params: &'a [f32]) -> Self {
        debug_assert!(shape.validate().is_ok(), "of_valid on an invalid shape");
        assert_eq!(
            params.len(),
            shape.num_params(),
            "the parameters of a network of this shape"
        );
        Self { shape, params }
    }

    /// The shape.
    pub fn shape(&self) -> &'a MlpShape {
        self.shape
    }

    /// The flat parameters.
    pub fn params(&self) -> &'a [f32] {
        self.params
    }

    /// One forward pass with a fresh dropout mask; returns the `sum(heads)` logits (valid until
    /// the next use of `scratch`). Does not allocate once `scratch` has the right size.
    ///
    /// # Panics
    /// If `x.len() != shape.input`.
    pub fn forward<'s, R: Rng + ?Sized>(
        &self,
        x: &[f32],
        rng: &mut R,
        scratch: &'s mut Scratch,
    ) -> &'s [f32] {
        single::forward(self.shape, self.params, x, rng, scratch);
        &scratch.logits
    }

    /// Forward pass, then one class per head sampled from its softmax (one `random::<f32>()`
    /// per head) into `out`. Does not allocate once `scratch` has the right size.
    ///
    /// # Panics
    /// If `x.len() != shape.input` or `out.len() != shape.heads.len()`.
    pub fn sample<R: Rng + ?Sized>(
        &self,
        x: &[f32],
        rng: &mut R,
        scratch: &mut Scratch,
        out: &mut [u8],
    ) {
        assert_eq!(
            out.len(),
            self.shape.heads.len(),
            "sample: out.len() != number of heads"
        );
        single::forward(self.shape, self.params, x, rng, scratch);
        single::sample_heads(
            &self.shape.heads,
            &scratch.logits,
            &mut scratch.probs,
            rng,
            out,
        );
    }

    /// Forward pass, then `sum over heads of ln softmax(logits)[target]` (<= 0).
    ///
    /// # Panics
    /// If the lengths do not match the shape or a target is out of its head's range.
    pub fn log_prob<R: Rng + ?Sized>(
        &self,
        x: &[f32],
        targets: &[u8],
        rng: &mut R,
        scratch: &mut Scratch,
    ) -> f32 {
        single::check_targets(&self.shape.heads, targets);
        single::forward(self.shape, self.params, x, rng, scratch);
        single::log_prob_of_last(&self.shape.heads, targets, scratch)
    }

    /// Single sample: forward (fresh mask), backward, then `grad += scale * d loss / d params`
    /// (flat layout). Returns the loss. With `scale = 1/n` over `n` calls this reproduces
    /// [`MlpRef::loss_and_grad`] on the same samples and RNG stream (up to rounding).
    ///
    /// # Panics
    /// If the lengths do not match the shape or a target is out of its head's range.
    pub fn accumulate_grad<R: Rng + ?Sized>(
        &self,
        x: &[f32],
        targets: &[u8],
        scale: f32,
        rng: &mut R,
        scratch: &mut Scratch,
        grad: &mut [f32],
    ) -> f32 {
        assert_eq!(
            grad.len(),
            self.params.len(),
            "accumulate_grad: grad.len() != num_params"
        );
        let loss = single::forward_backward(self.shape, self.params, x, targets, rng, scratch);
        single::apply(self.shape, grad, scale, x, scratch);
        loss
    }

    /// One plain SGD step on one sample written into `dst` instead of in place: forward with a
    /// fresh mask, backward, `dst = params - lr * grad`, every element of `dst` written once
    /// (whatever it held before). Bitwise what copying the parameters and [`MlpMut::sgd_step`]
    /// give, with the same RNG use: the copy-on-write clone fused with its step. Returns the
    /// sample's loss. Does not allocate once `scratch` has the right size.
    ///
    /// # Panics
    /// If `dst.len() != num_params`, the lengths do not match the shape or a target is out of
    /// its head's range.
    pub fn sgd_step_into<R: Rng + ?Sized>(
        &self,
        x: &[f32],
        targets: &[u8],
        lr: f32,
        rng: &mut R,
        scratch: &mut Scratch,
        dst: &mut [f32],
    ) -> f32 {
        assert_eq!(
            dst.len(),
            self.params.len(),
            "sgd_step_into: dst.len() != num_params"
        );
        let loss = single::forward_backward(self.shape, self.params, x, targets, rng, scratch);
        single::apply_into(self.shape, self.params, dst, -lr, x, scratch);
        loss
    }

    /// Full batch (`n = xs.len() / input` samples, per-sample masks): returns the mean loss and
    /// its gradient (flat layout). `n == 0` gives `(0, zeros)`.
    ///
    /// # Panics
    /// If `xs.len()` is not a multiple of `input`, `targets.len() != n * heads.len()` or a target
    /// is out of its head's range.
    pub fn loss_and_grad<R: Rng + ?Sized>(
        &self,
        xs: &[f32],
        targets: &[u8],
        rng: &mut R,
        batch: &mut BatchScratch,
    ) -> (f32, Vec<f32>) {
        let mut grad = vec![0.0; self.params.len()];
        let n = batch::check_batch(self.shape, xs, targets);
        if n == 0 {
            return (0.0, grad);
        }
        let loss = batch::forward_backward(self.shape, self.params, xs, targets, n, rng, batch);
        batch::apply(self.shape, &mut grad, 1.0, 0.0, xs, n, batch);
        (loss, grad)
    }
}

impl<'a> MlpMut<'a> {
    /// Borrows `params` mutably as a network of `shape`, checking the shape and the length.
    pub fn new(shape: &'a MlpShape, params: &'a mut [f32]) -> Result<Self, MlpError> {
        shape.check_params(params.len())?;
        Ok(Self { shape, params })
    }

    /// Read-only view.
    pub fn as_ref(&self) -> MlpRef<'_> {
        MlpRef {
            shape: self.shape,
            params: self.params,
        }
    }

    /// One plain SGD step on one sample: forward with a fresh mask, backward, `params -= lr *
    /// grad`. Returns the sample's loss before the step. Does not allocate once `scratch` has the
    /// right size.
    ///
    /// # Panics
    /// If the lengths do not match the shape or a target is out of its head's range.
    pub fn sgd_step<R: Rng + ?Sized>(
        &mut self,
        x: &[f32],
        targets: &[u8],
        lr: f32,
        rng: &mut R,
        scratch: &mut Scratch,
    ) -> f32 {
        let loss = single::forward_backward(self.shape, self.params, x, targets, rng, scratch);
        single::apply(self.shape, self.params, -lr, x, scratch);
        loss
    }

    /// One full-batch gradient-descent epoch: forward over all `n` samples (per-sample masks),
    /// mean gradient, `params -= lr * grad`. Returns the mean loss before the step (`0` and no
    /// change for `n == 0`). Reuses `batch`'s buffers (no allocation after the first call with
    /// the largest `n`).
    ///
    /// # Panics
    /// As [`MlpRef::loss_and_grad`].
    pub fn train_full_batch_epoch<R: Rng + ?Sized>(
        &mut self,
        xs: &[f32],
        targets: &[u8],
        lr: f32,
        rng: &mut R,
        batch: &mut BatchScratch,
    ) -> f32 {
        let n = batch::check_batch(self.shape, xs, targets);
        if n == 0 {
            return 0.0;
        }
        let loss = batch::forward_backward(self.shape, self.params, xs, targets, n, rng, batch);
        batch::apply(self.shape, self.params, -lr, 1.0, xs, n, batch);
        loss
    }
}
