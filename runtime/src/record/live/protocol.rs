//! The Foxglove WebSocket protocol (subprotocol `foxglove.websocket.v1`) as far as the live view
//! speaks it: the server's `serverInfo`, `advertise`, `status` and binary `messageData`; the
//! client's `subscribe` and `unsubscribe` (other client operations are not advertised, so a
//! client sends none; one that does is told so in a `status`).
//!
//! Guarantees: the advertised channels are the recording's, from [`Topic`] alone (ids
//! [`Topic::channel_id`], topic names, schema names, JSON Schemas, `json` encoding), so a live
//! view and a recording of the same run show the same channels; every function here is pure.

use serde::Deserialize;
use serde_json::json;

use crate::record::topics::{MESSAGE_ENCODING, SCHEMA_ENCODING, Topic};

/// The WebSocket subprotocol of the Foxglove WebSocket protocol.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// Opcode of a binary `messageData` frame.
pub const MESSAGE_DATA: u8 = 0x01;

/// The `serverInfo` message: robrl, no optional capabilities.
pub fn server_info(session: &str) -> String {
    json!({
        "op": "serverInfo",
        "name": "robrl",
        "capabilities": [],
        "supportedEncodings": [],
        "metadata": {"robrl": env!("CARGO_PKG_VERSION")},
        "sessionId": session,
    })
    .to_string()
}

/// The `advertise` message of every channel.
pub fn advertise() -> String {
    let channels: Vec<serde_json::Value> = Topic::all()
        .map(|topic| {
            json!({
                "id": topic.channel_id(),
                "topic": topic.name(),
                "encoding": MESSAGE_ENCODING,
                "schemaName": topic.schema_name(),
                "schema": topic.schema().to_string(),
                "schemaEncoding": SCHEMA_ENCODING,
            })
        })
        .collect();
    json!({"op": "advertise", "channels": channels}).to_string()
}

/// Level of a `status` message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    /// Information.
    Info = 0,
    /// A warning.
    Warning = 1,
    /// An error.
    Error = 2,
}

/// A `status` message.
pub fn status(level: Level, message: &str) -> String {
    json!({"op": "status", "level": level as u8, "message": message}).to_string()
}

/// A binary `messageData` frame: opcode, subscription id (u32 LE), log time in ns (u64 LE),
/// the message.
pub fn message_data(subscription: u32, log_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut frame = Vec::with_capacity(13 + payload.len());
    frame.push(MESSAGE_DATA);
    frame.extend_from_slice(&subscription.to_le_bytes());
    frame.extend_from_slice(&log_ns.to_le_bytes());
    frame.extend_from_slice(payload);
    frame
}

/// One subscription of a `subscribe`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Subscription {
    /// The client's id of the subscription.
    pub id: u32,
    /// The channel subscribed to.
    pub channel_id: u64,
}

/// What a client asks.
#[derive(Clone, Debug, PartialEq, Eq, Deserialize)]
#[serde(tag = "op", rename_all = "camelCase")]
pub enum ClientMessage {
    /// Subscriptions to channels.
    Subscribe {
        /// The subscriptions.
        subscriptions: Vec<Subscription>,
    },
    /// Subscriptions ended.
    #[serde(rename_all = "camelCase")]
    Unsubscribe {
        /// Their ids.
        subscription_ids: Vec<u32>,
    },
}

/// A text message of a client that is not one the live view takes.
#[derive(Debug, thiserror::Error)]
#[error("not a subscribe or unsubscribe message of foxglove.websocket.v1: {0}")]
pub struct UnknownMessage(#[from] serde_json::Error);

/// Parses a client's text message.
pub fn parse(text: &str) -> Result<ClientMessage, UnknownMessage> {
    Ok(serde_json::from_str(text)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::Stream;

    #[test]
    fn advertise_names_every_channel_with_its_schema() {
        let message: serde_json::Value = serde_json::from_str(&advertise()).unwrap();
        assert_eq!(message["op"], "advertise");
        let channels = message["channels"].as_array().unwrap();
        assert_eq!(channels.len(), Topic::all().count());
        let depth = Topic::Stream(Stream::DepthFrame);
        let channel = &channels[usize::from(depth.channel_id()) - 1];
        assert_eq!(channel["id"], depth.channel_id());
        assert_eq!(channel["topic"], "/robrl/depth_frame");
        assert_eq!(channel["encoding"], "json");
        assert_eq!(channel["schemaName"], "foxglove.RawImage");
        assert_eq!(channel["schemaEncoding"], "jsonschema");
        let schema: serde_json::Value =
            serde_json::from_str(channel["schema"].as_str().unwrap()).unwrap();
        assert_eq!(schema, depth.schema());
    }

    #[test]
    fn message_data_is_opcode_subscription_time_payload() {
        let frame = message_data(0x0102_0304, 0x1122_3344_5566_7788, b"{}");
        assert_eq!(
            frame,
            [
                &[
                    1u8, 4, 3, 2, 1, 0x88, 0x77, 0x66, 0x55, 0x44, 0x33, 0x22, 0x11
                ][..],
                b"{}"
            ]
            .concat()
        );
    }

    #[test]
    fn client_messages_parse_and_others_are_errors() {
        assert_eq!(
            parse(r#"{"op":"subscribe","subscriptions":[{"id":7,"channelId":3}]}"#).unwrap(),
            ClientMessage::Subscribe {
                subscriptions: vec![Subscription {
                    id: 7,
                    channel_id: 3
                }]
            }
        );
        assert_eq!(
            parse(r#"{"op":"unsubscribe","subscriptionIds":[7,8]}"#).unwrap(),
            ClientMessage::Unsubscribe {
                subscription_ids: vec![7, 8]
            }
        );
        assert!(parse(r#"{"op":"advertise","channels":[]}"#).is_err());
        assert!(parse("not json").is_err());
    }
}
