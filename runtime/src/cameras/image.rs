//! A camera image as a recording holds it (a ROS 2 `sensor_msgs/msg/Image` or robrl's
//! `foxglove.RawImage`), and its conversion into what perception consumes: row-major `u16`
//! millimetres (0 = invalid) for the depth camera, interleaved `rgb8` for the table camera.
//!
//! | Camera | Encoding | Conversion |
//! |---|---|---|
//! | depth | `16UC1` | millimetres as they are (`is_bigendian` honoured) |
//! | depth | `32FC1` | metres to millimetres, rounded; NaN, infinite and non-positive pixels invalid (0); beyond 65.535 m saturated |
//! | table | `rgb8` | as it is |
//! | table | `bgr8` | red and blue swapped |
//!
//! Guarantees: the conversions are pure and write every element of the caller's buffer (no
//! allocation per frame); rows may carry padding (`step` larger than a row), which is skipped;
//! an image whose size differs from the one perception is set up for, whose `data` does not
//! hold `height` rows of `step` bytes, or whose encoding is not in the table for its camera is
//! an [`ImageError`], never a converted frame.

/// A decoded camera image.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CameraImage {
    /// Capture time, ns (the message header's stamp).
    pub stamp_ns: u64,
    /// The camera's frame of reference.
    pub frame_id: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Pixel encoding (`16UC1`, `32FC1`, `rgb8`, `bgr8`, ...).
    pub encoding: String,
    /// Multi-byte pixels are big-endian.
    pub big_endian: bool,
    /// Bytes per row.
    pub step: u32,
    /// The pixels, `height` rows of `step` bytes.
    pub data: Vec<u8>,
}

/// Which camera an image is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Camera {
    /// The depth camera (step counting).
    Depth,
    /// The table camera (tool detection).
    Table,
}

impl Camera {
    /// Its name in messages.
    pub fn name(self) -> &'static str {
        match self {
            Camera::Depth => "depth",
            Camera::Table => "table",
        }
    }

    /// The encodings it takes, for messages.
    pub fn encodings(self) -> &'static str {
        match self {
            Camera::Depth => "16UC1 (mm) or 32FC1 (m)",
            Camera::Table => "rgb8 or bgr8",
        }
    }
}

/// Why an image cannot be given to perception.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    /// An encoding the camera's conversion does not take.
    #[error("unsupported encoding {encoding:?} for the {} camera (it takes {})", camera.name(), camera.encodings())]
    Encoding {
        /// The camera.
        camera: Camera,
        /// The image's encoding.
        encoding: String,
    },
    /// Another size than perception is set up for.
    #[error("a {width}x{height} image, the {} camera's perception is set up for {want_width}x{want_height}", camera.name())]
    Size {
        /// The camera.
        camera: Camera,
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
        /// Width expected.
        want_width: usize,
        /// Height expected.
        want_height: usize,
    },
    /// `data` does not hold `height` rows of `step` bytes, or a row does not fit in `step`.
    #[error("{encoding} image of {width}x{height}, step {step}: {bytes} bytes of data")]
    Data {
        /// Encoding.
        encoding: String,
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Bytes per row.
        step: u32,
        /// Bytes found.
        bytes: usize,
    },
}

impl CameraImage {
    /// Checks the size and the data, and returns the rows (without padding) of `pixel_bytes`
    /// bytes per pixel.
    fn rows(
        &self,
        camera: Camera,
        (width, height): (usize, usize),
        pixel_bytes: usize,
    ) -> Result<impl Iterator<Item = &[u8]>, ImageError> {
        if self.width as usize != width || self.height as usize != height {
            return Err(ImageError::Size {
                camera,
                width: self.width,
                height: self.height,
                want_width: width,
                want_height: height,
            });
        }
        let (step, row) = (self.step as usize, width * pixel_bytes);
        if step < row || self.data.len() != step * height {
            return Err(ImageError::Data {
                encoding: self.encoding.clone(),
                width: self.width,
                height: self.height,
                step: self.step,
                bytes: self.data.len(),
            });
        }
        Ok(self.data.chunks_exact(step.max(1)).map(move |r| &r[..row]))
    }

    /// The depth image into `out` (`out[y * width + x]`, mm, 0 invalid), checked to be
    /// `size = (width, height)`.
    pub fn depth_mm_into(&self, size: (usize, usize), out: &mut [u16]) -> Result<(), ImageError> {
        let big = self.big_endian;
        let pixels = out.chunks_exact_mut(size.0.max(1));
        match self.encoding.as_str() {
            "16UC1" => {
                for (row, px) in self.rows(Camera::Depth, size, 2)?.zip(pixels) {
                    for (b, d) in row.chunks_exact(2).zip(px) {
                        let b = [b[0], b[1]];
                        *d = if big {
                            u16::from_be_bytes(b)
                        } else {
                            u16::from_le_bytes(b)
                        };
                    }
                }
            }
            "32FC1" => {
                for (row, px) in self.rows(Camera::Depth, size, 4)?.zip(pixels) {
                    for (b, d) in row.chunks_exact(4).zip(px) {
                        let b = [b[0], b[1], b[2], b[3]];
                        let metres = if big {
                            f32::from_be_bytes(b)
                        } else {
                            f32::from_le_bytes(b)
                        };
                        *d = metres_to_mm(metres);
                    }
                }
            }
            _ => return Err(self.unsupported(Camera::Depth)),
        }
        Ok(())
    }

