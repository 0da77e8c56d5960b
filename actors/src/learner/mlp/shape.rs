//! Network shape, validation, parameter layout, and the error type.

use std::ops::Range;

use serde::{Deserialize, Serialize};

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
    /// The bytes do not start with [`MLP_MAGIC`](super::MLP_MAGIC) (or are shorter than the header).
    #[error("not an MLP blob (bad magic or truncated header)")]
    BadMagic,
    /// The bytes were written by another format version.
    #[error("unsupported MLP format version {found} (expected {expected})")]
    Version {
        /// Version found in the header.
        found: u32,
        /// [`MLP_FORMAT_VERSION`](super::MLP_FORMAT_VERSION).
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
    pub(super) fn check_params(&self, params_len: usize) -> Result<(), MlpError> {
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
