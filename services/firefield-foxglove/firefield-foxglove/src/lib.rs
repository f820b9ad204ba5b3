//! Foxglove, live (docs/foxglove.md): a Foxglove WebSocket server (`foxglove.websocket.v1`, as
//! foxglove_bridge speaks it for ROS) that shows a running mission in the Foxglove app with the
//! channels a recording has (`firefield_record::foxglove`): the grids, the scene with the fires,
//! the path and the robot, the thermal cloud and the robot's transform, JSON with firefield's
//! JSON Schemas of the Foxglove types.
//!
//! [`FoxgloveServer::start`] subscribes `firefield/**` (or one robot's keys) on a
//! [`firefield_bus::Bus`] and serves WebSocket clients on a TCP address. Each channel is
//! advertised with its first message; a client that subscribes gets the channel's latest
//! message at once, then every new one. A client too slow for the data has frames dropped
//! (counted, [`FoxgloveServer::dropped`]) rather than slowing the mission; one that cannot take
//! the protocol's own messages is disconnected.
//!
//! ```no_run
//! # async fn demo(bus: &firefield_bus::Bus) -> Result<(), firefield_foxglove::FoxgloveError> {
//! use firefield_foxglove::{FoxgloveOptions, FoxgloveServer};
//! let server = FoxgloveServer::start(bus, "127.0.0.1:8765".parse().unwrap(), FoxgloveOptions::default()).await?;
//! println!("open ws://{} in Foxglove", server.local_addr());
//! // ... the mission ...
//! server.stop().await;
//! # Ok(()) }
//! ```

#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used))]

pub mod hub;
pub mod protocol;

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{ConnectInfo, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use firefield_bus::{Bus, RawSubscriber};
use firefield_proto::RobotId;
use firefield_proto::keys;
use tokio::sync::mpsc;

use crate::hub::{ClientId, Hub, Outgoing};
use crate::protocol::{ClientMessage, SUBPROTOCOL};

/// Why the server did not start.
#[derive(Debug, thiserror::Error)]
pub enum FoxgloveError {
    #[error("cannot listen on {addr}: {reason}")]
    Listen { addr: SocketAddr, reason: String },
    #[error("cannot subscribe {key}: {reason}")]
    Subscribe { key: String, reason: String },
}

/// What the server shows.
#[derive(Debug, Clone, Default)]
pub struct FoxgloveOptions {
    /// Only this robot's keys (`firefield/{robot}/**`); every robot's when `None`.
    pub robot: Option<RobotId>,
}

/// Frames queued per client before data frames are dropped for it.
const CLIENT_QUEUE: usize = 512;
/// Samples queued between Zenoh's callback and the hub.
const SAMPLE_QUEUE: usize = 1024;

enum Event {
    Sample {
        key: String,
        payload: Vec<u8>,
    },
    Connect {
        client: ClientId,
        tx: mpsc::Sender<Outgoing>,
    },
    Client {
        client: ClientId,
        message: ClientMessage,
    },
    Disconnect {
        client: ClientId,
    },
}

#[derive(Clone)]
struct Shared {
    events: mpsc::Sender<Event>,
    next_client: Arc<AtomicU64>,
}

/// A running server (see the crate documentation).
pub struct FoxgloveServer {
    addr: SocketAddr,
    subscriber: RawSubscriber,
    stop: tokio::sync::watch::Sender<bool>,
    tasks: tokio::task::JoinSet<()>,
    dropped: Arc<AtomicU64>,
}

impl std::fmt::Debug for FoxgloveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FoxgloveServer")
            .field("addr", &self.addr)
            .finish_non_exhaustive()
    }
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

