//! The parts of the Foxglove WebSocket protocol (`foxglove.websocket.v1`) this server speaks:
//! `serverInfo`, `advertise`, `unadvertise` and `status` out as JSON text, `subscribe` and
//! `unsubscribe` in, and message data out as binary frames.

use serde::{Deserialize, Serialize};

/// The WebSocket subprotocol a client must ask for.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// The binary opcode of a message data frame.
pub const MESSAGE_DATA: u8 = 0x01;

/// A channel as advertised.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Channel {
    pub id: u32,
    pub topic: String,
    /// `json`.
    pub encoding: String,
    /// `foxglove.Grid`, ...
    pub schema_name: String,
    /// The JSON Schema text.
    pub schema: String,
    /// `jsonschema`.
    pub schema_encoding: String,
}

/// A message from the server, as JSON text.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "camelCase")]
pub enum ServerMessage {
    #[serde(rename_all = "camelCase")]
    ServerInfo {
        name: String,
        capabilities: Vec<String>,
        supported_encodings: Vec<String>,
        metadata: std::collections::BTreeMap<String, String>,
        session_id: String,
    },
    Advertise {
        channels: Vec<Channel>,
    },
    #[serde(rename_all = "camelCase")]
    Unadvertise {
        channel_ids: Vec<u32>,
    },
    /// `level`: 0 info, 1 warning, 2 error.
    Status {
        level: u8,
        message: String,
    },
}

/// One subscription a client asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Subscription {
    /// The client's id for it (message data frames carry it).
    pub id: u32,
    pub channel_id: u32,
}

/// A message from a client, as JSON text. Operations this server does not offer are read as
/// [`ClientMessage::Other`] and answered with a warning status.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "camelCase")]
pub enum ClientMessage {
    Subscribe {
        subscriptions: Vec<Subscription>,
    },
    #[serde(rename_all = "camelCase")]
    Unsubscribe {
        subscription_ids: Vec<u32>,
    },
    #[serde(other)]
    Other,
}

/// A message data frame: opcode, subscription id (u32 LE), timestamp (u64 LE, ns), payload.
#[must_use]
pub fn message_data(subscription: u32, timestamp_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut frame = Vec::with_capacity(13 + payload.len());
    frame.push(MESSAGE_DATA);
    frame.extend_from_slice(&subscription.to_le_bytes());
    frame.extend_from_slice(&timestamp_ns.to_le_bytes());
    frame.extend_from_slice(payload);
    frame
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_are_spelt_as_the_protocol_spells_them() {
        let advertise = ServerMessage::Advertise {
            channels: vec![Channel {
                id: 3,
                topic: "/foxglove/spot1/occupancy".into(),
                encoding: "json".into(),
                schema_name: "foxglove.Grid".into(),
                schema: "{}".into(),
                schema_encoding: "jsonschema".into(),
            }],
        };
        let text = serde_json::to_value(&advertise).unwrap();
        assert_eq!(text["op"], "advertise");
        assert_eq!(text["channels"][0]["schemaName"], "foxglove.Grid");
        assert_eq!(text["channels"][0]["schemaEncoding"], "jsonschema");
        let info = ServerMessage::ServerInfo {
            name: "firefield".into(),
            capabilities: Vec::new(),
            supported_encodings: Vec::new(),
            metadata: std::collections::BTreeMap::new(),
            session_id: "1".into(),
        };
        let text = serde_json::to_value(&info).unwrap();
        assert_eq!(text["op"], "serverInfo");
        assert!(text["supportedEncodings"].is_array());
        assert_eq!(text["sessionId"], "1");
        let un = serde_json::to_value(ServerMessage::Unadvertise {
            channel_ids: vec![1],
        })
        .unwrap();
        assert_eq!(un["channelIds"][0], 1);

        let sub: ClientMessage =
            serde_json::from_str(r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":3}]}"#)
                .unwrap();
        assert_eq!(
            sub,
            ClientMessage::Subscribe {
                subscriptions: vec![Subscription {
                    id: 0,
                    channel_id: 3
                }]
            }
        );
        let unsub: ClientMessage =
            serde_json::from_str(r#"{"op":"unsubscribe","subscriptionIds":[0]}"#).unwrap();
        assert_eq!(
            unsub,
            ClientMessage::Unsubscribe {
                subscription_ids: vec![0]
            }
        );
        let other: ClientMessage =
            serde_json::from_str(r#"{"op":"advertise","channels":[]}"#).unwrap();
        assert_eq!(other, ClientMessage::Other);
    }

    #[test]
    fn a_data_frame_is_opcode_subscription_timestamp_payload() {
        let frame = message_data(0x0102_0304, 0x1122_3344_5566_7788, b"{}");
        assert_eq!(
            frame,
            [
                0x01, 0x04, 0x03, 0x02, 0x01, 0x88, 0x77, 0x66, 0x55, 0x44, 0x33, 0x22, 0x11, b'{',
                b'}'
            ]
        );
    }
}
