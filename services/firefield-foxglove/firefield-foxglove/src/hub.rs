//! The server's state, as a pure state machine: the channels seen so far (one per Foxglove
//! topic, advertised when its first message comes), each channel's latest message (sent at once
//! to a client that subscribes, so a viewer opened mid-mission shows the map and the fires
//! without waiting for the next ones), the clients and their subscriptions.
//!
//! Events in ([`Hub::on_sample`], [`Hub::connect`], [`Hub::on_client`], [`Hub::disconnect`]),
//! what to send to whom out.

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

use firefield_record::foxglove::{self, GridFrames};

use crate::protocol::{Channel, ClientMessage, ServerMessage, message_data};

/// A connected client's id (the server numbers them).
pub type ClientId = u64;

/// A frame for a client.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outgoing {
    /// A JSON message (`serverInfo`, `advertise`, ...): never dropped.
    Text(String),
    /// A message data frame: dropped for a client too slow to take it.
    Data(Arc<Vec<u8>>),
}

#[derive(Debug)]
struct ChannelState {
    channel: Channel,
    /// The latest message: its timestamp and JSON bytes.
    latest: Option<(u64, Arc<Vec<u8>>)>,
}

#[derive(Debug, Default)]
struct ClientState {
    /// Subscription id -> channel id.
    subscriptions: HashMap<u32, u32>,
}

/// See the module documentation.
#[derive(Debug)]
pub struct Hub {
    session_id: String,
    channels: Vec<ChannelState>,
    by_topic: HashMap<String, usize>,
    clients: BTreeMap<ClientId, ClientState>,
    frames: GridFrames,
}

fn text(m: &ServerMessage) -> Outgoing {
    // Serialising these types cannot fail: strings, numbers and maps of strings.
    Outgoing::Text(serde_json::to_string(m).unwrap_or_default())
}

fn status(level: u8, message: String) -> Outgoing {
    text(&ServerMessage::Status { level, message })
}

impl Hub {
    /// A hub for a server session named `session_id`.
    #[must_use]
    pub fn new(session_id: String) -> Self {
        Self {
            session_id,
            channels: Vec::new(),
            by_topic: HashMap::new(),
            clients: BTreeMap::new(),
            frames: GridFrames::default(),
        }
    }

    /// The channels advertised so far.
    #[must_use]
    pub fn channels(&self) -> Vec<Channel> {
        self.channels.iter().map(|c| c.channel.clone()).collect()
    }

    /// Clients connected.
    #[must_use]
    pub fn client_count(&self) -> usize {
        self.clients.len()
    }

    /// A new client: its `serverInfo` and the channels there are.
    pub fn connect(&mut self, client: ClientId) -> Vec<Outgoing> {
        self.clients.insert(client, ClientState::default());
        let mut out = vec![text(&ServerMessage::ServerInfo {
            name: "firefield".into(),
            capabilities: Vec::new(),
            supported_encodings: Vec::new(),
            metadata: BTreeMap::from([(
                "version".to_owned(),
                env!("CARGO_PKG_VERSION").to_owned(),
            )]),
            session_id: self.session_id.clone(),
        })];
        if !self.channels.is_empty() {
            out.push(text(&ServerMessage::Advertise {
                channels: self.channels(),
            }));
        }
        out
    }

    /// A client went away.
    pub fn disconnect(&mut self, client: ClientId) {
        self.clients.remove(&client);
    }

    /// A message from `client`: what to send it back (the latest message of each channel it
    /// subscribes to; a warning for what cannot be done).
    pub fn on_client(&mut self, client: ClientId, message: ClientMessage) -> Vec<Outgoing> {
        let Some(state) = self.clients.get_mut(&client) else {
            return Vec::new();
        };
        let mut out = Vec::new();
        match message {
            ClientMessage::Subscribe { subscriptions } => {
                for s in subscriptions {
                    let Some(channel) = self.channels.get(s.channel_id as usize) else {
                        out.push(status(
                            1,
                            format!("no channel {}: not subscribed", s.channel_id),
                        ));
                        continue;
                    };
                    if state.subscriptions.contains_key(&s.id) {
                        out.push(status(
                            1,
                            format!("subscription id {} is already in use", s.id),
                        ));
                        continue;
                    }
                    state.subscriptions.insert(s.id, s.channel_id);
                    if let Some((stamp, bytes)) = &channel.latest {
                        out.push(Outgoing::Data(Arc::new(message_data(s.id, *stamp, bytes))));
                    }
                }
            }
            ClientMessage::Unsubscribe { subscription_ids } => {
                for id in subscription_ids {
                    state.subscriptions.remove(&id);
                }
            }
            ClientMessage::Other => out.push(status(
                1,
                "firefield's Foxglove server only takes subscribe and unsubscribe".into(),
            )),
        }
        out
    }

