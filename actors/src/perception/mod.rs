//! Perception cores: camera frames in, the perceived parts of the observation out.
//!
//! - [`config`]: the validated settings of both detectors (the runtime config's tables).
//! - [`reflectance`]: slot statistics normalized against the calibration strip; calibration.
//! - [`stream`]: per-camera stream health (stale and repeated frames, frozen camera, frame
//!   gaps, no frames) shared by both detectors.
//! - [`steps`]: [`StepCounter`], each human's working step `w_step` from the depth camera.
//! - [`table`]: [`TableDetector`], which tools are on the table (`t_table`) from the RGB camera.
//! - [`table_error`]: [`TableError`], why a table frame gives no reading (both of the above).
//! - [`observation`]: [`ObservationAssembler`], the domain's observation vector from `w_step`,
//!   `t_table`, the robot's coordinates and the tracked basket `t_carry`.
//!
//! Frames come in as plain slices with the wire layout (row-major `u16` millimetres for depth,
//! interleaved `u8` RGB), so the runtime passes a zero-copy frame's pixel array in place. No core
//! allocates per frame. A perception failure (no frames, garbage, a frozen camera) shows in the
//! cores' health and in the events they return for the shell to log, and turns the affected
//! count or reading into an error: it never silently becomes a wrong observation.

pub mod config;
pub mod observation;
pub mod reflectance;
pub mod steps;
pub mod stream;
pub mod table;
pub mod table_error;

pub use config::{StepCounterConfig, TableDetectorConfig};
pub use observation::{
    AssemblyError, HumanOrder, ObservationAssembler, ObservationLayout, StepPerception,
};
pub use reflectance::{Calibration, calibrate};
pub use steps::{Approach, CountFault, DepthGarbage, DepthVerdict, StepCountError, StepCounter};
pub use stream::{BlindCause, FrameMeta, StreamConfig, StreamFault, StreamHealth, StreamStats};
pub use table::{TableDetector, TableReading, TableVerdict};
pub use table_error::TableError;

/// A configuration value out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("perception config: {field} = {value} is invalid: {reason}")]
pub struct ConfigError {
    /// The field, as named in the config file.
    pub field: &'static str,
    /// Its value.
    pub value: String,
    /// What is expected.
    pub reason: &'static str,
}

pub(crate) fn require(
    ok: bool,
    field: &'static str,
    value: impl ToString,
    reason: &'static str,
) -> Result<(), ConfigError> {
    if ok {
        Ok(())
    } else {
        Err(ConfigError {
            field,
            value: value.to_string(),
            reason,
        })
    }
}
