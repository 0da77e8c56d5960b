//! Why a domain cannot be built from user input (a tool order, speeds, an observation accuracy):
//! the one error type of every domain constructor.

use crate::workspace::MAX_TOOLS;

/// Errors building a domain from user input.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DomainError {
    /// The order is not a permutation of `0..n_tools`.
    #[error("order {0:?} is not a permutation of 0..{1}")]
    NotAPermutation(Vec<u32>, usize),
    /// Unsupported number of tools.
    #[error("number of tools must be in 1..={MAX_TOOLS}, got {0}")]
    ToolCount(usize),
    /// Not two speeds, or a speed outside the speed set.
    #[error("speeds {0:?} must be two values from {1:?}")]
    Speeds(Vec<u32>, Vec<u32>),
    /// An OTD stage duration outside `1..=MAX_STAGE_DURATION`.
    #[error("stage duration must be in 1..={max}, got {0}", max = crate::otd::MAX_STAGE_DURATION)]
    StageDuration(u32),
    /// `p_correct` outside `[0, 1]`.
    #[error("p_correct must be in [0, 1], got {0}")]
    Probability(f64),
}
