//! Framing of control messages: `[version: u16 LE][kind: u8][rmp-serde body]`.
//!
//! Guarantees: [`decode`] accepts exactly the frames [`encode`] produces for the same
//! [`WIRE_VERSION`] and message type. Anything else (a short frame, another version, a message
//! of another stream, a body that does not decode, trailing bytes) is a [`WireError`], never a
//! panic; receivers count such rejections per stream and reason in [`Rejections`].
//!
//! The body uses rmp-serde's compact encoding (structs as arrays): fields are matched by
//! position, so any change to a message's fields bumps [`WIRE_VERSION`].

use std::fmt::Debug;
use std::io::Cursor;

use serde::Serialize;
use serde::de::DeserializeOwned;

use super::{Stream, WIRE_VERSION};

/// Bytes before the rmp-serde body: the version (2) and the kind (1).
pub const FRAME_HEADER_LEN: usize = 3;

/// A control message: a serde type bound to exactly one stream.
pub trait Message: Serialize + DeserializeOwned + Debug {
    /// The stream the message travels on (its kind byte on the wire).
    const STREAM: Stream;
}

/// Why a control frame was rejected.
#[derive(Debug, thiserror::Error)]
pub enum WireError {
    /// Fewer bytes than the frame header.
    #[error("a {len}-byte frame is shorter than the {FRAME_HEADER_LEN}-byte header")]
    Truncated {
        /// Bytes received.
        len: usize,
    },
    /// Produced by a process speaking another wire version.
    #[error("wire version {found}, expected {expected}")]
    Version {
        /// Version in the frame.
        found: u16,
        /// [`WIRE_VERSION`].
        expected: u16,
    },
    /// A message of another stream.
    #[error("message kind {found} where {expected} was expected")]
    Kind {
        /// Kind byte in the frame.
        found: u8,
        /// The expected stream.
        expected: Stream,
    },
    /// The body does not decode as the expected message.
    #[error("undecodable {stream} body")]
    Decode {
        /// The expected stream.
        stream: Stream,
        /// The decoder's error.
        #[source]
        source: rmp_serde::decode::Error,
    },
    /// A complete message followed by extra bytes.
    #[error("{trailing} trailing bytes after a {stream} message")]
    Trailing {
        /// The stream.
        stream: Stream,
        /// Bytes left over.
        trailing: usize,
    },
    /// The message could not be encoded (only for messages that do not fit rmp-serde's model).
    #[error("encoding a {stream} message")]
    Encode {
        /// The stream.
        stream: Stream,
        /// The encoder's error.
        #[source]
        source: rmp_serde::encode::Error,
    },
}

/// The reason of a rejection, for counting.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RejectReason {
    /// [`WireError::Truncated`].
    Truncated = 0,
    /// [`WireError::Version`].
    Version = 1,
    /// [`WireError::Kind`].
    Kind = 2,
    /// [`WireError::Decode`] or [`WireError::Trailing`].
    Decode = 3,
}

impl RejectReason {
    const COUNT: usize = 4;
}

impl WireError {
    /// How the rejection is counted.
    pub fn reason(&self) -> RejectReason {
        match self {
            WireError::Truncated { .. } => RejectReason::Truncated,
            WireError::Version { .. } => RejectReason::Version,
            WireError::Kind { .. } => RejectReason::Kind,
            WireError::Decode { .. } | WireError::Trailing { .. } | WireError::Encode { .. } => {
                RejectReason::Decode
            }
        }
    }
}

/// Rejected frames, per stream and reason.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Rejections {
    counts: [[u64; RejectReason::COUNT]; Stream::COUNT],
}

impl Rejections {
    /// Counts one rejection.
    pub fn record(&mut self, stream: Stream, error: &WireError) {
        self.counts[stream.index()][error.reason() as usize] += 1;
    }

    /// Rejections on `stream` for `reason`.
    pub fn count(&self, stream: Stream, reason: RejectReason) -> u64 {
        self.counts[stream.index()][reason as usize]
    }

    /// All rejections on `stream`.
    pub fn on(&self, stream: Stream) -> u64 {
        self.counts[stream.index()].iter().sum()
    }

    /// All rejections.
    pub fn total(&self) -> u64 {
        self.counts.iter().flatten().sum()
    }
}

/// Encodes `msg` into a fresh frame.
pub fn encode<M: Message>(msg: &M) -> Result<Vec<u8>, WireError> {
    let mut out = Vec::with_capacity(64);
    encode_into(msg, &mut out)?;
    Ok(out)
}

/// Encodes `msg` into `out` (cleared first), so a shell can reuse one buffer.
pub fn encode_into<M: Message>(msg: &M, out: &mut Vec<u8>) -> Result<(), WireError> {
    out.clear();
    out.extend_from_slice(&WIRE_VERSION.to_le_bytes());
    out.push(M::STREAM as u8);
    rmp_serde::encode::write(out, msg).map_err(|source| WireError::Encode {
        stream: M::STREAM,
        source,
    })
}

