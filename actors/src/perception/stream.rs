//! The health of one camera stream, shared by both detectors.
//!
//! A frame is *stale* when its capture time is not later than the last new frame's (a repeated
//! or reordered delivery: ignored), *identical* when its pixels equal the last new frame's (a
//! real sensor is never bit-identical twice, so this is a frozen driver: no new information),
//! and otherwise *new*; a detector then trusts it or rejects it as garbage. The monitor measures
//! how long the stream has been *blind* (without a trusted frame) and why. Guarantee: a blind span
//! longer than [`StreamConfig::max_blind_ns`] is always reported: by
//! [`StreamMonitor::blind_fault`] on the next trusted frame, and by [`StreamMonitor::health`]
//! between frames (after [`StreamMonitor::observe_time`]), so a detector can refuse whatever the
//! blindness may have hidden.

use serde::{Deserialize, Serialize};

use super::{ConfigError, require};

/// Settings of stream monitoring.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StreamConfig {
    /// Longest span without a trusted frame that cannot hide an event, in nanoseconds; it must be
    /// shorter than the quickest approach (or hand-over) the camera must not miss.
    pub max_blind_ns: u64,
    /// Consecutive identical frames after which the camera is reported frozen.
    pub frozen_after_frames: u32,
}

impl Default for StreamConfig {
    fn default() -> Self {
        Self {
            max_blind_ns: 250_000_000,
            frozen_after_frames: 5,
        }
    }
}

impl StreamConfig {
    /// Checks the ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        require(
            self.max_blind_ns > 0,
            "max_blind_ns",
            self.max_blind_ns,
            "must be > 0",
        )?;
        require(
            self.frozen_after_frames >= 1,
            "frozen_after_frames",
            self.frozen_after_frames,
            "must be >= 1",
        )
    }
}

/// The header fields a detector needs (`FrameHeader` of the wire, without the geometry).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FrameMeta {
    /// Frame counter of the camera.
    pub seq: u64,
    /// Capture time in nanoseconds.
    pub timestamp_ns: u64,
}

/// Why a stream is blind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum BlindCause {
    /// No frame arrived (or only stale ones).
    NoFrames,
    /// Frames arrived with identical pixels.
    Frozen,
    /// Frames arrived but were garbage.
    Garbage,
}

impl std::fmt::Display for BlindCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            BlindCause::NoFrames => "no frames",
            BlindCause::Frozen => "frozen camera",
            BlindCause::Garbage => "garbage frames",
        })
    }
}

/// A blind span too long to trust what happened during it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, thiserror::Error)]
#[error("{cause} for {blind_ns} ns since {since_ns} ns")]
pub struct StreamFault {
    /// Why.
    pub cause: BlindCause,
    /// Time of the last trusted frame (or of the start of watching).
    pub since_ns: u64,
    /// Length of the blind span.
    pub blind_ns: u64,
}

/// The current condition of a stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum StreamHealth {
    /// No trusted frame yet.
    Waiting,
    /// Trusted frames arrive.
    Ok,
    /// The last frames were identical for at least `frozen_after_frames`.
    Frozen,
    /// Blind for longer than allowed.
    Blind(StreamFault),
}

/// Counters for status pages and logs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct StreamStats {
    /// Frames handed to the detector.
    pub frames: u64,
    /// Frames trusted.
    pub trusted: u64,
    /// Stale frames (repeated or out of order).
    pub stale: u64,
    /// Frames identical to the previous one.
    pub identical: u64,
    /// Garbage frames.
    pub garbage: u64,
    /// Frames missing by sequence number (dropped before reaching us).
    pub dropped: u64,
    /// Blind spans reported.
    pub blind_faults: u64,
}

/// The span since the previous trusted frame, closed by a trusted frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TrustedSpan {
    /// Capture time of the previous trusted frame.
    pub previous_trusted_ns: Option<u64>,
    /// What the stream sent in between.
    pub cause: BlindCause,
}

/// How a frame is admitted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Admission {
    /// New pixels: analyse them.
    New,
    /// Not later than the last new frame: ignore.
    Stale,
    /// Same pixels as the last new frame.
    Identical,
}

