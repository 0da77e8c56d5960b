//! Perception on recorded cameras: the depth and table camera frames of an MCAP file, robrl's
//! own recordings (`robrl up --record`) and ROS 2 bags (`ros2 bag record -s mcap`, with
//! `sensor_msgs/msg/Image` in CDR), given to the perception cores without ROS installed
//! (`robrl perceive FILE.mcap`; docs/cameras.md says why this is a command of its own and not a
//! camera of the world actor).
//!
//! | Module | What |
//! |---|---|
//! | [`ros_image`] | `sensor_msgs/msg/Image` decoded from CDR, by hand |
//! | [`image`] | an image as recorded, converted into perception's depth (mm) and `rgb8` frames |
//! | [`source`] | the two cameras' frames of a file, from their topics |
//! | [`command`] | `robrl perceive`: which way a file is perceived, and what it prints |
//! | [`perceive`] | the perception cores on those frames: a robrl recording's steps again, or a stream without steps |
//!
//! Guarantees: everything here is a pure function of the file's bytes and the config; a frame
//! that cannot be decoded or converted is an error naming the file, the topic and the frame,
//! never a skipped or guessed frame.

pub mod command;
pub mod image;
pub mod perceive;
pub mod ros_image;
pub mod source;

pub use image::{Camera, CameraImage, ImageError};
pub use perceive::{PerceiveError, StepsReport, StreamReport, perceive_steps, perceive_stream};
pub use source::{CameraFrames, CameraTopics, SourceError};
