//! Small fixed-size feature vectors: the agent's view of states and observations.
//!
//! Every state feature and observation feature of the tool-delivery domains is a small
//! non-negative integer (a spot, a room, a basket count, a stage, the time). A [`FeatureVec`]
//! holds up to [`MAX_FEATURES`] of them inline, so it is `Copy`, hashes and compares fast, and
//! never allocates on the planner's hot path. Unused slots are always zero, so equality and
//! hashing only see the used prefix. Decoding a longer sequence fails with [`TooManyFeatures`].

use std::fmt;

use serde::{Deserialize, Serialize};

/// Capacity of a [`FeatureVec`].
pub const MAX_FEATURES: usize = 16;

/// An inline vector of at most [`MAX_FEATURES`] small integer features (serialized as the
/// sequence of its values).
#[derive(Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(into = "Vec<u16>", try_from = "Vec<u16>")]
pub struct FeatureVec {
    len: u8,
    values: [u16; MAX_FEATURES],
}

impl FeatureVec {
    /// A vector of `len` zeros.
    ///
    /// # Panics
    /// If `len > MAX_FEATURES` (a programming error in a domain definition).
    pub fn zeros(len: usize) -> Self {
        assert!(len <= MAX_FEATURES, "at most {MAX_FEATURES} features");
        Self {
            len: len as u8,
            values: [0; MAX_FEATURES],
        }
    }

    /// A vector holding `values`.
    ///
    /// # Panics
    /// If `values.len() > MAX_FEATURES`.
    pub fn from_slice(values: &[u16]) -> Self {
        let mut v = Self::zeros(values.len());
        v.values[..values.len()].copy_from_slice(values);
        v
    }

    /// Number of features.
    pub fn len(&self) -> usize {
        usize::from(self.len)
    }

    /// `true` for a vector of no features.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The features as a slice.
    pub fn as_slice(&self) -> &[u16] {
        &self.values[..self.len()]
    }

    /// Feature `i`.
    #[inline]
    pub fn get(&self, i: usize) -> u16 {
        debug_assert!(i < self.len());
        self.values[i]
    }

    /// Sets feature `i`.
    #[inline]
    pub fn set(&mut self, i: usize, value: u16) {
        debug_assert!(i < self.len());
        self.values[i] = value;
    }
}

impl From<FeatureVec> for Vec<u16> {
    fn from(v: FeatureVec) -> Self {
        v.as_slice().to_vec()
    }
}

/// More values than a [`FeatureVec`] holds (a decoded vector from outside data).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{len} features, at most {MAX_FEATURES}")]
pub struct TooManyFeatures {
    /// Values given.
    pub len: usize,
}

impl TryFrom<Vec<u16>> for FeatureVec {
    type Error = TooManyFeatures;

    fn try_from(values: Vec<u16>) -> Result<Self, TooManyFeatures> {
        if values.len() > MAX_FEATURES {
            return Err(TooManyFeatures { len: values.len() });
        }
        Ok(FeatureVec::from_slice(&values))
    }
}

impl fmt::Debug for FeatureVec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.as_slice()).finish()
    }
}

/// One named categorical feature and its number of values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FeatureSpec {
    /// Name, for logs and encodings.
    pub name: &'static str,
    /// Values are `0..cardinality`.
    pub cardinality: u16,
}

impl FeatureSpec {
    /// A feature called `name` with values `0..cardinality`.
    pub const fn new(name: &'static str, cardinality: u16) -> Self {
        Self { name, cardinality }
    }
}