/// Watches one stream (see the module guarantees). Holds a copy of the last new frame's pixels,
/// allocated once.
///
/// Serde saves everything but that copy (a restarted actor saves its state once per step, and a
/// frame is hundreds of kilobytes): a restored monitor treats its first frame as new, so a
/// camera that froze exactly across the restart is noticed one frame later.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(
    deny_unknown_fields,
    bound(serialize = "", deserialize = "T: Default + Clone")
)]
pub struct StreamMonitor<T> {
    config: StreamConfig,
    #[serde(rename = "pixels", with = "frame_len")]
    previous: Vec<T>,
    #[serde(skip)]
    has_previous: bool,
    last_new: Option<FrameMeta>,
    last_trusted_ns: Option<u64>,
    identical_run: u32,
    blind_identical: u32,
    blind_garbage: u32,
    latest_ns: u64,
    stats: StreamStats,
}

/// Serde of the last frame's copy as its length only: saved as a pixel count, restored as a
/// zeroed buffer of that size (and `has_previous` false, so it is never compared).
mod frame_len {
    use serde::{Deserialize, Deserializer, Serializer};

    /// Largest frame a saved monitor may ask to allocate (a corrupt file must not allocate
    /// gigabytes): 16 megapixels.
    const MAX_PIXELS: usize = 1 << 24;

    pub fn serialize<T, S: Serializer>(frame: &[T], serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_u64(frame.len() as u64)
    }

    pub fn deserialize<'de, T: Default + Clone, D: Deserializer<'de>>(
        deserializer: D,
    ) -> Result<Vec<T>, D::Error> {
        let pixels = usize::deserialize(deserializer)?;
        if pixels > MAX_PIXELS {
            return Err(serde::de::Error::custom(format!(
                "a stream of {pixels} pixels per frame (at most {MAX_PIXELS})"
            )));
        }
        Ok(vec![T::default(); pixels])
    }
}

impl<T: Copy + PartialEq + Default> StreamMonitor<T> {
    /// A monitor for frames of `pixels` values.
    pub fn new(config: StreamConfig, pixels: usize) -> Self {
        Self {
            config,
            previous: vec![T::default(); pixels],
            has_previous: false,
            last_new: None,
            last_trusted_ns: None,
            identical_run: 0,
            blind_identical: 0,
            blind_garbage: 0,
            latest_ns: 0,
            stats: StreamStats::default(),
        }
    }

    /// The settings.
    pub fn config(&self) -> &StreamConfig {
        &self.config
    }

    /// Classifies a frame of the right size and remembers a new one's pixels.
    pub fn admit(&mut self, meta: FrameMeta, pixels: &[T]) -> Admission {
        self.stats.frames += 1;
        if self
            .last_new
            .is_some_and(|last| meta.timestamp_ns <= last.timestamp_ns)
        {
            self.stats.stale += 1;
            return Admission::Stale;
        }
        self.latest_ns = self.latest_ns.max(meta.timestamp_ns);
        if let Some(last) = self.last_new
            && meta.seq > last.seq
        {
            self.stats.dropped += meta.seq - last.seq - 1;
        }
        self.last_new = Some(meta);
        if self.has_previous && pixels == self.previous.as_slice() {
            self.stats.identical += 1;
            self.identical_run += 1;
            self.blind_identical += 1;
            return Admission::Identical;
        }
        self.identical_run = 0;
        if pixels.len() == self.previous.len() {
            self.previous.copy_from_slice(pixels);
            self.has_previous = true;
        }
        Admission::New
    }

    /// Records a frame that failed the detector's checks (or had the wrong size).
    pub fn reject(&mut self, meta: FrameMeta) {
        self.latest_ns = self.latest_ns.max(meta.timestamp_ns);
        self.stats.garbage += 1;
        self.blind_garbage += 1;
    }

    /// Records a trusted frame: the time of the previous trusted frame and what the stream sent
    /// in between.
    pub fn trust(&mut self, meta: FrameMeta) -> TrustedSpan {
        self.stats.trusted += 1;
        let cause = self.cause();
        self.blind_identical = 0;
        self.blind_garbage = 0;
        self.latest_ns = self.latest_ns.max(meta.timestamp_ns);
        TrustedSpan {
            previous_trusted_ns: self.last_trusted_ns.replace(meta.timestamp_ns),
            cause,
        }
    }

