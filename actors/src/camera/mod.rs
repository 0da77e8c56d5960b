//! Synthetic cameras of the simulated workspace: what the Turtlebot's depth camera and Fetch's
//! head camera would see, rendered into caller-owned pixel buffers.
//!
//! - [`depth`]: the depth image in front of the Turtlebot ([`DepthScene`] -> `u16` millimetres).
//! - [`table`]: the RGB image of the tool table ([`TableScene`] -> interleaved `u8` RGB).
//! - [`noise`]: the seeded sensor and nuisance models both renderers share.
//! - [`sequence`]: a seeded scenario generator producing scenes with their ground truth
//!   (approaches per human, table contents per frame) and nuisances (sensor noise, invalid
//!   pixels, illumination changes, dropped and repeated frames, passers-by at the image edge,
//!   garbage frames, a frozen camera).
//! - [`schedule`]: the simulated cameras' frame schedule (capture slots of each macro step's
//!   burst, the pause between two steps' bursts).
//!
//! Guarantees: rendering is a pure function of the scene, the nuisance settings and the injected
//! generator (same seed, same pixels); it writes every pixel of the output buffer and never
//! allocates per frame. Buffers are row-major with exactly the layout of the zero-copy wire
//! frames, so a renderer can fill a frame's pixel array in place.

pub mod depth;
pub mod noise;
pub mod schedule;
pub mod sequence;
pub mod table;

pub use depth::{DepthScene, Edge, NearObject, PasserBy, PersonInView, PixelRect, render_depth};
pub use noise::{DepthNoise, Illumination, NuisanceConfig, RgbNoise, fill_garbage};
pub use sequence::{
    ApproachTruth, DepthDelivery, RgbDelivery, ScenarioConfig, Sequence, SequenceTick,
};
pub use table::{MAX_SLOTS, SlotContent, TableLayout, TableRenderer, TableScene, ToolKind};

// Camera geometry. runtime/src/wire/frames.rs (`DEPTH_WIDTH`, `DEPTH_HEIGHT`, `RGB_WIDTH`,
// `RGB_HEIGHT`, 3 interleaved bytes per RGB pixel) must agree with these constants.

/// Depth image width in pixels.
pub const DEPTH_WIDTH: usize = 160;
/// Depth image height in pixels.
pub const DEPTH_HEIGHT: usize = 120;
/// Pixels of one depth image (`depth_mm[y * DEPTH_WIDTH + x]`).
pub const DEPTH_PIXELS: usize = DEPTH_WIDTH * DEPTH_HEIGHT;
/// RGB image width in pixels.
pub const RGB_WIDTH: usize = 320;
/// RGB image height in pixels.
pub const RGB_HEIGHT: usize = 240;
/// Interleaved channels per RGB pixel (R, G, B).
pub const RGB_CHANNELS: usize = 3;
/// Bytes of one RGB image (`rgb[(y * RGB_WIDTH + x) * 3 + c]`).
pub const RGB_BYTES: usize = RGB_WIDTH * RGB_HEIGHT * RGB_CHANNELS;

/// Horizontal focal length of the depth camera in pixels (about 58 degrees field of view).
pub const DEPTH_FOCAL_PX: f32 = 145.0;

/// A caller's buffer does not have the size of the camera's image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("image buffer holds {actual} elements, the camera's image needs {expected}")]
pub struct BufferSizeError {
    /// Elements the image needs.
    pub expected: usize,
    /// Elements the buffer has.
    pub actual: usize,
}

pub(crate) fn check_len(actual: usize, expected: usize) -> Result<(), BufferSizeError> {
    if actual == expected {
        Ok(())
    } else {
        Err(BufferSizeError { expected, actual })
    }
}
