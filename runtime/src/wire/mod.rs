//! The wire: the one place that defines what actors exchange and how.
//!
//! Every stream, payload type, service name and quality-of-service setting lives here; actors
//! never name a service or pick a buffer size themselves, they go through [`services`] (over
//! iceoryx2) or through a [`crate::transport::Transport`], which uses the same tables.
//!
//! | Stream | Payload | Publisher | Subscribers | Module |
//! |---|---|---|---|---|
//! | `plan_request` | [`PlanRequest`] (bytes) | learner | planner | [`messages::learner_to_planner`] |
//! | `belief` | weight arena: [`BeliefHeader`] + `[f32]` | learner | planner | [`arena`] |
//! | `action` | [`ActionMsg`] (bytes) | planner | controller, learner | [`messages::planner_to_controller`] |
//! | `step_outcome` | [`StepOutcome`] (bytes) | controller | perception | [`messages::controller_to_perception`] |
//! | `observation` | [`Observation`] (bytes) | perception (with `world.observations = "ground-truth"`, a test path: the world, marked [`ObservationSource::WorldStandIn`]) | learner | [`messages::perception_to_learner`] |
//! | `world_command` | [`WorldCommand`] (bytes) | controller | world | [`messages::controller_to_world`] |
//! | `world_reply` | [`WorldReply`] (bytes) | world | controller | [`messages::world_to_controller`] |
//! | `sim_score` | [`SimScore`] (bytes) | world (not with `ground-truth` observations) | perception | [`messages::world_to_perception`] |
//! | `step_request` | [`StepRequest`] (bytes) | learner (a step overdue) | perception, controller | [`messages::learner_to_producers`] |
//! | `episode_done` | [`EpisodeDone`] (bytes) | learner | supervisor | [`messages::actor_to_supervisor`] |
//! | `heartbeat` | [`Heartbeat`] (bytes) | every actor | supervisor | [`messages::actor_to_supervisor`] |
//! | `status` | [`Status`] (bytes) | every actor | supervisor | [`messages::actor_to_supervisor`] |
//! | `depth_frame` | [`DepthFrame`] (fixed size) | camera / world | perception | [`frames`] |
//! | `rgb_frame` | [`RgbFrame`] (fixed size) | camera / world | perception | [`frames`] |
//!
//! Guarantees:
//! - Control messages are framed with [`WIRE_VERSION`] and a per-stream kind byte; a frame of
//!   another version, of another stream, truncated, or not decodable is rejected with a typed
//!   [`WireError`] (and counted by the transports), never a panic.
//! - Sensor frames and the belief header are `#[repr(C)]` plain-integer types with a versioned
//!   `#[type_name]`, so a process built from other sources cannot open the service by accident.
//! - Every stream keeps a history for late subscribers (one sample; a step's burst of frames on
//!   the frame streams) and bounded subscriber buffers that drop the oldest sample on overflow
//!   ([`services::qos`]).
//!
//! Any change to a payload layout, a field of a control message or a QoS value that another
//! process must agree on bumps [`WIRE_VERSION`] (and the `.vN` suffix of the type names).

pub mod abandoned;
pub mod actor;
pub mod arena;
pub mod codec;
pub mod frames;
pub mod messages;
pub mod run_files;
pub mod services;

use std::fmt;

pub use actor::Actor;
pub use arena::{ArenaError, ArenaInput, ArenaSets, ArenaShape, ArenaView, BeliefHeader, SlotSets};
pub use codec::{Message, RejectReason, Rejections, WireError, decode, encode, encode_into};
pub use frames::{DepthFrame, Frame, FrameHeader, RgbFrame};
pub use messages::actor_to_supervisor::{EpisodeDone, Heartbeat, Status};
pub use messages::controller_to_perception::StepOutcome;
pub use messages::controller_to_world::{WirePrimitive, WorldCommand};
pub use messages::learner_to_planner::PlanRequest;
pub use messages::learner_to_producers::StepRequest;
pub use messages::perception_to_learner::{Observation, ObservationSource};
pub use messages::planner_to_controller::ActionMsg;
pub use messages::world_to_controller::WorldReply;
pub use messages::world_to_perception::SimScore;
pub use services::{Qos, RunPrefix, ServiceError};

/// Version of everything on the wire (control framing, message fields, payload layouts, QoS).
pub const WIRE_VERSION: u16 = 8;

