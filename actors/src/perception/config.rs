//! The perception settings the runtime config deserializes (`[perception.depth]` and
//! `[perception.table]`), validated once into checked values with errors naming the bad field.
//!
//! Step counter (`StepCounterConfig`):
//!
//! | Name | Default | Meaning | Range |
//! |---|---|---|---|
//! | `width`, `height` | 160, 120 | depth image size (pixels) | > 0 |
//! | `enter_mm` | 700 | near when `min_near_pixels` valid pixels are nearer | > 0 |
//! | `exit_mm` | 1000 | clear again when fewer are nearer (hysteresis) | > `enter_mm` |
//! | `min_near_pixels` | 60 | pixels making a near frame (robust minimum) | 1..=region |
//! | `edge_margin_px` | 20 | columns ignored at each edge (passers-by) | leaves >= 2 columns |
//! | `max_range_mm` | 8000 | farther non-zero pixels are out of range | > `exit_mm` |
//! | `max_invalid_fraction` | 0.5 | more invalid pixels: garbage | [0, 1] |
//! | `max_out_of_range_fraction` | 0.05 | more out-of-range pixels: garbage | [0, 1] |
//! | `max_mean_roughness_mm` | 400 | larger mean neighbour step: garbage | > 0 |
//! | `stream.max_blind_ns` | 250 ms | longest blindness that cannot hide an approach | > 0 |
//! | `stream.frozen_after_frames` | 5 | identical frames reported as frozen | >= 1 |
//!
//! Table detector (`TableDetectorConfig`):
//!
//! | Name | Default | Meaning | Range |
//! |---|---|---|---|
//! | `empty_reflectance` | calibrated | mean reflectance of an empty slot | finite |
//! | `tool_reflectance` | calibrated, 5 tools | mean reflectance, slot with tool `i` | 1 per tool |
//! | `max_distance` | 0.07 | farthest a slot may be from its reference | > 0 |
//! | `min_margin` | 0.02 | lead of the nearest reference over the next | >= 0 |
//! | `min_card_contrast` | 40 | white minus black level of the card, per channel | > 0 |
//! | `max_patch_sd` | 15 | level deviation inside a card patch | > 0 |
//! | `max_white_level` | 250 | above it the white patch saturates | [0, 255] |
//! | `confirm_frames` | 3 | agreeing frames before the stable reading changes | >= 1 |
//! | `stream` | as above | stream monitoring | |

use serde::{Deserialize, Serialize};

use super::stream::StreamConfig;
use super::{ConfigError, require};
use crate::camera::{DEPTH_HEIGHT, DEPTH_WIDTH};

/// Settings of the step counter (the `[perception.depth]` table of the runtime config).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StepCounterConfig {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// A human is near when `min_near_pixels` valid pixels are nearer than this (mm).
    pub enter_mm: u16,
    /// A near human is gone when fewer than `min_near_pixels` valid pixels are nearer than this.
    pub exit_mm: u16,
    /// How many near pixels make a near frame (robustness against isolated outliers).
    pub min_near_pixels: u32,
    /// Columns ignored at each edge of the image (passers-by).
    pub edge_margin_px: usize,
    /// Farthest valid depth; farther non-zero pixels are out of range (mm).
    pub max_range_mm: u16,
    /// A frame with a larger fraction of invalid pixels is garbage.
    pub max_invalid_fraction: f32,
    /// A frame with a larger fraction of out-of-range pixels is garbage.
    pub max_out_of_range_fraction: f32,
    /// A frame whose mean depth step between horizontal neighbours is larger is garbage (mm).
    pub max_mean_roughness_mm: f32,
    /// Stream monitoring.
    pub stream: StreamConfig,
}

impl Default for StepCounterConfig {
    fn default() -> Self {
        Self {
            width: DEPTH_WIDTH,
            height: DEPTH_HEIGHT,
            enter_mm: 700,
            exit_mm: 1000,
            min_near_pixels: 60,
            edge_margin_px: 20,
            max_range_mm: 8000,
            max_invalid_fraction: 0.5,
            max_out_of_range_fraction: 0.05,
            max_mean_roughness_mm: 400.0,
            stream: StreamConfig::default(),
        }
    }
}

