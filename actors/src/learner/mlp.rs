//! Dropout MLP used for the learned transition and observation networks (SPEC section 4).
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
//! paths use fixed-order scalar loops and are also reproducible across machines; the batch paths
//! use nalgebra's gemm (matrixmultiply), whose kernel is chosen at run time from the CPU features,
//! so they may differ in the last bits between CPUs.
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
mod kernels;
mod single;
#[cfg(test)]
mod tests;

use std::ops::Range;

use rand::Rng;
use serde::{Deserialize, Serialize};

pub use batch::BatchScratch;
pub use single::Scratch;

/// Version of the [`Mlp::to_bytes`] format; [`Mlp::from_bytes`] rejects any other.
pub const MLP_FORMAT_VERSION: u32 = 1;
/// Magic prefix of the [`Mlp::to_bytes`] format.
pub const MLP_MAGIC: [u8; 4] = *b"RMLP";
/// Default hidden width.
pub const DEFAULT_HIDDEN: usize = 128;
/// Default dropout rate.
pub const DEFAULT_DROPOUT: f32 = 0.1;
/// Largest allowed head size (class indices are `u8`).
pub const MAX_HEAD_SIZE: usize = 256;
/// Number of affine layers.
pub const NUM_LAYERS: usize = 4;

/// Errors of shape validation, construction and (de)serialization.
#[derive(Debug, thiserror::Error)]
pub enum MlpError {
    /// The shape is unusable (zero sizes, bad head size, bad dropout rate, overflow).
    #[error("invalid MLP shape: {0}")]
    InvalidShape(String),
    /// The parameter vector does not have `shape.num_params()` entries.
    #[error("MLP parameter count mismatch: shape needs {expected}, got {actual}")]
    ParamCount {
        /// `shape.num_params()`.
        expected: usize,
        /// Length of the given parameter vector.
        actual: usize,
    },
    /// A decoded parameter is NaN or infinite.
    #[error("MLP parameter {index} is not finite")]
    NonFinite {
        /// Index into the flat parameter vector.
        index: usize,
    },
    /// The bytes do not start with [`MLP_MAGIC`] (or are shorter than the header).
    #[error("not an MLP blob (bad magic or truncated header)")]
    BadMagic,
    /// The bytes were written by another format version.
    #[error("unsupported MLP format version {found} (expected {expected})")]
    Version {
        /// Version found in the header.
        found: u32,
        /// [`MLP_FORMAT_VERSION`].
        expected: u32,
    },
    /// The MessagePack body could not be decoded (truncated or corrupt).
    #[error("MLP decode failed: {0}")]
    Decode(#[from] rmp_serde::decode::Error),
    /// The MessagePack body could not be encoded.
    #[error("MLP encode failed: {0}")]
    Encode(#[from] rmp_serde::encode::Error),
    /// Bytes left over after the body.
    #[error("{0} trailing bytes after the MLP body")]
    TrailingBytes(usize),
}

/// Shape of a network: sizes and dropout rate. Validate with [`MlpShape::validate`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MlpShape {
    /// Input width `I`.
    pub input: usize,
    /// Hidden width `H` (all three hidden layers).
    pub hidden: usize,
    /// Sizes of the categorical output heads, each in `1..=MAX_HEAD_SIZE`.
    pub heads: Vec<usize>,
    /// Dropout rate after the first hidden layer, in `[0, 1)`.
    pub dropout: f32,
}

/// Where one affine layer lives in the flat parameter vector.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LayerLayout {
    /// Input width of the layer (columns of `W`).
    pub fan_in: usize,
    /// Output width of the layer (rows of `W`).
    pub fan_out: usize,
    /// Offset of `W` (column-major, `fan_out x fan_in`).
    pub weight: usize,
    /// Offset of the bias (`fan_out` values), `weight + fan_in * fan_out`.
    pub bias: usize,
}

impl LayerLayout {
    /// Index range of the weight matrix.
    pub fn weight_range(&self) -> Range<usize> {
        self.weight..self.bias
    }
    /// Index range of the bias.
    pub fn bias_range(&self) -> Range<usize> {
        self.bias..self.end()
    }
    /// One past the last parameter of the layer.
    pub fn end(&self) -> usize {
        self.bias + self.fan_out
    }
}

/// Offsets of the four layers, in order (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MlpLayout {
    /// `[input->hidden, hidden->hidden, hidden->hidden, hidden->output]`.
    pub layers: [LayerLayout; NUM_LAYERS],
}

impl MlpShape {
    /// Shape with the default hidden width and dropout rate.
    pub fn new(input: usize, heads: Vec<usize>) -> Self {
        Self {
            input,
            hidden: DEFAULT_HIDDEN,
            heads,
            dropout: DEFAULT_DROPOUT,
        }
    }

    /// Output width `O = sum(heads)` (saturating).
    pub fn output(&self) -> usize {
        self.heads.iter().fold(0usize, |a, &h| a.saturating_add(h))
    }

    /// Number of parameters `H*(I + 2H + O + 3) + O` (saturating: an absurd shape never panics).
    pub fn num_params(&self) -> usize {
        self.checked_num_params().unwrap_or(usize::MAX)
    }

