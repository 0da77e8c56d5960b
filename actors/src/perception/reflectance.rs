//! Slot statistics of the table image, normalized against the calibration strip in the same
//! frame, and the calibration that measures a detector's references.
//!
//! Guarantee: a frame whose calibration strip is unusable (patches not uniform, too little
//! contrast, saturated) yields no statistics at all.

use super::config::TableDetectorConfig;
use super::table_error::TableError;
use crate::camera::table::{BLACK_PATCH, BLACK_REFLECTANCE, WHITE_PATCHES, WHITE_REFLECTANCE};
use crate::camera::{
    MAX_SLOTS, PixelRect, RGB_BYTES, RGB_CHANNELS, RGB_HEIGHT, RGB_WIDTH, SlotContent, TableLayout,
    TableScene,
};

/// Mean and largest per-channel standard deviation of the levels in `rect`.
fn patch_stats(rgb: &[u8], rect: PixelRect) -> ([f32; 3], f32) {
    let mut sum = [0u64; 3];
    let mut sum_sq = [0u64; 3];
    for y in usize::from(rect.y0)..usize::from(rect.y1) {
        let row = &rgb[(y * RGB_WIDTH + usize::from(rect.x0)) * RGB_CHANNELS
            ..(y * RGB_WIDTH + usize::from(rect.x1)) * RGB_CHANNELS];
        for pixel in row.chunks_exact(RGB_CHANNELS) {
            for c in 0..RGB_CHANNELS {
                let v = u64::from(pixel[c]);
                sum[c] += v;
                sum_sq[c] += v * v;
            }
        }
    }
    let n = f64::from(u32::from(rect.x1 - rect.x0) * u32::from(rect.y1 - rect.y0)).max(1.0);
    let mean = sum.map(|s| s as f64 / n);
    let sd = (0..3)
        .map(|c| (sum_sq[c] as f64 / n - mean[c] * mean[c]).max(0.0).sqrt())
        .fold(0.0f64, f64::max);
    (mean.map(|m| m as f32), sd as f32)
}

/// Mean of the levels in `rect`, per channel.
fn patch_mean(rgb: &[u8], rect: PixelRect) -> [f32; 3] {
    let mut sum = [0u32; 3];
    for y in usize::from(rect.y0)..usize::from(rect.y1) {
        let row = &rgb[(y * RGB_WIDTH + usize::from(rect.x0)) * RGB_CHANNELS
            ..(y * RGB_WIDTH + usize::from(rect.x1)) * RGB_CHANNELS];
        for pixel in row.chunks_exact(RGB_CHANNELS) {
            sum[0] += u32::from(pixel[0]);
            sum[1] += u32::from(pixel[1]);
            sum[2] += u32::from(pixel[2]);
        }
    }
    let n = (u32::from(rect.x1 - rect.x0) * u32::from(rect.y1 - rect.y0)).max(1) as f32;
    sum.map(|s| s as f32 / n)
}

/// The part of a slot whose statistics are taken (inset against small misalignments).
fn statistic_rect(slot: PixelRect) -> PixelRect {
    PixelRect {
        x0: slot.x0 + 2,
        y0: slot.y0 + 2,
        x1: slot.x1 - 2,
        y1: slot.y1 - 2,
    }
}

/// Euclidean distance of two reflectances.
pub(crate) fn distance(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f32>().sqrt()
}

/// Normalized mean reflectance of every slot, after checking the frame and its card.
pub(crate) fn slot_reflectances(
    config: &TableDetectorConfig,
    layout: &TableLayout,
    width: usize,
    height: usize,
    rgb: &[u8],
) -> Result<[[f32; 3]; MAX_SLOTS], TableError> {
    if width != RGB_WIDTH || height != RGB_HEIGHT || rgb.len() != RGB_BYTES {
        return Err(TableError::Geometry {
            width,
            height,
            len: rgb.len(),
        });
    }
    let (left, left_sd) = patch_stats(rgb, WHITE_PATCHES[0]);
    let (right, right_sd) = patch_stats(rgb, WHITE_PATCHES[1]);
    let (black, black_sd) = patch_stats(rgb, BLACK_PATCH);
    let sd = left_sd.max(right_sd).max(black_sd);
    let usable = sd <= config.max_patch_sd
        && [left, right].iter().all(|white| {
            (0..3).all(|c| {
                white[c] - black[c] >= config.min_card_contrast
                    && white[c] <= config.max_white_level
            })
        });
    if !usable {
        return Err(TableError::Card {
            white: [0, 1, 2].map(|c| left[c].min(right[c])),
            black,
            sd,
        });
    }
    let centre = |rect: PixelRect| f32::from(rect.x0 + rect.x1) / 2.0;
    let (x_left, x_right) = (centre(WHITE_PATCHES[0]), centre(WHITE_PATCHES[1]));
    let mut out = [[0.0f32; 3]; MAX_SLOTS];
    for (slot, r) in out.iter_mut().enumerate().take(layout.n_slots()) {
        let rect = statistic_rect(layout.slot_rect(slot));
        let mean = patch_mean(rgb, rect);
        // The white level under this slot's lighting, interpolated along the strip.
        let along = (centre(rect) - x_left) / (x_right - x_left);
        let white = [0, 1, 2].map(|c| left[c] + along * (right[c] - left[c]));
        for c in 0..3 {
            r[c] = BLACK_REFLECTANCE
                + (mean[c] - black[c]) / (white[c] - black[c])
                    * (WHITE_REFLECTANCE - BLACK_REFLECTANCE);
        }
    }
    Ok(out)
}

/// References measured on a clean frame of a known scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// Mean reflectance of the empty slots, `None` when the scene has none.
    pub empty: Option<[f32; 3]>,
    /// Mean reflectance of the slots holding tool `i`, `None` for a tool the scene lacks.
    pub tools: Vec<Option<[f32; 3]>>,
}

/// Measures the mean normalized reflectance of each kind of slot content in a clean frame
/// `rgb` of the known `scene` (the card checks of `config` apply).
pub fn calibrate(
    config: &TableDetectorConfig,
    layout: &TableLayout,
    rgb: &[u8],
    scene: &TableScene,
) -> Result<Calibration, TableError> {
    let reflectances = slot_reflectances(config, layout, RGB_WIDTH, RGB_HEIGHT, rgb)?;
    let mut sums = vec![([0.0f32; 3], 0u32); layout.n_tools() + 1];
    for (content, reflectance) in scene.slots.iter().zip(&reflectances).take(layout.n_slots()) {
        let k = match content {
            SlotContent::Empty => 0,
            SlotContent::Tool(t) => usize::from(*t) + 1,
        };
        if let Some((sum, n)) = sums.get_mut(k) {
            for c in 0..3 {
                sum[c] += reflectance[c];
            }
            *n += 1;
        }
    }
    let mean = |(sum, n): ([f32; 3], u32)| (n > 0).then(|| sum.map(|s| s / n as f32));
    Ok(Calibration {
        empty: mean(sums[0]),
        tools: sums[1..].iter().map(|&s| mean(s)).collect(),
    })
}
