//! The live view of `robrl up --live ADDR`: the recording's channels served over the Foxglove
//! WebSocket protocol while the run goes, for Foxglove Studio.
//!
//! | Module | What |
//! |---|---|
//! | [`protocol`] | the messages of `foxglove.websocket.v1` the live view speaks, its channels the recording's |
//! | [`queue`] | a client's byte-bounded queue that drops its oldest messages, counted |
//! | [`hub`] | the clients and their subscriptions, fed by the recorder |
//! | [`server`] | the WebSocket listener on its own thread |
//!
//! Guarantees: the live view is fed by the recorder thread ([`crate::record::recorder`]) as an
//! [`Output`](crate::record::output::Output) beside the file, so it sees exactly what a
//! recording would, converted and serialized once; the recorder never waits on a client (a slow
//! one loses its oldest messages, counted), so the live view slows no actor beyond the
//! recorder's own subscriptions.

pub mod hub;
pub mod protocol;
pub mod queue;
pub mod server;

pub use hub::LiveStats;
pub use server::{LiveError, LiveFeed, LiveServer};
