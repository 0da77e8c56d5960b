//! Parameter sets, checked once (linfa's `check()` style): each set has an unchecked form whose
//! `check()` returns the checked type or a [`ParamError`] naming the field.
//!
//! Guarantees:
//! - every range of a parameter that the command line and the robot config share is written
//!   here, once: [`PlannerParams`], [`BeliefParams`], [`PriorParams`] and [`RunParams`] (the
//!   world itself is [`crate::domain::WorldParams`]); the config-only sets (`[world]`,
//!   `[supervisor]`, `[actors]`, `[perception]`) are checked in `config` with the helpers of
//!   this module, so they report the same [`Problem`]s;
//! - a [`ParamError`] names its [`Field`], which knows both its config key
//!   (`planner.deadline_ms`) and its command-line flag (`--deadline-ms`), so the config loader
//!   and the CLI each report it in their own terms with the same reason.

mod episodes;
mod field;
mod sets;

use std::path::Path;

pub use episodes::{BadEpisodes, Episodes};
pub use field::Field;
pub use sets::{
    BeliefParams, CheckedRun, DEFAULT_TOOLS, MAX_DEADLINE_MS, MAX_EPISODES, MAX_HIDDEN, MAX_TREES,
    PlannerParams, PlannerSettings, PriorParams, RunParams, check_world, resolve_truth,
};

use crate::domain::{DomainKind, WorldError};
use crate::names::UnknownName;

/// A parameter out of its range: which one and why.
#[derive(Debug, PartialEq, thiserror::Error)]
#[error("{field}: {problem}")]
pub struct ParamError {
    /// The parameter.
    pub field: Field,
    /// What is wrong with it (kept out of `source()`: the message already shows it).
    pub problem: Problem,
}

impl ParamError {
    /// An error about `field`.
    pub fn new(field: Field, problem: impl Into<Problem>) -> Self {
        Self {
            field,
            problem: problem.into(),
        }
    }
}

/// A number as given (an `f32` is shown as written, not widened).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Number {
    /// A 32-bit float.
    F32(f32),
    /// A 64-bit float.
    F64(f64),
}

impl std::fmt::Display for Number {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Number::F32(v) => write!(f, "{v}"),
            Number::F64(v) => write!(f, "{v}"),
        }
    }
}