/// The version of a frame, if it has a header.
pub fn frame_version(bytes: &[u8]) -> Option<u16> {
    match bytes {
        [lo, hi, ..] => Some(u16::from_le_bytes([*lo, *hi])),
        _ => None,
    }
}

/// Decodes a frame produced by [`encode`] for the same message type.
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, WireError> {
    let Some((header, body)) = bytes.split_at_checked(FRAME_HEADER_LEN) else {
        return Err(WireError::Truncated { len: bytes.len() });
    };
    let version = u16::from_le_bytes([header[0], header[1]]);
    if version != WIRE_VERSION {
        return Err(WireError::Version {
            found: version,
            expected: WIRE_VERSION,
        });
    }
    if header[2] != M::STREAM as u8 {
        return Err(WireError::Kind {
            found: header[2],
            expected: M::STREAM,
        });
    }
    let mut de = rmp_serde::Deserializer::new(Cursor::new(body));
    let msg = M::deserialize(&mut de).map_err(|source| WireError::Decode {
        stream: M::STREAM,
        source,
    })?;
    let used = usize::try_from(de.position()).unwrap_or(usize::MAX);
    match body.len().checked_sub(used) {
        Some(0) => Ok(msg),
        Some(trailing) => Err(WireError::Trailing {
            stream: M::STREAM,
            trailing,
        }),
        // The decoder never reads past its input; treat the impossible as undecodable bytes.
        None => Err(WireError::Trailing {
            stream: M::STREAM,
            trailing: 0,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{ActionMsg, Observation, ObservationSource, PlanRequest};

    fn request() -> PlanRequest {
        PlanRequest {
            run: 7,
            episode: 2,
            step: 3,
            steps_left: 17,
            belief_sent_ns: 0,
        }
    }

    #[test]
    fn round_trip() {
        let bytes = encode(&request()).expect("encodes");
        assert_eq!(frame_version(&bytes), Some(WIRE_VERSION));
        assert_eq!(decode::<PlanRequest>(&bytes).expect("decodes"), request());
    }

    #[test]
    fn another_version_is_rejected() {
        let mut bytes = encode(&request()).expect("encodes");
        bytes[..2].copy_from_slice(&(WIRE_VERSION + 1).to_le_bytes());
        let err = decode::<PlanRequest>(&bytes).expect_err("rejected");
        assert_eq!(err.reason(), RejectReason::Version);
    }

    #[test]
    fn a_message_of_another_stream_is_rejected_even_if_its_fields_fit() {
        let action = ActionMsg {
            run: 7,
            episode: 2,
            step: 3,
            action: 1,
            simulations: 64,
            planning_us: 1500,
            hit_deadline: false,
            missed_deadline: false,
            belief_digest: 0xdead_beef,
            handoff_ns: 0,
            root: Vec::new(),
        };
        let bytes = encode(&action).expect("encodes");
        let err = decode::<PlanRequest>(&bytes).expect_err("rejected");
        assert!(matches!(
            err,
            WireError::Kind {
                expected: Stream::PlanRequest,
                ..
            }
        ));
    }

    #[test]
    fn short_garbage_and_trailing_bytes_are_rejected() {
        assert_eq!(
            decode::<PlanRequest>(&[1]).expect_err("short").reason(),
            RejectReason::Truncated
        );
        let mut garbage = WIRE_VERSION.to_le_bytes().to_vec();
        garbage.extend_from_slice(&[Stream::Observation as u8, 0xc1, 0xff, 0x00]);
        assert_eq!(
            decode::<Observation>(&garbage)
                .expect_err("garbage")
                .reason(),
            RejectReason::Decode
        );
        let mut long = encode(&request()).expect("encodes");
        long.push(0);
        assert!(matches!(
            decode::<PlanRequest>(&long),
            Err(WireError::Trailing { trailing: 1, .. })
        ));
    }

    #[test]
    fn every_truncation_of_a_valid_frame_is_an_error() {
        let obs = Observation {
            run: 1,
            episode: 0,
            step: 4,
            obs: vec![1, 0, 0, 0, 2],
            reward: 92.0,
            terminal: false,
            source: ObservationSource::WorldStandIn,
        };
        let bytes = encode(&obs).expect("encodes");
        for cut in 0..bytes.len() {
            assert!(decode::<Observation>(&bytes[..cut]).is_err(), "cut {cut}");
        }
    }

    #[test]
    fn rejections_are_counted_per_stream_and_reason() {
        let mut r = Rejections::default();
        let err = decode::<PlanRequest>(&[]).expect_err("short");
        r.record(Stream::PlanRequest, &err);
        r.record(Stream::PlanRequest, &err);
        assert_eq!(r.count(Stream::PlanRequest, RejectReason::Truncated), 2);
        assert_eq!(r.on(Stream::PlanRequest), 2);
        assert_eq!(r.on(Stream::Action), 0);
        assert_eq!(r.total(), 2);
    }
}