/// What a stream carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PayloadKind {
    /// A control message: rmp-serde bytes framed by [`codec`].
    Bytes,
    /// A fixed-size sensor frame (a [`Frame`] type).
    Frame,
    /// The belief weight arena ([`arena`]).
    Belief,
}

/// Every stream of the system. The discriminant is the kind byte of a control frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Stream {
    /// Learner asks the planner for the action of a step.
    PlanRequest = 0,
    /// Planner's chosen action.
    Action = 1,
    /// Controller's result of executing a macro-action.
    StepOutcome = 2,
    /// The full observation of a step, as the learner consumes it.
    Observation = 3,
    /// Liveness of an actor.
    Heartbeat = 4,
    /// Human-readable status lines of an actor.
    Status = 5,
    /// Turtlebot depth camera frames.
    DepthFrame = 6,
    /// Table camera RGB frames.
    RgbFrame = 7,
    /// The learner's belief as a weight arena.
    Belief = 8,
    /// Controller's primitive motion command to the (simulated) robot.
    WorldCommand = 9,
    /// The world's confirmation of a primitive command.
    WorldReply = 10,
    /// The learner's summary of a finished episode.
    EpisodeDone = 11,
    /// The simulated world's score of a step (reward, terminal) for the perception actor.
    SimScore = 12,
    /// The learner asks again for a step whose action or observation is overdue.
    StepRequest = 13,
}

impl Stream {
    /// Number of streams.
    pub const COUNT: usize = 14;

    /// Every stream, in discriminant order.
    pub const ALL: [Stream; Stream::COUNT] = [
        Stream::PlanRequest,
        Stream::Action,
        Stream::StepOutcome,
        Stream::Observation,
        Stream::Heartbeat,
        Stream::Status,
        Stream::DepthFrame,
        Stream::RgbFrame,
        Stream::Belief,
        Stream::WorldCommand,
        Stream::WorldReply,
        Stream::EpisodeDone,
        Stream::SimScore,
        Stream::StepRequest,
    ];

    /// Dense index (the discriminant), for per-stream tables.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The stream of a kind byte, if any.
    pub fn from_index(index: usize) -> Option<Stream> {
        Stream::ALL.get(index).copied()
    }

    /// The last segment of its service names.
    pub const fn name(self) -> &'static str {
        match self {
            Stream::PlanRequest => "plan_request",
            Stream::Action => "action",
            Stream::StepOutcome => "step_outcome",
            Stream::Observation => "observation",
            Stream::Heartbeat => "heartbeat",
            Stream::Status => "status",
            Stream::DepthFrame => "depth_frame",
            Stream::RgbFrame => "rgb_frame",
            Stream::Belief => "belief",
            Stream::WorldCommand => "world_command",
            Stream::WorldReply => "world_reply",
            Stream::EpisodeDone => "episode_done",
            Stream::SimScore => "sim_score",
            Stream::StepRequest => "step_request",
        }
    }

    /// What the stream carries.
    pub const fn payload(self) -> PayloadKind {
        match self {
            Stream::DepthFrame | Stream::RgbFrame => PayloadKind::Frame,
            Stream::Belief => PayloadKind::Belief,
            _ => PayloadKind::Bytes,
        }
    }
}

/// A stream used with a payload kind it does not carry (a bug of the caller, never of a
/// received message).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("stream {stream} carries {kind:?} payloads")]
pub struct WrongPayload {
    /// The stream.
    pub stream: Stream,
    /// What it carries.
    pub kind: PayloadKind,
}

impl Stream {
    /// Ok when the stream carries `kind` payloads; else what it carries.
    pub fn expect_payload(self, kind: PayloadKind) -> Result<(), WrongPayload> {
        if self.payload() == kind {
            Ok(())
        } else {
            Err(self.wrong_payload())
        }
    }

    /// The error of using this stream with a payload it does not carry.
    pub fn wrong_payload(self) -> WrongPayload {
        WrongPayload {
            stream: self,
            kind: self.payload(),
        }
    }
}

impl fmt::Display for Stream {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stream_indices_are_dense_and_names_unique() {
        for (i, s) in Stream::ALL.iter().enumerate() {
            assert_eq!(s.index(), i);
            assert_eq!(Stream::from_index(i), Some(*s));
        }
        assert_eq!(Stream::from_index(Stream::COUNT), None);
        let mut names: Vec<_> = Stream::ALL.iter().map(|s| s.name()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), Stream::COUNT);
    }
}
