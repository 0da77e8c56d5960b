//! The recorded messages that are not wire messages as they are, and the pure conversions that
//! make them: camera frames as `foxglove.RawImage`, the belief arena as a [`BeliefSummary`],
//! the supervisor's records as [`SupervisorEvent`]s, and a step's [`StepTiming`].
//!
//! Guarantees: every conversion is a pure function of its input (no clock, no I/O); an image
//! keeps every pixel (depth little-endian `16UC1` in millimetres, `rgb8` interleaved), so
//! [`RawImage::pixels`] gives back exactly the frame's bytes.

use base64::Engine;
use base64::engine::general_purpose::STANDARD as BASE64;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::supervisor::Record;
use crate::wire::arena::ArenaView;
use crate::wire::{ActionMsg, Actor, DepthFrame, RgbFrame};

/// `foxglove.Time`: seconds and nanoseconds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct Time {
    /// Whole seconds.
    pub sec: u32,
    /// Nanoseconds within the second.
    pub nsec: u32,
}

impl Time {
    /// The time of `ns` nanoseconds.
    pub fn of_ns(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000) as u32,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }

    /// Back to nanoseconds.
    pub fn ns(self) -> u64 {
        u64::from(self.sec) * 1_000_000_000 + u64::from(self.nsec)
    }
}

/// `foxglove.RawImage` in its JSON encoding (`data` base64).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct RawImage {
    /// Capture time (the camera's clock).
    pub timestamp: Time,
    /// Frame of reference.
    pub frame_id: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Pixel encoding: `16UC1` (depth, mm) or `rgb8`.
    pub encoding: String,
    /// Bytes per row.
    pub step: u32,
    /// The pixels, row-major, base64.
    #[schemars(extend("contentEncoding" = "base64"))]
    pub data: String,
}

/// A recorded image that does not hold what its header says.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    /// `data` is not base64.
    #[error("image data is not base64: {0}")]
    Base64(String),
    /// The pixel bytes do not fill `height` rows of `step` bytes.
    #[error("image of {width}x{height} ({encoding}, step {step}) has {bytes} bytes of pixels")]
    Size {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Encoding.
        encoding: String,
        /// Row length.
        step: u32,
        /// Bytes found.
        bytes: usize,
    },
}

/// Frame id of the turtlebot's depth camera.
pub const DEPTH_FRAME_ID: &str = "turtlebot/depth";
/// Frame id of the table camera.
pub const TABLE_FRAME_ID: &str = "table/rgb";

impl RawImage {
    /// A depth frame as `16UC1` (millimetres, little-endian).
    pub fn of_depth(frame: &DepthFrame) -> Self {
        let header = frame.header;
        let bytes: Vec<u8> = frame
            .depth_mm
            .iter()
            .flat_map(|d| d.to_le_bytes())
            .collect();
        Self {
            timestamp: Time::of_ns(header.timestamp_ns),
            frame_id: DEPTH_FRAME_ID.to_owned(),
            width: header.width,
            height: header.height,
            encoding: "16UC1".to_owned(),
            step: header.width * 2,
            data: BASE64.encode(bytes),
        }
    }

    /// A table frame as `rgb8`.
    pub fn of_rgb(frame: &RgbFrame) -> Self {
        let header = frame.header;
        Self {
            timestamp: Time::of_ns(header.timestamp_ns),
            frame_id: TABLE_FRAME_ID.to_owned(),
            width: header.width,
            height: header.height,
            encoding: "rgb8".to_owned(),
            step: header.width * 3,
            data: BASE64.encode(frame.rgb),
        }
    }

    /// The pixel bytes, checked to fill `height` rows of `step` bytes.
    pub fn pixels(&self) -> Result<Vec<u8>, ImageError> {
        let bytes = BASE64
            .decode(&self.data)
            .map_err(|e| ImageError::Base64(e.to_string()))?;
        if bytes.len() != self.step as usize * self.height as usize {
            return Err(ImageError::Size {
                width: self.width,
                height: self.height,
                encoding: self.encoding.clone(),
                step: self.step,
                bytes: bytes.len(),
            });
        }
        Ok(bytes)
    }
}

/// What the recorder keeps of a belief arena: its identity, size and the marginal of every state
/// feature over the particles (the networks themselves are not recorded).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct BeliefSummary {
    /// Run id.
    pub run: u64,
    /// Episode of the belief.
    pub episode: u32,
    /// Step after whose update the belief holds (0 before the first update).
    pub step: u32,
    /// Particles.
    pub particles: u32,
    /// Distinct network sets (particles sharing networks share a set).
    pub sets: u32,
    /// The arena's CRC-32 digest (the `belief_digest` of the action planned on it).
    pub digest: u32,
    /// Per state feature, `[value, particles]` pairs in value order.
    pub marginals: Vec<Vec<[u32; 2]>>,
    /// Per state feature, the largest share of particles that agree on one value (1 = the
    /// belief is certain of the feature).
    pub concentration: Vec<f64>,
    /// `[member, particles]` pairs in member order: how many particles hold networks that
    /// descend from each prior member (member 65535: unknown, a belief restored from a snapshot
    /// that did not keep members). Empty in recordings made before members were kept.
    #[serde(default)]
    pub members: Vec<[u32; 2]>,
}

