//! The camera frames of an MCAP file: a depth topic and a table (colour) topic, each either
//! `sensor_msgs/msg/Image` in CDR (a ROS 2 bag of `ros2 bag record -s mcap`) or robrl's own
//! `foxglove.RawImage` in JSON (`robrl up --record`), converted into perception's frames.
//!
//! Guarantees: frames come in file order (the order the recorder received them, as a live
//! subscriber would), each with its header stamp as capture time and its position on its topic
//! as frame counter; the depth frames have the size of `[perception.depth]`, the table frames
//! perception's table size. A missing topic, a channel of another message type, a message that
//! does not decode or an image perception cannot take is a [`SourceError`] naming the file, the
//! topic and the frame (its position on the topic and its stamp): never a skipped frame.

use std::path::PathBuf;

use robrl_actors::perception::FrameMeta;

use super::image::{CameraImage, ImageError};
use super::ros_image::{self, CdrError};
use crate::record::Recording;
use crate::record::encode::RawImage;
use crate::record::read::ChannelInfo;
use crate::record::topics::Topic;
use crate::wire::Stream;
use robrl_actors::camera::{RGB_HEIGHT, RGB_WIDTH};

/// The topics of the two cameras.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CameraTopics {
    /// The depth camera's topic.
    pub depth: String,
    /// The table camera's topic.
    pub table: String,
}

impl CameraTopics {
    /// robrl's own recorded frame topics.
    pub fn robrl() -> Self {
        Self {
            depth: Topic::Stream(Stream::DepthFrame).name(),
            table: Topic::Stream(Stream::RgbFrame).name(),
        }
    }
}

/// One frame: its header fields and its pixels.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Shot<T> {
    /// Frame counter (position on the topic, from 0) and capture time.
    pub meta: FrameMeta,
    /// Row-major pixels (`u16` mm for depth, interleaved RGB bytes for the table).
    pub pixels: Vec<T>,
}

/// Both cameras' frames, in file order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CameraFrames {
    /// Depth frames.
    pub depth: Vec<Shot<u16>>,
    /// Table frames.
    pub table: Vec<Shot<u8>>,
}

/// Why a file's camera frames cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// The topic is not in the file.
    #[error("{}: no topic {topic} (the file has: {available})", path.display())]
    NoTopic {
        /// The file.
        path: PathBuf,
        /// The topic asked for.
        topic: String,
        /// The topics it has, comma-separated.
        available: String,
    },
    /// The topic carries another message type.
    #[error(
        "{}: {topic} carries {schema} in {encoding:?}, not images (sensor_msgs/msg/Image in cdr, or foxglove.RawImage in json)",
        path.display()
    )]
    NotImages {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Its schema name.
        schema: String,
        /// Its message encoding.
        encoding: String,
    },
    /// A frame cannot be decoded or converted.
    #[error("{}: {topic} frame {index}{stamp}: {reason}", path.display())]
    Frame {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The frame's position on the topic, from 0.
        index: usize,
        /// ` (stamp S s)` when the stamp was decoded.
        stamp: String,
        /// What is wrong.
        reason: Box<FrameFault>,
    },
}

/// What is wrong with one frame.
#[derive(Debug, thiserror::Error)]
pub enum FrameFault {
    /// Not a CDR `sensor_msgs/msg/Image`.
    #[error(transparent)]
    Cdr(#[from] CdrError),
    /// Not a JSON `foxglove.RawImage`.
    #[error("not a foxglove.RawImage: {0}")]
    Json(String),
    /// Perception cannot take it.
    #[error(transparent)]
    Image(#[from] ImageError),
}

/// How a topic's messages are serialised.
#[derive(Clone, Copy, Debug)]
enum Format {
    RosCdr,
    FoxgloveJson,
}

impl Format {
    fn of(channel: &ChannelInfo) -> Option<Self> {
        match (
            channel.schema_name.as_str(),
            channel.message_encoding.as_str(),
        ) {
            ("sensor_msgs/msg/Image", "cdr") => Some(Format::RosCdr),
            ("foxglove.RawImage", "json") => Some(Format::FoxgloveJson),
            _ => None,
        }
    }

    fn decode(self, bytes: &[u8]) -> Result<CameraImage, FrameFault> {
        match self {
            Format::RosCdr => Ok(ros_image::decode(bytes)?),
            Format::FoxgloveJson => {
                let raw: RawImage =
                    serde_json::from_slice(bytes).map_err(|e| FrameFault::Json(e.to_string()))?;
                let data = raw.pixels().map_err(|e| FrameFault::Json(e.to_string()))?;
                Ok(CameraImage {
                    stamp_ns: raw.timestamp.ns(),
                    frame_id: raw.frame_id,
                    width: raw.width,
                    height: raw.height,
                    encoding: raw.encoding,
                    big_endian: false,
                    step: raw.step,
                    data,
                })
            }
        }
    }
}

impl CameraFrames {
    /// The frames of `topics` in `recording`, the depth frames of `depth_size` (width, height).
    pub fn read(
        recording: &Recording,
        topics: &CameraTopics,
        depth_size: (usize, usize),
    ) -> Result<Self, SourceError> {
        let depth = frames(recording, &topics.depth, |image, out: &mut Vec<u16>| {
            out.resize(depth_size.0 * depth_size.1, 0);
            image.depth_mm_into(depth_size, out)
        })?;
        let table = frames(recording, &topics.table, |image, out: &mut Vec<u8>| {
            out.resize(RGB_WIDTH * RGB_HEIGHT * 3, 0);
            image.rgb8_into((RGB_WIDTH, RGB_HEIGHT), out)
        })?;
        Ok(Self { depth, table })
    }
}

/// Every frame of `topic`, converted by `convert`.
fn frames<T>(
    recording: &Recording,
    topic: &str,
    convert: impl Fn(&CameraImage, &mut Vec<T>) -> Result<(), ImageError>,
) -> Result<Vec<Shot<T>>, SourceError> {
    let path = || recording.path.clone();
    let channel = recording
        .channels
        .values()
        .find(|c| c.topic == topic)
        .ok_or_else(|| SourceError::NoTopic {
            path: path(),
            topic: topic.to_owned(),
            available: recording
                .channels
                .values()
                .map(|c| c.topic.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        })?;
    let format = Format::of(channel).ok_or_else(|| SourceError::NotImages {
        path: path(),
        topic: topic.to_owned(),
        schema: channel.schema_name.clone(),
        encoding: channel.message_encoding.clone(),
    })?;
    recording
        .messages_of(topic)
        .enumerate()
        .map(|(index, message)| {
            let fault = |stamp: Option<u64>, reason: FrameFault| SourceError::Frame {
                path: path(),
                topic: topic.to_owned(),
                index,
                stamp: stamp.map_or(String::new(), |ns| {
                    format!(
                        " (stamp {}.{:09} s)",
                        ns / 1_000_000_000,
                        ns % 1_000_000_000
                    )
                }),
                reason: Box::new(reason),
            };
            let image = format.decode(&message.data).map_err(|e| fault(None, e))?;
            let mut pixels = Vec::new();
            convert(&image, &mut pixels).map_err(|e| fault(Some(image.stamp_ns), e.into()))?;
            Ok(Shot {
                meta: FrameMeta {
                    seq: index as u64,
                    timestamp_ns: image.stamp_ns,
                },
                pixels,
            })
        })
        .collect()
}
