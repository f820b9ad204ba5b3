//! The Foxglove server on real sessions, with a WebSocket client that speaks the protocol as
//! the Foxglove app does: it lists the channels, subscribes to the occupancy grid and decodes
//! a message.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use firefield_bus::{Bus, BusConfig};
use firefield_foxglove::{FoxgloveOptions, FoxgloveServer};
use firefield_proto::RobotId;
use firefield_proto::keys::topic;
use firefield_proto::msg::{Grid, GridSpec, Header};
use futures_util::{SinkExt as _, StreamExt as _};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest as _;

const WAIT: Duration = Duration::from_secs(10);

type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn within<T>(what: &str, f: impl Future<Output = T>) -> T {
    tokio::time::timeout(WAIT, f)
        .await
        .unwrap_or_else(|_| panic!("{what}: timed out"))
}

fn spot() -> RobotId {
    RobotId::new("spot1").unwrap()
}

fn grid(stamp_ns: u64) -> Grid {
    let spec = GridSpec {
        width: 3,
        height: 2,
        resolution_m: 0.25,
        origin_x_m: -1.0,
        origin_y_m: 2.0,
    };
    Grid::occupancy_from_u8(
        Header::map(stamp_ns, &spot()),
        spec,
        vec![0, 254, 127, 0, 0, 255],
    )
    .unwrap()
}

async fn connect(addr: std::net::SocketAddr, protocol: Option<&str>) -> Result<Socket, String> {
    let mut request = format!("ws://{addr}/").into_client_request().unwrap();
    if let Some(p) = protocol {
        request
            .headers_mut()
            .insert("sec-websocket-protocol", p.parse().unwrap());
    }
    match within("the connection", tokio_tungstenite::connect_async(request)).await {
        Ok((socket, response)) => {
            let chosen = response
                .headers()
                .get("sec-websocket-protocol")
                .map(|v| v.to_str().unwrap().to_owned());
            assert_eq!(chosen.as_deref(), Some("foxglove.websocket.v1"));
            Ok(socket)
        }
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => Err(r.status().to_string()),
        Err(e) => Err(e.to_string()),
    }
}

/// The next text message with `op`.
async fn next_op(socket: &mut Socket, op: &str) -> Value {
    within(op, async {
        loop {
            match socket.next().await.unwrap().unwrap() {
                Message::Text(t) => {
                    let v: Value = serde_json::from_str(&t).unwrap();
                    if v["op"] == op {
                        return v;
                    }
                }
                Message::Binary(_) | Message::Ping(_) | Message::Pong(_) | Message::Frame(_) => {}
                Message::Close(c) => panic!("closed: {c:?}"),
            }
        }
    })
    .await
}

/// The next message data frame: subscription id, timestamp, JSON.
async fn next_data(socket: &mut Socket) -> (u32, u64, Value) {
    within("a message data frame", async {
        loop {
            if let Message::Binary(b) = socket.next().await.unwrap().unwrap() {
                assert_eq!(b[0], 1, "opcode");
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                let ts = u64::from_le_bytes(b[5..13].try_into().unwrap());
                return (sub, ts, serde_json::from_slice(&b[13..]).unwrap());
            }
        }
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_foxglove_app_lists_the_channels_subscribes_to_the_grid_and_decodes_it() {
    let bus = within("the bus", Bus::open(&BusConfig::loopback_test(spot())))
        .await
        .unwrap();
    let server = within(
        "the server",
        FoxgloveServer::start(
            &bus,
            "127.0.0.1:0".parse().unwrap(),
            FoxgloveOptions::default(),
        ),
    )
    .await
    .unwrap();
    let addr = server.local_addr();

    // Without the subprotocol: refused, with a reason.
    let refused = connect(addr, None).await.unwrap_err();
    assert!(refused.contains("400"), "{refused}");

    let mut app = connect(addr, Some("foxglove.websocket.v1")).await.unwrap();
    let info = next_op(&mut app, "serverInfo").await;
    assert_eq!(info["name"], "firefield");
    assert!(info["capabilities"].is_array(), "{info}");

    // A grid on the bus opens its channel.
    let grids = bus.publisher(topic::OCCUPANCY, false).await.unwrap();
    grids.put(&grid(1_000)).await.unwrap();
    let advertise = next_op(&mut app, "advertise").await;
    let channel = &advertise["channels"][0];
    assert_eq!(channel["topic"], "/foxglove/spot1/occupancy", "{advertise}");
    assert_eq!(channel["encoding"], "json");
    assert_eq!(channel["schemaName"], "foxglove.Grid");
    assert_eq!(channel["schemaEncoding"], "jsonschema");
    let schema: Value = serde_json::from_str(channel["schema"].as_str().unwrap()).unwrap();
    assert_eq!(schema["type"], "object", "{schema}");

    // Subscribed late: the latest grid at once, then the next.
    let id = channel["id"].clone();
    app.send(Message::Text(
        json!({"op": "subscribe", "subscriptions": [{"id": 9, "channelId": id}]})
            .to_string()
            .into(),
    ))
    .await
    .unwrap();
    let (sub, ts, g) = next_data(&mut app).await;
    assert_eq!(sub, 9);
    assert!(ts > 0);
    assert_eq!(g["frame_id"], "map");
    assert_eq!(g["column_count"], 3);
    assert_eq!(g["cell_size"]["x"], 0.25);
    assert_eq!(g["pose"]["position"]["x"], -1.0);
    assert_eq!(g["pose"]["position"]["y"], 2.0);
    use base64::Engine as _;
    let data = base64::engine::general_purpose::STANDARD
        .decode(g["data"].as_str().unwrap())
        .unwrap();
    assert_eq!(data.len(), 6, "one byte a cell");
    grids.put(&grid(2_000)).await.unwrap();
    let (sub, _, g2) = next_data(&mut app).await;
    assert_eq!(sub, 9);
    assert_eq!(g2["timestamp"]["nsec"], 2_000, "{g2}");

    // A second viewer opened now is told of the channel on connecting.
    let mut second = connect(addr, Some("foxglove.websocket.v1")).await.unwrap();
    next_op(&mut second, "serverInfo").await;
    let advertised = next_op(&mut second, "advertise").await;
    assert_eq!(
        advertised["channels"][0]["topic"],
        "/foxglove/spot1/occupancy"
    );
    // What it cannot do gets a warning, and the connection stays.
    second
        .send(Message::Text(
            json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 99}]})
                .to_string()
                .into(),
        ))
        .await
        .unwrap();
    let status = next_op(&mut second, "status").await;
    assert_eq!(status["level"], 1);
    assert!(
        status["message"].as_str().unwrap().contains("99"),
        "{status}"
    );

    within("the server to stop", server.stop()).await;
    bus.close().await;
}
