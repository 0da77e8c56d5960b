//! Recordings of a run: `robrl up --record FILE.mcap` writes every wire stream of the run into
//! an MCAP file (the recording format of ROS 2 and Foxglove), [`read`] reads one back for
//! `robrl inspect` and `robrl replay`, and `robrl up --live ADDR` serves the same channels live
//! to Foxglove ([`live`]).
//!
//! | Module | What |
//! |---|---|
//! | [`topics`] | the recorded channels: one per wire stream, plus supervisor events and step timings, each with its schema |
//! | [`encode`] | the pure conversions of wire samples into the recorded messages (images, belief summaries, timings) |
//! | [`sink`] | the MCAP writer: schemas and channels up front, one chunk per step |
//! | [`output`] | where the recorder's messages go: the file, the live view, or both |
//! | [`recorder`] | the recorder loop over any transport, and its thread in the supervisor process |
//! | [`live`] | the live view of `robrl up --live`: the same channels over the Foxglove WebSocket protocol |
//! | [`plot`] | the PNG of a recorded run (returns, planning time, belief concentration) |
//! | [`read`] | a recording read back, damaged files included |
//!
//! Guarantees:
//! - The recorder is a subscriber like any other actor: it never publishes and never holds a
//!   sample beyond the copy it encodes, and every subscriber buffer drops its oldest sample on
//!   overflow, so a slow recorder loses samples (counted in the file's metadata) but never
//!   blocks an actor.
//! - Every channel has a schema Foxglove reads without plug-ins: JSON Schema with JSON
//!   encoding; the camera frames are `foxglove.RawImage` (`16UC1` depth in millimetres, `rgb8`).
//! - A message's log time is when the recorder received it (wall clock, ns since the Unix
//!   epoch); its publish time is the publisher's own time where the message carries one (the
//!   camera's capture time, the belief's send time), else the receive time.
//! - Each step's messages are closed into a chunk and flushed to the file when the step's
//!   observation arrives, so a killed recorder leaves a file that reads back (with
//!   [`read::Recording`]) up to the last complete chunk.

pub mod encode;
pub mod live;
pub mod output;
pub mod plot;
pub mod read;
pub mod recorder;
pub mod sink;
pub mod topics;

pub use read::{ReadError, Recording};
pub use recorder::{RecordError, spawn_recorder};
pub use topics::Topic;
