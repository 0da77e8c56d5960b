//! Synthetic cameras of the simulated workspace: what the Turtlebot's depth camera and Fetch's
//! head camera would see, rendered into caller-owned pixel buffers.
//!
//! - [`geometry`]: image sizes, buffer layout and [`PixelRect`], shared by every module here.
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
pub mod geometry;
pub mod noise;
pub mod schedule;
pub mod sequence;
pub mod table;

pub use depth::{DepthScene, Edge, NearObject, PasserBy, PersonInView, render_depth};
pub use geometry::{
    BufferSizeError, DEPTH_FOCAL_PX, DEPTH_HEIGHT, DEPTH_PIXELS, DEPTH_WIDTH, PixelRect, RGB_BYTES,
    RGB_CHANNELS, RGB_HEIGHT, RGB_WIDTH,
};
pub use noise::{DepthNoise, Illumination, NuisanceConfig, RgbNoise, fill_garbage};
pub use sequence::{
    ApproachTruth, DepthDelivery, RgbDelivery, ScenarioConfig, Sequence, SequenceTick,
};
pub use table::{MAX_SLOTS, SlotContent, TableLayout, TableRenderer, TableScene, ToolKind};