    fn checked_num_params(&self) -> Option<usize> {
        let h = self.hidden;
        let o = self
            .heads
            .iter()
            .try_fold(0usize, |a, &k| a.checked_add(k))?;
        let inner = self
            .input
            .checked_add(h.checked_mul(2)?)?
            .checked_add(o)?
            .checked_add(3)?;
        h.checked_mul(inner)?.checked_add(o)
    }

    /// Layer offsets (meaningful for a valid shape).
    pub fn layout(&self) -> MlpLayout {
        let (i, h, o) = (self.input, self.hidden, self.output());
        let mut start = 0usize;
        let mut layer = |fan_in: usize, fan_out: usize| {
            let weight = start;
            let bias = weight.saturating_add(fan_in.saturating_mul(fan_out));
            let l = LayerLayout {
                fan_in,
                fan_out,
                weight,
                bias,
            };
            start = l.bias.saturating_add(fan_out);
            l
        };
        MlpLayout {
            layers: [layer(i, h), layer(h, h), layer(h, h), layer(h, o)],
        }
    }

    /// Checks that the shape is usable: `input >= 1`, `hidden >= 1`, at least one head, every
    /// head in `1..=MAX_HEAD_SIZE`, `dropout` finite in `[0, 1)`, parameter count fits `usize`.
    pub fn validate(&self) -> Result<(), MlpError> {
        let bad = |m: String| Err(MlpError::InvalidShape(m));
        if self.input == 0 {
            return bad("input width is 0".into());
        }
        if self.hidden == 0 {
            return bad("hidden width is 0".into());
        }
        if self.heads.is_empty() {
            return bad("no output heads".into());
        }
        if let Some(&k) = self.heads.iter().find(|&&k| k == 0 || k > MAX_HEAD_SIZE) {
            return bad(format!("head size {k} not in 1..={MAX_HEAD_SIZE}"));
        }
        if !(self.dropout.is_finite() && (0.0..1.0).contains(&self.dropout)) {
            return bad(format!("dropout rate {} not in [0, 1)", self.dropout));
        }
        if self.checked_num_params().is_none() {
            return bad("parameter count overflows".into());
        }
        Ok(())
    }

    /// Checks the shape and that `params_len == self.num_params()`.
    fn check_params(&self, params_len: usize) -> Result<(), MlpError> {
        self.validate()?;
        let expected = self.num_params();
        if params_len != expected {
            return Err(MlpError::ParamCount {
                expected,
                actual: params_len,
            });
        }
        Ok(())
    }
}

/// An owned network: its shape and its flat parameter vector (`params.len() == num_params()`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawMlp")]
pub struct Mlp {
    shape: MlpShape,
    params: Vec<f32>,
}

/// Unvalidated serde image of [`Mlp`].
#[derive(Deserialize)]
struct RawMlp {
    shape: MlpShape,
    params: Vec<f32>,
}

impl TryFrom<RawMlp> for Mlp {
    type Error = MlpError;
    fn try_from(raw: RawMlp) -> Result<Self, MlpError> {
        Mlp::from_parts(raw.shape, raw.params)
    }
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

    /// Serialises as `MLP_MAGIC ++ MLP_FORMAT_VERSION (u32 little-endian) ++ MessagePack(self)`.
    pub fn to_bytes(&self) -> Result<Vec<u8>, MlpError> {
        let mut out = Vec::with_capacity(8 + 5 * self.params.len() + 64);
        out.extend_from_slice(&MLP_MAGIC);
        out.extend_from_slice(&MLP_FORMAT_VERSION.to_le_bytes());
        rmp_serde::encode::write(&mut out, self)?;
        Ok(out)
    }

    /// Inverse of [`Mlp::to_bytes`]. Checks the magic, the version, the shape, the parameter
    /// count, that every parameter is finite and that no bytes are left over. Never panics.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, MlpError> {
        let (magic, rest) = bytes.split_at_checked(4).ok_or(MlpError::BadMagic)?;
        if magic != MLP_MAGIC {
            return Err(MlpError::BadMagic);
        }
        let (version, body) = rest.split_at_checked(4).ok_or(MlpError::BadMagic)?;
        let found = u32::from_le_bytes([version[0], version[1], version[2], version[3]]);
        if found != MLP_FORMAT_VERSION {
            return Err(MlpError::Version {
                found,
                expected: MLP_FORMAT_VERSION,
            });
        }
        let mut de = rmp_serde::Deserializer::new(body);
        let raw = RawMlp::deserialize(&mut de)?;
        let left = de.into_inner().len();
        if left != 0 {
            return Err(MlpError::TrailingBytes(left));
        }
        let mlp = Mlp::from_parts(raw.shape, raw.params)?;
        if let Some(index) = mlp.params.iter().position(|p| !p.is_finite()) {
            return Err(MlpError::NonFinite { index });
        }
        Ok(mlp)
    }
}

impl<'a> MlpRef<'a> {
    /// Borrows `params` as a network of `shape`, checking the shape and the length.
    pub fn new(shape: &'a MlpShape, params: &'a [f32]) -> Result<Self, MlpError> {
        shape.check_params(params.len())?;
        Ok(Self { shape, params })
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