    /// The blind span from `since_ns` to `now_ns` as a fault, if it is too long.
    pub fn blind_fault(
        &mut self,
        since_ns: u64,
        now_ns: u64,
        cause: BlindCause,
    ) -> Option<StreamFault> {
        let blind_ns = now_ns.saturating_sub(since_ns);
        (blind_ns > self.config.max_blind_ns).then(|| {
            self.stats.blind_faults += 1;
            StreamFault {
                cause,
                since_ns,
                blind_ns,
            }
        })
    }

    /// What the stream sent since the last trusted frame.
    pub fn cause(&self) -> BlindCause {
        if self.blind_identical > 0 {
            BlindCause::Frozen
        } else if self.blind_garbage > 0 {
            BlindCause::Garbage
        } else {
            BlindCause::NoFrames
        }
    }

    /// Notes the current time (from the shell's clock) so silence can be measured.
    pub fn observe_time(&mut self, now_ns: u64) {
        self.latest_ns = self.latest_ns.max(now_ns);
    }

    /// Time of the last trusted frame.
    pub fn last_trusted_ns(&self) -> Option<u64> {
        self.last_trusted_ns
    }

    /// The latest time seen (frame capture times and observed clock times).
    pub fn latest_ns(&self) -> u64 {
        self.latest_ns
    }

    /// The current condition, as of [`Self::latest_ns`].
    pub fn health(&self) -> StreamHealth {
        let Some(last) = self.last_trusted_ns else {
            return StreamHealth::Waiting;
        };
        let blind_ns = self.latest_ns.saturating_sub(last);
        if blind_ns > self.config.max_blind_ns {
            StreamHealth::Blind(StreamFault {
                cause: self.cause(),
                since_ns: last,
                blind_ns,
            })
        } else if self.identical_run >= self.config.frozen_after_frames {
            StreamHealth::Frozen
        } else {
            StreamHealth::Ok
        }
    }

    /// The counters.
    pub fn stats(&self) -> &StreamStats {
        &self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta(seq: u64, ms: u64) -> FrameMeta {
        FrameMeta {
            seq,
            timestamp_ns: ms * 1_000_000,
        }
    }

    #[test]
    fn stale_identical_and_new_frames_are_told_apart() {
        let mut m = StreamMonitor::<u16>::new(StreamConfig::default(), 3);
        assert_eq!(m.health(), StreamHealth::Waiting);
        assert_eq!(m.admit(meta(0, 0), &[1, 2, 3]), Admission::New);
        assert_eq!(m.trust(meta(0, 0)).previous_trusted_ns, None);
        assert_eq!(m.admit(meta(0, 0), &[1, 2, 3]), Admission::Stale);
        assert_eq!(m.admit(meta(3, 100), &[1, 2, 3]), Admission::Identical);
        assert_eq!(m.admit(meta(4, 133), &[1, 2, 4]), Admission::New);
        assert_eq!(m.stats().dropped, 2);
        assert_eq!(m.stats().stale, 1);
        assert_eq!(m.health(), StreamHealth::Ok);
    }

    #[test]
    fn a_frozen_camera_is_reported_and_then_blind() {
        let config = StreamConfig::default();
        let mut m = StreamMonitor::<u16>::new(config, 2);
        m.admit(meta(0, 0), &[5, 5]);
        m.trust(meta(0, 0));
        for i in 1..=8 {
            assert_eq!(m.admit(meta(i, 33 * i), &[5, 5]), Admission::Identical);
        }
        let blind = m
            .blind_fault(0, m.latest_ns(), m.cause())
            .expect("264 ms blind");
        assert_eq!(blind.cause, BlindCause::Frozen);
        assert!(matches!(m.health(), StreamHealth::Blind(f) if f.cause == BlindCause::Frozen));
    }

    #[test]
    fn silence_is_measured_from_the_observed_clock() {
        let mut m = StreamMonitor::<u8>::new(StreamConfig::default(), 1);
        m.admit(meta(0, 10), &[1]);
        m.trust(meta(0, 10));
        m.observe_time(200_000_000);
        assert_eq!(m.health(), StreamHealth::Ok);
        m.observe_time(300_000_000);
        assert!(matches!(m.health(), StreamHealth::Blind(f) if f.cause == BlindCause::NoFrames));
        assert!(
            StreamConfig {
                max_blind_ns: 0,
                ..StreamConfig::default()
            }
            .validate()
            .is_err()
        );
    }
}