impl BeliefSummary {
    /// The summary of a validated arena.
    pub fn of(view: &ArenaView<'_>) -> Self {
        let header = view.header();
        let particles = view.particles();
        let features = header.state_len as usize;
        let mut counts: Vec<std::collections::BTreeMap<u16, u32>> =
            vec![Default::default(); features];
        let mut members = std::collections::BTreeMap::<u16, u32>::new();
        for p in 0..particles {
            if let Some(state) = view.particle_state(p) {
                for (f, value) in state.enumerate() {
                    *counts[f].entry(value).or_insert(0) += 1;
                }
            }
            if let Some(member) = view.particle_member(p) {
                *members.entry(member).or_insert(0) += 1;
            }
        }
        let concentration = counts
            .iter()
            .map(|c| {
                let top = c.values().copied().max().unwrap_or(0);
                if particles == 0 {
                    0.0
                } else {
                    f64::from(top) / particles as f64
                }
            })
            .collect();
        Self {
            run: header.run,
            episode: header.episode,
            step: header.step,
            particles: header.particles,
            sets: header.sets,
            digest: header.digest,
            marginals: counts
                .into_iter()
                .map(|c| c.into_iter().map(|(v, n)| [u32::from(v), n]).collect())
                .collect(),
            concentration,
            members: members
                .into_iter()
                .map(|(m, n)| [u32::from(m), n])
                .collect(),
        }
    }
}

/// One event of the supervisor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SupervisorEvent {
    /// Seconds since the supervisor started.
    pub at_s: f64,
    /// What happened: `Spawned`, `Ready`, `Exited`, `RestartScheduled`, `Escalated`, ...
    pub kind: String,
    /// The actor concerned, if one.
    pub actor: Option<Actor>,
    /// The whole record, as the supervisor logs it.
    pub detail: String,
}

impl SupervisorEvent {
    /// The event of `record` at `at` since the supervisor started.
    pub fn of(at: std::time::Duration, record: &Record) -> Self {
        let detail = format!("{record:?}");
        let kind = detail
            .split(|c: char| !c.is_ascii_alphanumeric())
            .next()
            .unwrap_or_default()
            .to_owned();
        let actor = match record {
            Record::Spawned { actor, .. }
            | Record::Ready { actor, .. }
            | Record::SpawnFailed { actor, .. }
            | Record::Exited { actor, .. }
            | Record::HeartbeatMissed { actor, .. }
            | Record::NoProgress { actor, .. }
            | Record::RestartScheduled { actor, .. }
            | Record::BeforeRespawn { actor }
            | Record::HookFailed { actor, .. }
            | Record::Terminating { actor }
            | Record::Killing { actor } => Some(*actor),
            Record::Stopping { .. }
            | Record::Escalated { .. }
            | Record::EpisodeDone { .. }
            | Record::Finished { .. } => None,
        };
        Self {
            at_s: at.as_secs_f64(),
            kind,
            actor,
            detail,
        }
    }
}

/// The timing of one step as the recorder saw it (its own receive times) and as the planner
/// reported it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct StepTiming {
    /// Episode.
    pub episode: u32,
    /// Macro step.
    pub step: u32,
    /// The planner's search time, ms.
    pub planning_ms: f64,
    /// The belief's hand-off from the learner to the planner, ms.
    pub handoff_ms: f64,
    /// Simulations the search ran.
    pub simulations: u64,
    /// The action came after the deadline.
    pub missed_deadline: bool,
    /// From the plan request to the action, ms (recorder's receive times), if both were seen.
    pub request_to_action_ms: Option<f64>,
    /// From the action to the step's observation, ms (the robot acting and perception), if
    /// both were seen.
    pub action_to_observation_ms: Option<f64>,
}

impl StepTiming {
    /// The timing of the step of `action`, observed at `observed_ns`, its request received at
    /// `requested_ns` and its action at `acted_ns` (receive times, ns).
    pub fn of(
        action: &ActionMsg,
        requested_ns: Option<u64>,
        acted_ns: Option<u64>,
        observed_ns: u64,
    ) -> Self {
        let ms = |from: u64, to: u64| to.saturating_sub(from) as f64 / 1e6;
        Self {
            episode: action.episode,
            step: action.step,
            planning_ms: action.planning_us as f64 / 1e3,
            handoff_ms: action.handoff_ns as f64 / 1e6,
            simulations: action.simulations,
            missed_deadline: action.missed_deadline,
            request_to_action_ms: requested_ns.zip(acted_ns).map(|(r, a)| ms(r, a)),
            action_to_observation_ms: acted_ns.map(|a| ms(a, observed_ns)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::Frame;

    #[test]
    fn images_keep_every_pixel() {
        let mut depth = DepthFrame::boxed_zeroed();
        depth.header.timestamp_ns = 3_000_000_007;
        for (i, d) in depth.depth_mm.iter_mut().enumerate() {
            *d = (i * 7) as u16;
        }
        let image = RawImage::of_depth(&depth);
        assert_eq!((image.width, image.height, image.step), (160, 120, 320));
        assert_eq!(image.encoding, "16UC1");
        assert_eq!(image.timestamp, Time { sec: 3, nsec: 7 });
        let bytes = image.pixels().unwrap();
        let back: Vec<u16> = bytes
            .chunks_exact(2)
            .map(|b| u16::from_le_bytes([b[0], b[1]]))
            .collect();
        assert_eq!(back, depth.depth_mm.to_vec());

        let mut rgb = RgbFrame::boxed_zeroed();
        rgb.rgb[5] = 200;
        let image = RawImage::of_rgb(&rgb);
        assert_eq!((image.encoding.as_str(), image.step), ("rgb8", 960));
        assert_eq!(image.pixels().unwrap(), rgb.rgb.to_vec());
    }

    #[test]
    fn an_image_short_of_pixels_is_an_error() {
        let mut image = RawImage::of_rgb(&RgbFrame::boxed_zeroed());
        image.height += 1;
        assert!(matches!(image.pixels(), Err(ImageError::Size { .. })));
        image.data = "not base64!".into();
        assert!(matches!(image.pixels(), Err(ImageError::Base64(_))));
    }
}
