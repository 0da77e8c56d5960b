//! The cameras' image geometry: image sizes, the layout of the caller-owned pixel buffers, and
//! pixel rectangles (regions of an image: the depth camera's blobs and objects, the table's
//! slots and calibration patches).
//!
//! Guarantee: buffers are row-major, `depth_mm[y * DEPTH_WIDTH + x]` and
//! `rgb[(y * RGB_WIDTH + x) * RGB_CHANNELS + c]`; runtime/src/wire/frames.rs (`DEPTH_WIDTH`,
//! `DEPTH_HEIGHT`, `RGB_WIDTH`, `RGB_HEIGHT`, 3 interleaved bytes per RGB pixel) must agree with
//! these constants.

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

/// `Ok` when a buffer of `actual` elements holds an image of `expected` elements.
pub(crate) fn check_len(actual: usize, expected: usize) -> Result<(), BufferSizeError> {
    if actual == expected {
        Ok(())
    } else {
        Err(BufferSizeError { expected, actual })
    }
}

/// An axis-aligned pixel rectangle, `x0..x1` by `y0..y1` (ends exclusive, clipped to the image).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelRect {
    /// First column.
    pub x0: u16,
    /// First row.
    pub y0: u16,
    /// One past the last column.
    pub x1: u16,
    /// One past the last row.
    pub y1: u16,
}

impl PixelRect {
    /// Whether pixel `(x, y)` lies inside.
    pub(crate) fn contains(&self, x: usize, y: usize) -> bool {
        (usize::from(self.x0)..usize::from(self.x1)).contains(&x)
            && (usize::from(self.y0)..usize::from(self.y1)).contains(&y)
    }
}