/// What is wrong with a parameter; the texts are the ones the config and the CLI print.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum Problem {
    /// Below its minimum.
    #[error("must be >= {min} (got {got})")]
    Below {
        /// The minimum.
        min: u64,
        /// The value.
        got: u64,
    },
    /// Above its maximum.
    #[error("must be <= {max} (got {got})")]
    Above {
        /// The maximum.
        max: u64,
        /// The value.
        got: u64,
    },
    /// Below another parameter's value.
    #[error("must be >= {min} (got {got}) (and >= {other})")]
    BelowOther {
        /// The other parameter's value.
        min: u64,
        /// The value.
        got: u64,
        /// The other parameter.
        other: Field,
    },
    /// A count that does not fit the machine's `usize`.
    #[error("too large (got {0})")]
    TooLarge(u64),
    /// Zero, negative, infinite or NaN.
    #[error("must be > 0 and finite (got {0})")]
    NotPositive(Number),
    /// Negative, infinite or NaN.
    #[error("must be >= 0 and finite (got {0})")]
    Negative(Number),
    /// A positive float above its maximum.
    #[error("must be <= {max} (got {got})")]
    AboveFloat {
        /// The maximum.
        max: f64,
        /// The value.
        got: f64,
    },
    /// A rate outside `[0, 1)`.
    #[error("must be in [0, 1) (got {0})")]
    NotARate(Number),
    /// An empty path.
    #[error("must not be empty")]
    Empty,
    /// Not a socket address.
    #[error("must be IP:PORT, e.g. 127.0.0.1:8765 (got {0:?})")]
    NotAnAddress(String),
    /// A name no value has.
    #[error(transparent)]
    Unknown(#[from] UnknownName),
    /// The world cannot be built.
    #[error(transparent)]
    World(#[from] WorldError),
    /// A tool order whose length is not the task's number of tools.
    #[error(
        "{} has {} tools, run.tools is {tools}: give --tools {} to change the task",
        comma_list(truth), truth.len(), truth.len()
    )]
    TruthNotTools {
        /// The order as given.
        truth: Vec<u32>,
        /// The task's number of tools.
        tools: u64,
    },
    /// A setting of one domain given for another.
    #[error("does not apply to domain {}", domain.name())]
    NotForDomain {
        /// The run's domain.
        domain: DomainKind,
    },
    /// A list with a name twice.
    #[error("'{0}' given twice")]
    Twice(String),
    /// An empty list of actors.
    #[error("must name at least one actor")]
    NoActors,
    /// Perception observations without the perception actor.
    #[error("must include 'perception' when world.observations = \"perception\"")]
    PerceptionMissing,
    /// The perception actor without camera frames to read.
    #[error("'perception' needs world.observations = \"perception\" (it is \"ground-truth\")")]
    PerceptionWithoutFrames,
    /// A heartbeat timeout that a planning step can exceed.
    #[error(
        "must exceed planner.deadline_ms ({deadline_ms}), or a planning step looks like a hang (got {got})"
    )]
    HeartbeatWithinDeadline {
        /// The planning deadline.
        deadline_ms: u64,
        /// The value.
        got: u64,
    },
    /// A no-progress bound that a hang can reach first.
    #[error(
        "must exceed supervisor.heartbeat_timeout_ms ({heartbeat_ms}), or a hang looks like a stall (got {got} s)"
    )]
    ProgressWithinHeartbeat {
        /// The heartbeat timeout.
        heartbeat_ms: u64,
        /// The value.
        got: u64,
    },
    /// A perception core's own check failed.
    #[error(transparent)]
    Perception(#[from] robrl_actors::perception::ConfigError),
    /// The depth stream's blind span is shorter than the pause between two steps' frames.
    #[error(
        "stream.max_blind_ns = {max_blind_ns} must exceed the {pause_ns} ns between two steps' frames at world.camera_fps = {camera_fps}"
    )]
    BlindSpanTooShort {
        /// The configured span.
        max_blind_ns: u64,
        /// The pause between two steps' bursts.
        pause_ns: u64,
        /// The frame rate.
        camera_fps: u32,
    },
}

/// `0,2,1`.
fn comma_list(values: &[u32]) -> String {
    values
        .iter()
        .map(u32::to_string)
        .collect::<Vec<_>>()
        .join(",")
}

/// An OTD-only setting (`given`: set by the user) refused on any other domain.
pub fn otd_only(field: Field, domain: DomainKind, given: bool) -> Result<(), ParamError> {
    if given && domain != DomainKind::Otd {
        Err(ParamError::new(field, Problem::NotForDomain { domain }))
    } else {
        Ok(())
    }
}

/// `value` if it lies in `min..=max`.
pub fn within(field: Field, value: u64, min: u64, max: u64) -> Result<u64, ParamError> {
    if value < min {
        Err(ParamError::new(field, Problem::Below { min, got: value }))
    } else if value > max {
        Err(ParamError::new(field, Problem::Above { max, got: value }))
    } else {
        Ok(value)
    }
}

/// `value` if it is at least one.
pub fn at_least_one(field: Field, value: u64) -> Result<u64, ParamError> {
    within(field, value, 1, u64::MAX)
}

/// A count of at least one, as a `usize`.
pub fn count(field: Field, value: u64) -> Result<usize, ParamError> {
    let value = at_least_one(field, value)?;
    usize::try_from(value).map_err(|_| ParamError::new(field, Problem::TooLarge(value)))
}

/// `value` if it is positive and finite.
pub fn positive_finite(field: Field, value: f64) -> Result<f64, ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ParamError::new(
            field,
            Problem::NotPositive(Number::F64(value)),
        ))
    }
}

/// `path` if it is not empty.
pub fn non_empty(field: Field, path: &Path) -> Result<(), ParamError> {
    if path.as_os_str().is_empty() {
        Err(ParamError::new(field, Problem::Empty))
    } else {
        Ok(())
    }
}

#[cfg(test)]
mod tests;