impl FoxgloveServer {
    /// Listens on `addr` (port 0: a free one, see [`FoxgloveServer::local_addr`]) and subscribes
    /// the keys on `bus`.
    pub async fn start(
        bus: &Bus,
        addr: SocketAddr,
        options: FoxgloveOptions,
    ) -> Result<Self, FoxgloveError> {
        let listener =
            tokio::net::TcpListener::bind(addr)
                .await
                .map_err(|e| FoxgloveError::Listen {
                    addr,
                    reason: e.to_string(),
                })?;
        let local = listener.local_addr().map_err(|e| FoxgloveError::Listen {
            addr,
            reason: e.to_string(),
        })?;
        let (events, mut inbox) = mpsc::channel::<Event>(SAMPLE_QUEUE);
        let dropped = Arc::new(AtomicU64::new(0));
        let key = options
            .robot
            .as_ref()
            .map_or_else(keys::fleet_all, keys::all);
        let (tx, lost) = (events.clone(), Arc::clone(&dropped));
        let subscriber = bus
            .subscribe_raw(key.clone(), move |sample| {
                let Some(payload) = sample.payload else {
                    return;
                };
                let event = Event::Sample {
                    key: sample.key,
                    payload,
                };
                if tx.try_send(event).is_err() {
                    let n = lost.fetch_add(1, Ordering::Relaxed) + 1;
                    if n.is_power_of_two() {
                        tracing::warn!(dropped = n, "Foxglove server behind: samples dropped");
                    }
                }
            })
            .await
            .map_err(|e| FoxgloveError::Subscribe {
                key: key.clone(),
                reason: e.to_string(),
            })?;
        let (stop, stopped) = tokio::sync::watch::channel(false);
        let mut tasks = tokio::task::JoinSet::new();
        let data_dropped = Arc::clone(&dropped);
        let mut hub_stopped = stopped.clone();
        tasks.spawn(async move {
            let mut hub = Hub::new(format!("{:x}", now_ns()));
            let mut clients: std::collections::HashMap<ClientId, mpsc::Sender<Outgoing>> =
                std::collections::HashMap::new();
            loop {
                let event = tokio::select! {
                    _ = hub_stopped.changed() => break,
                    event = inbox.recv() => match event {
                        Some(event) => event,
                        None => break,
                    },
                };
                let sends: Vec<(ClientId, Outgoing)> = match event {
                    Event::Sample { key, payload } => hub.on_sample(&key, &payload, now_ns()),
                    Event::Connect { client, tx } => {
                        clients.insert(client, tx);
                        hub.connect(client)
                            .into_iter()
                            .map(|o| (client, o))
                            .collect()
                    }
                    Event::Client { client, message } => hub
                        .on_client(client, message)
                        .into_iter()
                        .map(|o| (client, o))
                        .collect(),
                    Event::Disconnect { client } => {
                        hub.disconnect(client);
                        clients.remove(&client);
                        Vec::new()
                    }
                };
                for (client, out) in sends {
                    let Some(tx) = clients.get(&client) else {
                        continue;
                    };
                    let is_text = matches!(out, Outgoing::Text(_));
                    if tx.try_send(out).is_err() {
                        if is_text {
                            // It cannot keep up with the protocol itself: let it go (its
                            // connection closes when its queue is dropped).
                            tracing::warn!(client, "Foxglove client too slow: disconnected");
                            hub.disconnect(client);
                            clients.remove(&client);
                        } else {
                            data_dropped.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                }
            }
        });
        let shared = Shared {
            events,
            next_client: Arc::new(AtomicU64::new(1)),
        };
        let app = axum::Router::new().fallback(upgrade).with_state(shared);
        let mut serve_stopped = stopped;
        tasks.spawn(async move {
            let serve = axum::serve(
                listener,
                app.into_make_service_with_connect_info::<SocketAddr>(),
            )
            .with_graceful_shutdown(async move {
                let _ = serve_stopped.changed().await;
            });
            if let Err(e) = serve.await {
                tracing::error!(error = %e, "Foxglove server stopped");
            }
        });
        tracing::info!(addr = %local, key, "Foxglove WebSocket server up");
        Ok(Self {
            addr: local,
            subscriber,
            stop,
            tasks,
            dropped,
        })
    }

    /// The address listened on.
    #[must_use]
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Samples and data frames dropped so far (the server or a client behind).
    #[must_use]
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Stops serving: the subscription is undeclared and every connection closed.
    pub async fn stop(mut self) {
        if let Err(e) = self.subscriber.close().await {
            tracing::warn!(error = %e, "cannot undeclare the Foxglove server's subscriber");
        }
        let _ = self.stop.send(true);
        // Open connections do not end the graceful shutdown by themselves.
        let deadline = tokio::time::sleep(std::time::Duration::from_secs(2));
        tokio::pin!(deadline);
        loop {
            tokio::select! {
                () = &mut deadline => {
                    self.tasks.abort_all();
                    break;
                }
                next = self.tasks.join_next() => if next.is_none() { break },
            }
        }
    }
}

/// Whether the client asked for the protocol (`Sec-WebSocket-Protocol`).
fn asks_for_protocol(headers: &HeaderMap) -> bool {
    headers
        .get_all(axum::http::header::SEC_WEBSOCKET_PROTOCOL)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| p.trim() == SUBPROTOCOL)
}

async fn upgrade(
    State(shared): State<Shared>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    headers: HeaderMap,
    ws: Result<WebSocketUpgrade, axum::extract::ws::rejection::WebSocketUpgradeRejection>,
) -> Response {
    let Ok(ws) = ws else {
        return (
            StatusCode::BAD_REQUEST,
            format!("a Foxglove WebSocket server: connect with the {SUBPROTOCOL} subprotocol\n"),
        )
            .into_response();
    };
    if !asks_for_protocol(&headers) {
        return (
            StatusCode::BAD_REQUEST,
            format!("ask for the WebSocket subprotocol {SUBPROTOCOL}\n"),
        )
            .into_response();
    }
    ws.protocols([SUBPROTOCOL])
        .on_upgrade(move |socket| connection(socket, shared, peer))
}

async fn connection(mut socket: WebSocket, shared: Shared, peer: SocketAddr) {
    let client = shared.next_client.fetch_add(1, Ordering::Relaxed);
    let (tx, mut rx) = mpsc::channel(CLIENT_QUEUE);
    if shared
        .events
        .send(Event::Connect { client, tx })
        .await
        .is_err()
    {
        return;
    }
    tracing::info!(client, %peer, "Foxglove client connected");
    loop {
        tokio::select! {
            out = rx.recv() => {
                let Some(out) = out else { break };
                let message = match out {
                    Outgoing::Text(t) => Message::Text(t.into()),
                    Outgoing::Data(d) => Message::Binary(d.as_ref().clone().into()),
                };
                if socket.send(message).await.is_err() {
                    break;
                }
            }
            incoming = socket.recv() => {
                let message = match incoming {
                    Some(Ok(Message::Text(t))) => match serde_json::from_str::<ClientMessage>(&t) {
                        Ok(m) => m,
                        Err(e) => {
                            tracing::warn!(client, error = %e, "Foxglove client sent an unreadable message");
                            ClientMessage::Other
                        }
                    },
                    Some(Ok(Message::Binary(_))) => ClientMessage::Other,
                    Some(Ok(Message::Close(_)) | Err(_)) | None => break,
                    Some(Ok(_)) => continue,
                };
                if shared.events.send(Event::Client { client, message }).await.is_err() {
                    break;
                }
            }
        }
    }
    let _ = shared.events.send(Event::Disconnect { client }).await;
    tracing::info!(client, %peer, "Foxglove client gone");
}