    /// A firefield sample: the Foxglove messages it gives, for every client subscribed to
    /// their channels, after the advertisement of any channel it opens (to every client).
    pub fn on_sample(
        &mut self,
        key: &str,
        payload: &[u8],
        now_ns: u64,
    ) -> Vec<(ClientId, Outgoing)> {
        let mut out = Vec::new();
        for derived in self.frames.derive(key, payload) {
            let index = match self.by_topic.get(&derived.topic) {
                Some(&i) => i,
                None => {
                    let i = self.channels.len();
                    let channel = Channel {
                        id: u32::try_from(i).unwrap_or(u32::MAX),
                        topic: derived.topic.clone(),
                        encoding: foxglove::MESSAGE_ENCODING.to_owned(),
                        schema_name: derived.schema.name().to_owned(),
                        schema: derived.schema.json_schema().to_owned(),
                        schema_encoding: "jsonschema".to_owned(),
                    };
                    let advertise = text(&ServerMessage::Advertise {
                        channels: vec![channel.clone()],
                    });
                    out.extend(self.clients.keys().map(|&c| (c, advertise.clone())));
                    self.channels.push(ChannelState {
                        channel,
                        latest: None,
                    });
                    self.by_topic.insert(derived.topic.clone(), i);
                    i
                }
            };
            let bytes = Arc::new(derived.message.to_string().into_bytes());
            let channel_id = self.channels[index].channel.id;
            self.channels[index].latest = Some((now_ns, Arc::clone(&bytes)));
            for (&client, state) in &self.clients {
                for (&sub, &ch) in &state.subscriptions {
                    if ch == channel_id {
                        let frame = message_data(sub, now_ns, &bytes);
                        out.push((client, Outgoing::Data(Arc::new(frame))));
                    }
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use firefield_proto::RobotId;
    use firefield_proto::msg::{Grid, GridSpec, Header};

    use super::*;
    use crate::protocol::Subscription;

    fn grid_payload() -> (String, Vec<u8>) {
        let robot = RobotId::new("spot1").unwrap();
        let spec = GridSpec {
            width: 2,
            height: 2,
            resolution_m: 0.5,
            origin_x_m: 0.0,
            origin_y_m: 0.0,
        };
        let g = Grid::occupancy_from_u8(Header::map(1, &robot), spec, vec![0, 254, 0, 0]).unwrap();
        (
            firefield_proto::keys::occupancy(&robot),
            firefield_proto::encode(&g).unwrap(),
        )
    }

    #[test]
    fn a_channel_is_advertised_with_its_first_message_and_a_subscriber_gets_the_latest() {
        let mut hub = Hub::new("s".into());
        let hello = hub.connect(1);
        assert_eq!(hello.len(), 1, "serverInfo, no channel yet");
        let (key, payload) = grid_payload();
        let out = hub.on_sample(&key, &payload, 42);
        assert_eq!(out.len(), 1, "{out:?}");
        let Outgoing::Text(advertise) = &out[0].1 else {
            panic!("{out:?}")
        };
        assert!(
            advertise.contains("/foxglove/spot1/occupancy"),
            "{advertise}"
        );
        // Late: subscribing sends the latest grid at once.
        let got = hub.on_client(
            1,
            ClientMessage::Subscribe {
                subscriptions: vec![Subscription {
                    id: 7,
                    channel_id: 0,
                }],
            },
        );
        let [Outgoing::Data(frame)] = got.as_slice() else {
            panic!("{got:?}")
        };
        assert_eq!(&frame[..5], &[1, 7, 0, 0, 0]);
        assert_eq!(u64::from_le_bytes(frame[5..13].try_into().unwrap()), 42);
        let grid: serde_json::Value = serde_json::from_slice(&frame[13..]).unwrap();
        assert_eq!(grid["column_count"], 2);
        // The next one goes to it, and a second client sees the channel on connecting.
        let out = hub.on_sample(&key, &payload, 43);
        assert!(
            matches!(out.as_slice(), [(1, Outgoing::Data(_))]),
            "{out:?}"
        );
        assert_eq!(hub.connect(2).len(), 2);
        // Unsubscribed: nothing more.
        hub.on_client(
            1,
            ClientMessage::Unsubscribe {
                subscription_ids: vec![7],
            },
        );
        assert!(hub.on_sample(&key, &payload, 44).is_empty());
    }

    #[test]
    fn bad_requests_get_a_warning_and_change_nothing() {
        let mut hub = Hub::new("s".into());
        hub.connect(1);
        let sub = |channel_id| ClientMessage::Subscribe {
            subscriptions: vec![Subscription { id: 1, channel_id }],
        };
        let out = hub.on_client(1, sub(9));
        assert!(
            matches!(&out[..], [Outgoing::Text(t)] if t.contains("no channel 9")),
            "{out:?}"
        );
        let (key, payload) = grid_payload();
        hub.on_sample(&key, &payload, 1);
        assert!(hub.on_client(1, sub(0)).len() == 1);
        let again = hub.on_client(1, sub(0));
        assert!(matches!(&again[..], [Outgoing::Text(t)] if t.contains("already in use")));
        let other = hub.on_client(1, ClientMessage::Other);
        assert!(matches!(&other[..], [Outgoing::Text(t)] if t.contains("only takes")));
        // A payload that does not decode gives nothing.
        assert!(hub.on_sample(&key, b"\xff\x00", 2).is_empty());
        // Nor does a key with no picture.
        assert!(
            hub.on_sample("firefield/spot1/plan/goal", &payload, 3)
                .is_empty()
        );
        hub.disconnect(1);
        assert_eq!(hub.client_count(), 0);
    }
}
