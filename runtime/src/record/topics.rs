//! The channels of a recording: one per wire stream (`/robrl/<stream>`), plus
//! `/robrl/supervisor` (the supervisor's events) and `/robrl/timing` (per-step timings as the
//! recorder saw them), each with its schema name and JSON Schema.
//!
//! Guarantees: topic names, schema names and schemas are functions of the [`Topic`] alone (a
//! recording's channel table is the same for every run); every schema is generated from the
//! Rust type the channel's messages are serialized from, so the two cannot drift apart.

use schemars::{JsonSchema, schema_for};

use super::encode::{BeliefSummary, RawImage, StepTiming, SupervisorEvent};
use crate::wire::messages::actor_to_supervisor::{EpisodeDone, Heartbeat, Status};
use crate::wire::{
    ActionMsg, Observation, PlanRequest, SimScore, StepOutcome, StepRequest, Stream, WorldCommand,
    WorldReply,
};

/// Schema encoding of every channel.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// Message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "json";
/// The MCAP profile of a robrl recording (no ROS profile: the messages are JSON).
pub const PROFILE: &str = "robrl";

/// A recorded channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Topic {
    /// A wire stream: control messages as JSON, frames as `foxglove.RawImage`, the belief as a
    /// [`BeliefSummary`].
    Stream(Stream),
    /// The supervisor's events (spawns, exits, restarts, escalations).
    Supervisor,
    /// Per-step timings.
    Timing,
}

impl Topic {
    /// Every channel, in channel-id order.
    pub fn all() -> impl Iterator<Item = Topic> {
        Stream::ALL
            .into_iter()
            .map(Topic::Stream)
            .chain([Topic::Supervisor, Topic::Timing])
    }

    /// The topic name.
    pub fn name(self) -> String {
        match self {
            Topic::Stream(stream) => format!("/robrl/{}", stream.name()),
            Topic::Supervisor => "/robrl/supervisor".to_owned(),
            Topic::Timing => "/robrl/timing".to_owned(),
        }
    }

    /// The channel id: the topic's place in [`Topic::all`], from 1 (the recording's channel ids
    /// and the live view's).
    pub fn channel_id(self) -> u16 {
        Topic::all()
            .position(|t| t == self)
            .map_or(0, |i| i as u16 + 1)
    }

    /// The topic of a channel id.
    pub fn of_channel_id(id: u64) -> Option<Topic> {
        let index = usize::try_from(id.checked_sub(1)?).ok()?;
        Topic::all().nth(index)
    }

    /// The channel of a topic name, if it is one of robrl's.
    pub fn from_name(name: &str) -> Option<Topic> {
        Topic::all().find(|t| t.name() == name)
    }

    /// The schema's name.
    pub fn schema_name(self) -> &'static str {
        match self {
            Topic::Stream(Stream::DepthFrame | Stream::RgbFrame) => "foxglove.RawImage",
            Topic::Stream(Stream::Belief) => "robrl.BeliefSummary",
            Topic::Stream(Stream::PlanRequest) => "robrl.PlanRequest",
            Topic::Stream(Stream::Action) => "robrl.ActionMsg",
            Topic::Stream(Stream::StepOutcome) => "robrl.StepOutcome",
            Topic::Stream(Stream::Observation) => "robrl.Observation",
            Topic::Stream(Stream::Heartbeat) => "robrl.Heartbeat",
            Topic::Stream(Stream::Status) => "robrl.Status",
            Topic::Stream(Stream::WorldCommand) => "robrl.WorldCommand",
            Topic::Stream(Stream::WorldReply) => "robrl.WorldReply",
            Topic::Stream(Stream::EpisodeDone) => "robrl.EpisodeDone",
            Topic::Stream(Stream::SimScore) => "robrl.SimScore",
            Topic::Stream(Stream::StepRequest) => "robrl.StepRequest",
            Topic::Supervisor => "robrl.SupervisorEvent",
            Topic::Timing => "robrl.StepTiming",
        }
    }

    /// The JSON Schema of its messages, titled with [`Self::schema_name`].
    pub fn schema(self) -> serde_json::Value {
        let mut schema = match self {
            Topic::Stream(Stream::DepthFrame | Stream::RgbFrame) => of::<RawImage>(),
            Topic::Stream(Stream::Belief) => of::<BeliefSummary>(),
            Topic::Stream(Stream::PlanRequest) => of::<PlanRequest>(),
            Topic::Stream(Stream::Action) => of::<ActionMsg>(),
            Topic::Stream(Stream::StepOutcome) => of::<StepOutcome>(),
            Topic::Stream(Stream::Observation) => of::<Observation>(),
            Topic::Stream(Stream::Heartbeat) => of::<Heartbeat>(),
            Topic::Stream(Stream::Status) => of::<Status>(),
            Topic::Stream(Stream::WorldCommand) => of::<WorldCommand>(),
            Topic::Stream(Stream::WorldReply) => of::<WorldReply>(),
            Topic::Stream(Stream::EpisodeDone) => of::<EpisodeDone>(),
            Topic::Stream(Stream::SimScore) => of::<SimScore>(),
            Topic::Stream(Stream::StepRequest) => of::<StepRequest>(),
            Topic::Supervisor => of::<SupervisorEvent>(),
            Topic::Timing => of::<StepTiming>(),
        };
        if let Some(object) = schema.as_object_mut() {
            object.insert("title".into(), self.schema_name().into());
        }
        schema
    }
}

fn of<T: JsonSchema>() -> serde_json::Value {
    schema_for!(T).to_value()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_are_unique() {
        let names: Vec<String> = Topic::all().map(Topic::name).collect();
        let mut unique = names.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), names.len());
        for topic in Topic::all() {
            assert_eq!(Topic::from_name(&topic.name()), Some(topic));
        }
        assert_eq!(Topic::from_name("/camera/depth"), None);
        for (topic, id) in Topic::all().zip(1u16..) {
            assert_eq!(topic.channel_id(), id);
            assert_eq!(Topic::of_channel_id(u64::from(id)), Some(topic));
        }
        assert_eq!(Topic::of_channel_id(0), None);
        assert_eq!(Topic::of_channel_id(Topic::all().count() as u64 + 1), None);
    }

    #[test]
    fn every_schema_is_an_object_schema_with_its_title() {
        for topic in Topic::all() {
            let schema = topic.schema();
            assert_eq!(schema["title"], topic.schema_name(), "{topic:?}");
            assert_eq!(schema["type"], "object", "{topic:?}");
            assert!(schema["properties"].is_object(), "{topic:?}");
        }
        let image = Topic::Stream(Stream::DepthFrame).schema();
        for field in [
            "timestamp",
            "frame_id",
            "width",
            "height",
            "encoding",
            "step",
            "data",
        ] {
            assert!(image["properties"][field].is_object(), "RawImage.{field}");
        }
        assert_eq!(image["properties"]["data"]["contentEncoding"], "base64");
    }
}