    /// The colour image into `out` as interleaved `rgb8`, checked to be `size`.
    pub fn rgb8_into(&self, size: (usize, usize), out: &mut [u8]) -> Result<(), ImageError> {
        let swap = match self.encoding.as_str() {
            "rgb8" => false,
            "bgr8" => true,
            _ => return Err(self.unsupported(Camera::Table)),
        };
        let pixels = out.chunks_exact_mut((size.0 * 3).max(1));
        for (row, px) in self.rows(Camera::Table, size, 3)?.zip(pixels) {
            px.copy_from_slice(row);
            if swap {
                for p in px.chunks_exact_mut(3) {
                    p.swap(0, 2);
                }
            }
        }
        Ok(())
    }

    fn unsupported(&self, camera: Camera) -> ImageError {
        ImageError::Encoding {
            camera,
            encoding: self.encoding.clone(),
        }
    }
}

/// A depth in metres as millimetres (0: invalid).
fn metres_to_mm(metres: f32) -> u16 {
    if metres.is_finite() && metres > 0.0 {
        // `as` saturates: beyond 65.535 m is u16::MAX, out of any range.
        (metres * 1000.0).round() as u16
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(encoding: &str, width: u32, height: u32, step: u32, data: Vec<u8>) -> CameraImage {
        CameraImage {
            stamp_ns: 5,
            frame_id: "cam".into(),
            width,
            height,
            encoding: encoding.into(),
            big_endian: false,
            step,
            data,
        }
    }

    #[test]
    fn depth_in_millimetres_and_metres_give_the_same_frame() {
        let mm: [u16; 4] = [0, 700, 1234, 8000];
        let le = image(
            "16UC1",
            2,
            2,
            4,
            mm.iter().flat_map(|d| d.to_le_bytes()).collect(),
        );
        let mut out = [9u16; 4];
        le.depth_mm_into((2, 2), &mut out).unwrap();
        assert_eq!(out, mm);
        let mut be = le.clone();
        be.big_endian = true;
        be.data = mm.iter().flat_map(|d| d.to_be_bytes()).collect();
        be.depth_mm_into((2, 2), &mut out).unwrap();
        assert_eq!(out, mm);
        // 32FC1 with a padded row of 12 bytes: NaN is invalid, 70 m saturates.
        let metres = [[f32::NAN, 0.7], [1.2344, 70.0]];
        let data = metres
            .iter()
            .flat_map(|row| {
                row.iter()
                    .flat_map(|m| m.to_le_bytes())
                    .chain([0xEE; 4])
                    .collect::<Vec<u8>>()
            })
            .collect();
        image("32FC1", 2, 2, 12, data)
            .depth_mm_into((2, 2), &mut out)
            .unwrap();
        assert_eq!(out, [0, 700, 1234, u16::MAX]);
    }

    #[test]
    fn bgr_is_swapped_into_rgb() {
        let mut out = [0u8; 6];
        image("rgb8", 2, 1, 6, vec![1, 2, 3, 4, 5, 6])
            .rgb8_into((2, 1), &mut out)
            .unwrap();
        assert_eq!(out, [1, 2, 3, 4, 5, 6]);
        image("bgr8", 2, 1, 6, vec![1, 2, 3, 4, 5, 6])
            .rgb8_into((2, 1), &mut out)
            .unwrap();
        assert_eq!(out, [3, 2, 1, 6, 5, 4]);
    }

    #[test]
    fn other_encodings_sizes_and_short_data_are_errors() {
        let mut out = [0u16; 4];
        let yuv = image("yuv422", 2, 2, 4, vec![0; 8]);
        assert_eq!(
            yuv.depth_mm_into((2, 2), &mut out).unwrap_err().to_string(),
            "unsupported encoding \"yuv422\" for the depth camera (it takes 16UC1 (mm) or 32FC1 (m))"
        );
        let rgb = image("rgb8", 2, 2, 6, vec![0; 12]);
        assert!(matches!(
            rgb.depth_mm_into((2, 2), &mut out),
            Err(ImageError::Encoding { .. })
        ));
        assert!(matches!(
            image("16UC1", 2, 2, 4, vec![0; 8]).rgb8_into((2, 2), &mut [0; 12]),
            Err(ImageError::Encoding {
                camera: Camera::Table,
                ..
            })
        ));
        let big = image("16UC1", 4, 1, 8, vec![0; 8]);
        assert!(matches!(
            big.depth_mm_into((2, 2), &mut out),
            Err(ImageError::Size { .. })
        ));
        for (step, len) in [(4, 7), (3, 6)] {
            let short = image("16UC1", 2, 2, step, vec![0; len]);
            assert!(matches!(
                short.depth_mm_into((2, 2), &mut out),
                Err(ImageError::Data { .. })
            ));
        }
    }
}
