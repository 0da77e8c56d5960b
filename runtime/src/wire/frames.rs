//! Camera frames: fixed-size `#[repr(C)]` types sent zero-copy.
//!
//! Guarantees: every [`Frame`] consists of unsigned integers and arrays of them only, without
//! padding, so the all-zero bit pattern is a valid frame (the iceoryx2 transport relies on this
//! to fill a frame in place in shared memory, without a stack temporary). The trait is sealed:
//! only the frame types of this module implement it. Pixels are row-major.
//!
//! [`FrameHeader::timestamp_ns`] is the capture time on the camera's clock; it orders frames and
//! ages them, it is not a latency measurement (see [`crate::transport`] for that).

use std::fmt;

use iceoryx2::prelude::ZeroCopySend;

use super::Stream;

/// Header of every frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("robrl.FrameHeader.v1")]
pub struct FrameHeader {
    /// Frame counter from 0 per camera process.
    pub seq: u64,
    /// Capture time in nanoseconds of the publisher's monotonic clock.
    pub timestamp_ns: u64,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for super::DepthFrame {}
    impl Sealed for super::RgbFrame {}
}

/// A fixed-size camera frame (sealed; see the module guarantees).
pub trait Frame:
    ZeroCopySend + iceoryx2::prelude::IceoryxSend + fmt::Debug + Send + Sync + 'static + sealed::Sealed
{
    /// The stream it travels on.
    const STREAM: Stream;
    /// Width in pixels.
    const WIDTH: u32;
    /// Height in pixels.
    const HEIGHT: u32;

    /// Its header.
    fn header(&self) -> &FrameHeader;

    /// Its header, to fill.
    fn header_mut(&mut self) -> &mut FrameHeader;

    /// An all-zero frame on the heap with its width and height set.
    fn boxed_zeroed() -> Box<Self>;
}

// The camera geometry has one source: the pure cores that render and read the frames.
pub use robrl_actors::camera::{DEPTH_HEIGHT, DEPTH_WIDTH, RGB_CHANNELS, RGB_HEIGHT, RGB_WIDTH};

/// A depth frame: 160x120 distances in millimetres, 0 for an invalid pixel.
#[derive(Clone, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("robrl.DepthFrame160x120.v1")]
pub struct DepthFrame {
    /// Header.
    pub header: FrameHeader,
    /// Row-major depth in mm (`depth_mm[y * 160 + x]`).
    pub depth_mm: [u16; DEPTH_WIDTH * DEPTH_HEIGHT],
}

impl DepthFrame {
    /// Depth at `(x, y)`, `None` outside the frame.
    pub fn at(&self, x: usize, y: usize) -> Option<u16> {
        (x < DEPTH_WIDTH && y < DEPTH_HEIGHT).then(|| self.depth_mm[y * DEPTH_WIDTH + x])
    }
}

impl fmt::Debug for DepthFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("DepthFrame")
            .field("header", &self.header)
            .finish_non_exhaustive()
    }
}

impl Frame for DepthFrame {
    const STREAM: Stream = Stream::DepthFrame;
    const WIDTH: u32 = DEPTH_WIDTH as u32;
    const HEIGHT: u32 = DEPTH_HEIGHT as u32;

    fn header(&self) -> &FrameHeader {
        &self.header
    }

    fn header_mut(&mut self) -> &mut FrameHeader {
        &mut self.header
    }

    fn boxed_zeroed() -> Box<Self> {
        Box::new(DepthFrame {
            header: FrameHeader {
                width: Self::WIDTH,
                height: Self::HEIGHT,
                ..FrameHeader::default()
            },
            depth_mm: [0; DEPTH_WIDTH * DEPTH_HEIGHT],
        })
    }
}

const _: () = assert!(RGB_CHANNELS == 3, "RgbFrame interleaves 3 bytes per pixel");

/// An RGB frame: 320x240 pixels, 3 interleaved bytes (R, G, B) each.
#[derive(Clone, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("robrl.RgbFrame320x240.v1")]
pub struct RgbFrame {
    /// Header.
    pub header: FrameHeader,
    /// Row-major pixels (`rgb[(y * 320 + x) * 3 + c]`).
    pub rgb: [u8; RGB_WIDTH * RGB_HEIGHT * 3],
}

impl RgbFrame {
    /// The `[r, g, b]` pixel at `(x, y)`, `None` outside the frame.
    pub fn at(&self, x: usize, y: usize) -> Option<[u8; 3]> {
        (x < RGB_WIDTH && y < RGB_HEIGHT).then(|| {
            let i = (y * RGB_WIDTH + x) * 3;
            [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
        })
    }
}

impl fmt::Debug for RgbFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("RgbFrame")
            .field("header", &self.header)
            .finish_non_exhaustive()
    }
}

impl Frame for RgbFrame {
    const STREAM: Stream = Stream::RgbFrame;
    const WIDTH: u32 = RGB_WIDTH as u32;
    const HEIGHT: u32 = RGB_HEIGHT as u32;

    fn header(&self) -> &FrameHeader {
        &self.header
    }

    fn header_mut(&mut self) -> &mut FrameHeader {
        &mut self.header
    }

    fn boxed_zeroed() -> Box<Self> {
        Box::new(RgbFrame {
            header: FrameHeader {
                width: Self::WIDTH,
                height: Self::HEIGHT,
                ..FrameHeader::default()
            },
            rgb: [0; RGB_WIDTH * RGB_HEIGHT * 3],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_have_no_padding() {
        assert_eq!(std::mem::size_of::<FrameHeader>(), 24);
        assert_eq!(
            std::mem::size_of::<DepthFrame>(),
            24 + 2 * DEPTH_WIDTH * DEPTH_HEIGHT
        );
        assert_eq!(
            std::mem::size_of::<RgbFrame>(),
            24 + 3 * RGB_WIDTH * RGB_HEIGHT
        );
    }

    #[test]
    fn pixel_accessors_are_row_major_and_bounded() {
        let mut d = DepthFrame::boxed_zeroed();
        d.depth_mm[DEPTH_WIDTH + 2] = 700;
        assert_eq!(d.at(2, 1), Some(700));
        assert_eq!(d.at(DEPTH_WIDTH, 0), None);
        assert_eq!(d.header.width, 160);
        let mut c = RgbFrame::boxed_zeroed();
        c.rgb[(RGB_WIDTH + 1) * 3..(RGB_WIDTH + 1) * 3 + 3].copy_from_slice(&[1, 2, 3]);
        assert_eq!(c.at(1, 1), Some([1, 2, 3]));
        assert_eq!(c.at(0, RGB_HEIGHT), None);
    }
}
