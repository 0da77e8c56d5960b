//! `sensor_msgs/msg/Image` decoded from its ROS 2 CDR serialisation (what `ros2 bag record`
//! writes into an MCAP file with message encoding `cdr`), by hand: no ROS installation and no
//! dynamic message parser.
//!
//! The layout is plain CDR (XCDR1, the ROS 2 default): a 4-byte encapsulation header
//! (`00 00` big-endian, `00 01` little-endian, then two option bytes), then the fields in
//! declaration order, each aligned to its own size counted from the end of the header:
//! `header.stamp.sec` i32, `header.stamp.nanosec` u32, `header.frame_id` string, `height` u32,
//! `width` u32, `encoding` string, `is_bigendian` u8, `step` u32, `data` sequence<uint8>. A string
//! is a u32 length counting its terminating NUL, then its bytes and the NUL; a sequence is a
//! u32 element count, then the elements.
//!
//! Guarantees: [`decode`] is a pure function of the bytes; it never panics and never reads past
//! the end: a message cut short is [`CdrError::Truncated`], naming the field and the offset.
//! Bytes after `data` (trailing padding) are ignored.

use super::image::CameraImage;

/// Why a message is not a CDR `sensor_msgs/msg/Image`.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    /// Shorter than the encapsulation header.
    #[error("CDR message of {len} bytes: no 4-byte encapsulation header")]
    NoHeader {
        /// Bytes in the message.
        len: usize,
    },
    /// An encapsulation other than plain CDR.
    #[error(
        "CDR encapsulation {0:#06x} is not plain CDR (0x0000 big-endian or 0x0001 little-endian)"
    )]
    Encapsulation(u16),
    /// The message ends inside a field.
    #[error("truncated CDR message: {field} needs {need} bytes at offset {at}, {left} left")]
    Truncated {
        /// The field being read.
        field: &'static str,
        /// Its offset in the message (header included).
        at: usize,
        /// Bytes it needs.
        need: usize,
        /// Bytes left.
        left: usize,
    },
    /// A string without its terminating NUL, or not UTF-8.
    #[error("CDR string {field} is malformed: {reason}")]
    String {
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: &'static str,
    },
    /// A capture time before the epoch.
    #[error("header.stamp.sec = {0} is negative")]
    NegativeStamp(i32),
}

/// A bounds-checked CDR reader over one message.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
    little: bool,
}

/// The encapsulation header's length; alignment counts from its end.
const HEADER: usize = 4;