impl StepCounterConfig {
    /// Checks every range, naming the first bad field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        require(
            self.width > 0 && self.height > 0,
            "width",
            self.width,
            "image must be non-empty",
        )?;
        require(
            2 * self.edge_margin_px + 2 <= self.width,
            "edge_margin_px",
            self.edge_margin_px,
            "must leave at least 2 columns",
        )?;
        require(self.enter_mm > 0, "enter_mm", self.enter_mm, "must be > 0")?;
        require(
            self.exit_mm > self.enter_mm,
            "exit_mm",
            self.exit_mm,
            "must be > enter_mm (hysteresis)",
        )?;
        require(
            self.max_range_mm > self.exit_mm,
            "max_range_mm",
            self.max_range_mm,
            "must be > exit_mm",
        )?;
        let region = (self.width - 2 * self.edge_margin_px) * self.height;
        require(
            self.min_near_pixels >= 1 && (self.min_near_pixels as usize) <= region,
            "min_near_pixels",
            self.min_near_pixels,
            "must be in 1..=pixels of the counting region",
        )?;
        for (field, value) in [
            ("max_invalid_fraction", self.max_invalid_fraction),
            ("max_out_of_range_fraction", self.max_out_of_range_fraction),
        ] {
            require(
                (0.0..=1.0).contains(&value),
                field,
                value,
                "must be in [0, 1]",
            )?;
        }
        require(
            self.max_mean_roughness_mm > 0.0,
            "max_mean_roughness_mm",
            self.max_mean_roughness_mm,
            "must be > 0",
        )?;
        self.stream.validate()
    }
}

/// Settings of the table detector (the `[perception.table]` table of the runtime config).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TableDetectorConfig {
    /// Mean reflectance of an empty slot.
    pub empty_reflectance: [f32; 3],
    /// Mean reflectance of a slot holding tool `i`, per tool.
    pub tool_reflectance: Vec<[f32; 3]>,
    /// Largest distance (Euclidean, reflectance units) from a slot to its reference.
    pub max_distance: f32,
    /// Smallest lead of the nearest reference over the second nearest.
    pub min_margin: f32,
    /// Smallest white-minus-black level per channel of the calibration card.
    pub min_card_contrast: f32,
    /// Largest standard deviation of levels inside a calibration patch.
    pub max_patch_sd: f32,
    /// Largest mean level of the white patch (above it the sensor saturates).
    pub max_white_level: f32,
    /// Consecutive agreeing frames before the stable reading changes.
    pub confirm_frames: u32,
    /// Stream monitoring.
    pub stream: StreamConfig,
}

impl Default for TableDetectorConfig {
    /// The references of the simulated workspace's tools (calibrated with
    /// [`super::reflectance::calibrate`] on a clean frame; a test checks they still agree).
    fn default() -> Self {
        Self {
            empty_reflectance: [0.300, 0.320, 0.360],
            tool_reflectance: vec![
                [0.519, 0.311, 0.228],
                [0.582, 0.510, 0.381],
                [0.570, 0.506, 0.174],
                [0.248, 0.307, 0.501],
                [0.237, 0.406, 0.290],
            ],
            max_distance: 0.07,
            min_margin: 0.02,
            min_card_contrast: 40.0,
            max_patch_sd: 15.0,
            max_white_level: 250.0,
            confirm_frames: 3,
            stream: StreamConfig::default(),
        }
    }
}

impl TableDetectorConfig {
    /// Checks every range for a table of `n_tools` tool types, naming the first bad field.
    pub fn validate(&self, n_tools: usize) -> Result<(), ConfigError> {
        require(
            self.tool_reflectance.len() >= n_tools,
            "tool_reflectance",
            self.tool_reflectance.len(),
            "needs one reference per tool type",
        )?;
        let finite = |r: &[f32; 3]| r.iter().all(|v| v.is_finite());
        require(
            finite(&self.empty_reflectance) && self.tool_reflectance.iter().all(finite),
            "tool_reflectance",
            "non-finite",
            "references must be finite",
        )?;
        require(
            self.max_distance > 0.0,
            "max_distance",
            self.max_distance,
            "must be > 0",
        )?;
        require(
            self.min_margin >= 0.0,
            "min_margin",
            self.min_margin,
            "must be >= 0",
        )?;
        require(
            self.min_card_contrast > 0.0,
            "min_card_contrast",
            self.min_card_contrast,
            "must be > 0",
        )?;
        require(
            self.max_patch_sd > 0.0,
            "max_patch_sd",
            self.max_patch_sd,
            "must be > 0",
        )?;
        require(
            (0.0..=255.0).contains(&self.max_white_level),
            "max_white_level",
            self.max_white_level,
            "must be in [0, 255]",
        )?;
        require(
            self.confirm_frames >= 1,
            "confirm_frames",
            self.confirm_frames,
            "must be >= 1",
        )?;
        self.stream.validate()
    }
}