impl<'a> Cursor<'a> {
    fn take(
        &mut self,
        field: &'static str,
        align: usize,
        need: usize,
    ) -> Result<&'a [u8], CdrError> {
        let padding = (align - (self.at - HEADER) % align) % align;
        let start = self.at + padding;
        let left = self.bytes.len().saturating_sub(start);
        if left < need {
            return Err(CdrError::Truncated {
                field,
                at: start.min(self.bytes.len()),
                need,
                left,
            });
        }
        self.at = start + need;
        Ok(&self.bytes[start..start + need])
    }

    fn u32(&mut self, field: &'static str) -> Result<u32, CdrError> {
        let b: [u8; 4] = self.take(field, 4, 4)?.try_into().expect("4 bytes");
        Ok(if self.little {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }

    fn u8(&mut self, field: &'static str) -> Result<u8, CdrError> {
        Ok(self.take(field, 1, 1)?[0])
    }

    /// A sequence<uint8>: its count, then its bytes.
    fn bytes(&mut self, field: &'static str) -> Result<&'a [u8], CdrError> {
        let len = self.u32(field)? as usize;
        self.take(field, 1, len)
    }

    fn string(&mut self, field: &'static str) -> Result<String, CdrError> {
        let raw = self.bytes(field)?;
        let text = match raw.split_last() {
            None => raw,
            Some((0, text)) => text,
            Some(_) => {
                return Err(CdrError::String {
                    field,
                    reason: "no terminating NUL",
                });
            }
        };
        String::from_utf8(text.to_vec()).map_err(|_| CdrError::String {
            field,
            reason: "not UTF-8",
        })
    }
}

/// Decodes a CDR-serialised `sensor_msgs/msg/Image` (see the module doc for the layout).
pub fn decode(bytes: &[u8]) -> Result<CameraImage, CdrError> {
    if bytes.len() < HEADER {
        return Err(CdrError::NoHeader { len: bytes.len() });
    }
    let kind = u16::from_be_bytes([bytes[0], bytes[1]]);
    if kind > 1 {
        return Err(CdrError::Encapsulation(kind));
    }
    let mut c = Cursor {
        bytes,
        at: HEADER,
        little: kind == 1,
    };
    let sec = c.u32("header.stamp.sec")? as i32;
    let nanosec = c.u32("header.stamp.nanosec")?;
    let frame_id = c.string("header.frame_id")?;
    let height = c.u32("height")?;
    let width = c.u32("width")?;
    let encoding = c.string("encoding")?;
    let big_endian = c.u8("is_bigendian")? != 0;
    let step = c.u32("step")?;
    let data = c.bytes("data")?.to_vec();
    let sec = u64::try_from(sec).map_err(|_| CdrError::NegativeStamp(sec))?;
    Ok(CameraImage {
        stamp_ns: sec * 1_000_000_000 + u64::from(nanosec),
        frame_id,
        width,
        height,
        encoding,
        big_endian,
        step,
        data,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A CDR writer for the tests, independent of the reader: explicit offsets and padding.
    struct Writer {
        out: Vec<u8>,
        little: bool,
    }

    impl Writer {
        fn new(little: bool) -> Self {
            Self {
                out: vec![0, u8::from(little), 0, 0],
                little,
            }
        }
        fn pad(&mut self, align: usize) {
            while (self.out.len() - 4) % align != 0 {
                self.out.push(0xAA);
            }
        }
        fn u32(&mut self, v: u32) {
            self.pad(4);
            let b = if self.little {
                v.to_le_bytes()
            } else {
                v.to_be_bytes()
            };
            self.out.extend_from_slice(&b);
        }
        fn string(&mut self, s: &str) {
            self.u32(s.len() as u32 + 1);
            self.out.extend_from_slice(s.as_bytes());
            self.out.push(0);
        }
    }

    fn image(little: bool, frame_id: &str, encoding: &str, data: &[u8]) -> Vec<u8> {
        let mut w = Writer::new(little);
        w.u32(1_700_000_000);
        w.u32(250);
        w.string(frame_id);
        w.u32(2);
        w.u32(3);
        w.string(encoding);
        w.out.push(u8::from(!little));
        w.u32(6);
        w.u32(data.len() as u32);
        w.out.extend_from_slice(data);
        w.out
    }

    #[test]
    fn both_byte_orders_decode_with_their_alignment() {
        let data: Vec<u8> = (0..12).collect();
        for little in [true, false] {
            // "cam" (3 + NUL) leaves `height` aligned; "camera" (6 + NUL) needs one pad byte,
            // and "mono16" then `is_bigendian` needs three before `step`.
            for frame_id in ["cam", "camera", ""] {
                let bytes = image(little, frame_id, "mono16", &data);
                let got = decode(&bytes).expect("decodes");
                assert_eq!(got.stamp_ns, 1_700_000_000_000_000_250);
                assert_eq!(got.frame_id, frame_id);
                assert_eq!((got.height, got.width, got.step), (2, 3, 6));
                assert_eq!(got.encoding, "mono16");
                assert_eq!(got.big_endian, !little);
                assert_eq!(got.data, data);
            }
        }
    }

    #[test]
    fn every_cut_is_a_truncation_naming_its_field() {
        let bytes = image(
            true,
            "camera",
            "16UC1",
            &[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12],
        );
        for len in 0..bytes.len() {
            let error = decode(&bytes[..len]).expect_err("cut short");
            match (len, &error) {
                (0..4, CdrError::NoHeader { .. }) => {}
                (_, CdrError::Truncated { .. }) if len >= 4 => {}
                _ => panic!("{len} bytes: {error:?}"),
            }
        }
        let error = decode(&bytes[..bytes.len() - 1]).unwrap_err();
        assert_eq!(
            error.to_string(),
            format!(
                "truncated CDR message: data needs 12 bytes at offset {}, 11 left",
                bytes.len() - 12
            )
        );
    }

    #[test]
    fn other_encapsulations_and_bad_strings_are_refused() {
        let mut bytes = image(true, "cam", "rgb8", &[0; 12]);
        bytes[1] = 0x03;
        assert_eq!(decode(&bytes), Err(CdrError::Encapsulation(0x0003)));
        let mut bytes = image(true, "cam", "rgb8", &[0; 12]);
        bytes[4 + 8 + 4 + 3] = b'!';
        assert!(matches!(
            decode(&bytes),
            Err(CdrError::String {
                field: "header.frame_id",
                ..
            })
        ));
        let mut w = Writer::new(true);
        w.u32(-1i32 as u32);
        let mut bytes = w.out;
        bytes.extend_from_slice(&image(true, "", "rgb8", &[0; 12])[8..]);
        assert_eq!(decode(&bytes), Err(CdrError::NegativeStamp(-1)));
    }
}
