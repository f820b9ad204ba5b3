//! The WebSocket stream over a real TCP server: updates as they happen, throttled grids,
//! commands and their replies, tokens and the origin check.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::float_cmp,
    clippy::too_many_lines
)]

mod common;

use std::net::SocketAddr;
use std::time::Duration;

use base64::Engine as _;
use common::{Harness, OPERATOR, STAMP_NS, VIEWER, WAIT, recv};
use firefield_gateway::GatewayOptions;
use firefield_proto::keys::topic;
use firefield_proto::msg::{Grid, GridSpec, Header, Pose};
use futures_util::{SinkExt as _, StreamExt as _};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest as _;

type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

struct Served {
    h: Harness,
    addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    server: tokio::task::JoinHandle<()>,
}

/// A harness whose gateway serves on a loopback port.
async fn serve(options: GatewayOptions) -> Served {
    let h = Harness::start(options).await;
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let gateway = h.gateway.clone();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(async move {
        gateway
            .serve(listener, async move {
                let _ = stopped.await;
            })
            .await
            .unwrap();
    });
    Served {
        h,
        addr,
        stop: Some(stop),
        server,
    }
}

async fn connect(addr: SocketAddr, query: &str, origin: Option<&str>) -> Result<Socket, String> {
    let url = format!("ws://{addr}/api/v1/robots/spot1/stream{query}");
    let mut request = url.into_client_request().unwrap();
    if let Some(o) = origin {
        request.headers_mut().insert("origin", o.parse().unwrap());
    }
    match tokio::time::timeout(WAIT, tokio_tungstenite::connect_async(request)).await {
        Ok(Ok((socket, _))) => Ok(socket),
        Ok(Err(tokio_tungstenite::tungstenite::Error::Http(response))) => {
            let body = response
                .body()
                .as_ref()
                .map(|b| String::from_utf8_lossy(b).into_owned())
                .unwrap_or_default();
            Err(format!("{} {body}", response.status().as_u16()))
        }
        Ok(Err(e)) => Err(e.to_string()),
        Err(_) => Err("timed out".to_owned()),
    }
}

/// The next JSON message of `type` (others are skipped).
async fn next_of(socket: &mut Socket, kind: &str) -> Value {
    next_of_either(socket, kind, kind).await
}

/// The next JSON message of type `a` or `b` (others are skipped).
async fn next_of_either(socket: &mut Socket, a: &str, b: &str) -> Value {
    let deadline = tokio::time::Instant::now() + WAIT;
    loop {
        let frame = tokio::time::timeout_at(deadline, socket.next())
            .await
            .unwrap_or_else(|_| panic!("timed out waiting for a {a} or {b} message"))
            .expect("the stream ended")
            .unwrap();
        if let Message::Text(text) = frame {
            let v: Value = serde_json::from_str(text.as_str()).unwrap();
            if v["type"] == a || v["type"] == b {
                return v;
            }
        }
    }
}

async fn send(socket: &mut Socket, v: &Value) {
    socket
        .send(Message::Text(v.to_string().into()))
        .await
        .unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_stream_sends_state_then_every_update() {
    let s = serve(GatewayOptions::default()).await;
    let mut ws = connect(s.addr, "", None).await.unwrap();
    let hello = next_of(&mut ws, "hello").await;
    assert_eq!(
        (hello["robot_id"].as_str(), hello["role"].as_str()),
        (Some("spot1"), Some("operator"))
    );
    assert_eq!(hello["grid_hz"], 2.0);
    let state = next_of(&mut ws, "state").await;
    assert_eq!(state["state"]["robot_id"], "spot1");
    assert!(state["state"]["pose"].is_null());

    let header = Header::map(STAMP_NS + 7, &common::spot());
    s.h.robot
        .pose
        .put(&Pose::new(header, 1.5, -2.0, 0.0, 0.25))
        .await
        .unwrap();
    let pose = next_of(&mut ws, "pose").await;
    assert_eq!(pose["pose"]["x_m"], 1.5);
    assert_eq!(pose["pose"]["stamp_ns"], STAMP_NS + 7);

    // The grid, with its cells.
    let (occupancy, flux) = common::grids(STAMP_NS + 9);
    s.h.robot.heat_flux.put(&flux).await.unwrap();
    s.h.robot.occupancy.put(&occupancy).await.unwrap();
    let b64 = base64::engine::general_purpose::STANDARD;
    let grid = loop {
        let g = next_of(&mut ws, "grid").await;
        if !g["grid"]["heat_flux_b64"].is_null() {
            break g;
        }
    };
    let g = &grid["grid"];
    assert_eq!(
        (g["width"].as_u64(), g["height"].as_u64()),
        (Some(200), Some(200))
    );
    assert_eq!(g["stamp_ns"], STAMP_NS + 9);
    let cells = b64.decode(g["occupancy_b64"].as_str().unwrap()).unwrap();
    assert_eq!(cells, occupancy.data);
    let flux_bytes = b64.decode(g["heat_flux_b64"].as_str().unwrap()).unwrap();
    assert_eq!(flux_bytes, flux.data);
    assert_eq!(g["heat_flux_max_w_m2"], 4100.0);
    let fire = common::fires_message(STAMP_NS + 10, vec![common::observed_fire(1)]);
    s.h.robot.fires.put(&fire).await.unwrap();
    let fires = next_of(&mut ws, "fires").await;
    assert_eq!(fires["fires"]["fires"][0]["id"], 1);
    assert!(
        fires["fires"]["fires"][0]["safe_distance_m"]
            .as_f64()
            .unwrap()
            > 0.9
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn grids_are_throttled_to_the_rate_the_client_asks() {
    let s = serve(GatewayOptions::default()).await;
    s.h.publish_state().await;
    let mut ws = connect(s.addr, "?grid_hz=2", None).await.unwrap();
    let first = next_of(&mut ws, "grid").await;
    assert_eq!(first["grid"]["stamp_ns"], STAMP_NS);
    // Twenty changes in a burst: at 2 Hz, one or two grids in the next 0.9 s, the newest last.
    let last_stamp = STAMP_NS + 20;
    for i in 1..=20 {
        let (o, _) = common::grids(STAMP_NS + i);
        s.h.robot.occupancy.put(&o).await.unwrap();
    }
    // Full grids are bulk and Zenoh drops a put its queue has no room for (the field's
    // republish makes up for it): the newest is put again, as the republish would, until seen.
    let republish = {
        let occupancy = s.h.robot.occupancy.clone();
        let (newest, _) = common::grids(last_stamp);
        tokio::spawn(async move {
            loop {
                tokio::time::sleep(Duration::from_millis(500)).await;
                occupancy.put(&newest).await.unwrap();
            }
        })
    };
    let start = tokio::time::Instant::now();
    let mut stamps = Vec::new();
    loop {
        let g = next_of(&mut ws, "grid").await;
        stamps.push(g["grid"]["stamp_ns"].as_u64().unwrap());
        if stamps.last() == Some(&last_stamp) {
            break;
        }
    }
    republish.abort();
    let elapsed = start.elapsed();
    assert!(
        stamps.len() <= 2 + (elapsed.as_secs_f64() * 2.0) as usize,
        "{stamps:?} in {elapsed:?}"
    );
    assert!(stamps.windows(2).all(|w| w[0] < w[1]), "{stamps:?}");

    // A client that wants no grids gets none (the pose after them still arrives).
    send(
        &mut ws,
        &json!({"type": "subscribe", "grid_hz": 0, "request_id": "s1"}),
    )
    .await;
    let reply = next_of(&mut ws, "reply").await;
    assert_eq!(
        (reply["request_id"].as_str(), reply["status"].as_u64()),
        (Some("s1"), Some(200))
    );
    let (o, _) = common::grids(STAMP_NS + 99);
    s.h.robot.occupancy.put(&o).await.unwrap();
    tokio::time::sleep(Duration::from_millis(700)).await;
    let header = Header::map(STAMP_NS + 100, &common::spot());
    s.h.robot
        .pose
        .put(&Pose::new(header, 0.0, 0.0, 0.0, 0.0))
        .await
        .unwrap();
    loop {
        let frame = tokio::time::timeout(WAIT, ws.next())
            .await
            .unwrap()
            .unwrap()
            .unwrap();
        let Message::Text(text) = frame else { continue };
        let v: Value = serde_json::from_str(text.as_str()).unwrap();
        assert_ne!(v["type"], "grid", "grids were turned off");
        if v["type"] == "pose" && v["pose"]["stamp_ns"] == STAMP_NS + 100 {
            break;
        }
    }
    // A bad rate is refused.
    send(
        &mut ws,
        &json!({"type": "subscribe", "grid_hz": -1, "request_id": 4}),
    )
    .await;
    let reply = next_of(&mut ws, "reply").await;
    assert_eq!(
        (reply["request_id"].as_u64(), reply["status"].as_u64()),
        (Some(4), Some(400))
    );
    let e = connect(s.addr, "?grid_hz=abc", None)
        .await
        .map(|_| ())
        .unwrap_err();
    assert!(e.starts_with("400"), "{e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn commands_over_the_stream_answer_as_the_routes_do() {
    let mut s = serve(GatewayOptions {
        tokens: Some(common::tokens()),
        ..GatewayOptions::default()
    })
    .await;
    s.h.publish_state().await;
    let mut ws = connect(s.addr, &format!("?access_token={OPERATOR}"), None)
        .await
        .unwrap();
    assert_eq!(next_of(&mut ws, "hello").await["role"], "operator");
    send(
        &mut ws,
        &json!({"type": "goal", "request_id": "g1", "x_m": 5.0, "y_m": 1.6}),
    )
    .await;
    // The reply and the goal's update, in either order: the gateway records the goal (and
    // tells the streams) before it replies, so the update may come first.
    let mut reply = None;
    let mut update = None;
    while reply.is_none() || update.is_none() {
        let v = next_of_either(&mut ws, "reply", "goal").await;
        if v["type"] == "reply" {
            reply = Some(v);
        } else {
            update = Some(v);
        }
    }
    let (reply, update) = (reply.unwrap(), update.unwrap());
    assert_eq!(reply["request_id"], "g1");
    assert_eq!(reply["status"], 202);
    let goal = recv(&mut s.h.robot.goals).await;
    assert_eq!(reply["body"]["goal_id"], goal.goal_id.as_str());
    // The goal the gateway sent comes back as an update.
    assert_eq!(update["goal"]["goal_id"], goal.goal_id.as_str());

    send(
        &mut ws,
        &json!({"type": "goal", "request_id": "g2", "x_m": 0.05, "y_m": 5.05}),
    )
    .await;
    let reply = next_of(&mut ws, "reply").await;
    assert_eq!(reply["status"], 422);
    assert_eq!(
        reply["body"]["error"],
        "goal receives 4.1 kW/m², above the 2.5 kW/m² limit at caution 1.0"
    );
    send(
        &mut ws,
        &json!({"type": "config", "request_id": "c", "caution": 2}),
    )
    .await;
    let reply = next_of(&mut ws, "reply").await;
    assert_eq!(
        (reply["status"].as_u64(), reply["body"]["caution"].as_f64()),
        (Some(200), Some(2.0))
    );
    send(&mut ws, &json!({"type": "stop", "request_id": "s"})).await;
    assert_eq!(next_of(&mut ws, "reply").await["status"], 202);
    assert!(recv(&mut s.h.robot.stops).await.is_stop());
    send(
        &mut ws,
        &json!({"type": "fire_clear", "request_id": "f", "fire_id": 42}),
    )
    .await;
    let reply = next_of(&mut ws, "reply").await;
    assert_eq!(reply["status"], 404, "{reply}");
    for bad in [
        r#"{"type": "launch"}"#,
        "not json",
        r#"{"type": "goal", "x_m": 1}"#,
    ] {
        ws.send(Message::Text(bad.into())).await.unwrap();
        let reply = next_of(&mut ws, "reply").await;
        assert_eq!(reply["status"], 400, "{bad}: {reply}");
        assert!(reply["body"]["error"].is_string());
    }

    // A viewer reads, and is refused when it commands.
    let mut viewer = connect(s.addr, &format!("?access_token={VIEWER}"), None)
        .await
        .unwrap();
    assert_eq!(next_of(&mut viewer, "hello").await["role"], "viewer");
    send(
        &mut viewer,
        &json!({"type": "goal", "request_id": 1, "x_m": 5.0, "y_m": 1.6}),
    )
    .await;
    let reply = next_of(&mut viewer, "reply").await;
    assert_eq!(reply["status"], 403);
    assert!(
        s.h.robot.goals.try_recv().is_none(),
        "the viewer's goal did not go out"
    );

    // The server closes its streams when it shuts down.
    s.stop.take().unwrap().send(()).unwrap();
    let closed = tokio::time::timeout(WAIT, async {
        while let Some(Ok(frame)) = ws.next().await {
            if matches!(frame, Message::Close(_)) {
                return true;
            }
        }
        true
    })
    .await
    .unwrap();
    assert!(closed);
    tokio::time::timeout(WAIT, s.server).await.unwrap().unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_stream_checks_tokens_and_origins() {
    let s = serve(GatewayOptions {
        tokens: Some(common::tokens()),
        allowed_origins: vec!["https://console.example".to_owned()],
        ..GatewayOptions::default()
    })
    .await;
    let e = connect(s.addr, "", None).await.map(|_| ()).unwrap_err();
    assert!(e.starts_with("401"), "{e}");
    let e = connect(s.addr, "?access_token=wrong", None)
        .await
        .map(|_| ())
        .unwrap_err();
    assert!(e.starts_with("401"), "{e}");
    let token = format!("?access_token={VIEWER}");
    let e = connect(s.addr, &token, Some("http://evil.example"))
        .await
        .map(|_| ())
        .unwrap_err();
    assert!(e.starts_with("403") && e.contains("origin"), "{e}");
    // The gateway's own page, and an allowed origin, may connect.
    let own = format!("http://{}", s.addr);
    connect(s.addr, &token, Some(&own)).await.unwrap();
    connect(s.addr, &token, Some("https://console.example"))
        .await
        .unwrap();
}

/// A 600 × 600 map (0.36 MB of occupancy, 1.44 MB of heat flux: large enough for windows),
/// every cell free at 500 W/m², with `changes` of (cell, occupancy, flux).
fn map_grids(stamp_ns: u64, changes: &[(usize, u8, f32)]) -> (Grid, Grid) {
    let spec = GridSpec {
        width: 600,
        height: 600,
        resolution_m: 0.1,
        origin_x_m: -30.0,
        origin_y_m: -30.0,
    };
    let mut occupancy = vec![0_u8; 600 * 600];
    let mut flux = vec![500.0_f32; 600 * 600];
    for &(i, o, q) in changes {
        occupancy[i] = o;
        flux[i] = q;
    }
    let header = Header::map(stamp_ns, &common::spot());
    (
        Grid::occupancy_from_u8(header.clone(), spec, occupancy).unwrap(),
        Grid::heat_flux_from_f32(header, spec, &flux).unwrap(),
    )
}

/// What a console holds: both layers' bytes, patched by each `grid_update`.
struct Held {
    stamp_ns: u64,
    width: usize,
    occupancy: Vec<u8>,
    flux: Vec<u8>,
}

impl Held {
    fn from_grid(g: &Value) -> Self {
        let b64 = base64::engine::general_purpose::STANDARD;
        Self {
            stamp_ns: g["stamp_ns"].as_u64().unwrap(),
            width: usize::try_from(g["width"].as_u64().unwrap()).unwrap(),
            occupancy: b64.decode(g["occupancy_b64"].as_str().unwrap()).unwrap(),
            flux: b64.decode(g["heat_flux_b64"].as_str().unwrap()).unwrap(),
        }
    }

    /// Applies an update on the grid held; its window's cells count.
    fn apply(&mut self, u: &Value) -> usize {
        let b64 = base64::engine::general_purpose::STANDARD;
        assert_eq!(u["base_stamp_ns"].as_u64(), Some(self.stamp_ns), "{u}");
        let n = |k: &str| usize::try_from(u[k].as_u64().unwrap()).unwrap();
        let (col, row, w, h) = (n("col"), n("row"), n("window_width"), n("window_height"));
        let occupancy = b64.decode(u["occupancy_b64"].as_str().unwrap()).unwrap();
        let flux = b64.decode(u["heat_flux_b64"].as_str().unwrap()).unwrap();
        assert_eq!((occupancy.len(), flux.len()), (w * h, w * h * 4), "{u}");
        for r in 0..h {
            let at = (row + r) * self.width + col;
            self.occupancy[at..at + w].copy_from_slice(&occupancy[r * w..(r + 1) * w]);
            self.flux[at * 4..(at + w) * 4].copy_from_slice(&flux[r * w * 4..(r + 1) * w * 4]);
        }
        self.stamp_ns = u["stamp_ns"].as_u64().unwrap();
        w * h
    }
}

/// The next `grid` or `grid_update` message.
async fn next_grid_message(socket: &mut Socket) -> Value {
    let deadline = tokio::time::Instant::now() + WAIT;
    loop {
        let frame = tokio::time::timeout_at(deadline, socket.next())
            .await
            .expect("timed out waiting for a grid")
            .expect("the stream ended")
            .unwrap();
        if let Message::Text(text) = frame {
            let v: Value = serde_json::from_str(text.as_str()).unwrap();
            if v["type"] == "grid" || v["type"] == "grid_update" {
                return v;
            }
        }
    }
}

/// With `grid_updates=true`, a small change goes as the window of the cells that changed in
/// either layer, on the grid the client holds; the client that patches its grid with it holds
/// the field's grids byte for byte. A change of most cells goes whole. A client that did not
/// ask gets every grid whole, as before.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn grid_updates_send_the_changed_window_on_the_grid_the_client_holds() {
    let s = serve(GatewayOptions::default()).await;
    let (o1, f1) = map_grids(STAMP_NS, &[]);
    s.h.robot.heat_flux.put(&f1).await.unwrap();
    s.h.robot.occupancy.put(&o1).await.unwrap();
    let mut ws = connect(s.addr, "?grid_hz=10&grid_updates=true", None)
        .await
        .unwrap();
    let hello = next_of(&mut ws, "hello").await;
    assert_eq!(hello["grid_updates"], true);
    let mut plain = connect(s.addr, "?grid_hz=10", None).await.unwrap();
    // The first grid whole, once the gateway has both layers.
    let mut held = loop {
        let m = next_grid_message(&mut ws).await;
        assert_eq!(m["type"], "grid", "the first grid goes whole: {m}");
        if !m["grid"]["heat_flux_b64"].is_null() {
            break Held::from_grid(&m["grid"]);
        }
    };
    assert_eq!(held.occupancy, o1.data);

    // A wall of 3 cells and the heat near it: one small window.
    let changes = [
        (300 * 600 + 40, 254, 900.0),
        (301 * 600 + 40, 254, 900.0),
        (302 * 600 + 41, 254, 1200.0),
    ];
    let (o2, f2) = map_grids(STAMP_NS + 1, &changes);
    s.h.robot.heat_flux.put(&f2).await.unwrap();
    s.h.robot.occupancy.put(&o2).await.unwrap();
    let mut window_cells = Vec::new();
    while (held.stamp_ns, &held.occupancy, &held.flux) != (o2.stamp_ns, &o2.data, &f2.data) {
        let m = next_grid_message(&mut ws).await;
        assert_eq!(m["type"], "grid_update", "{m}");
        window_cells.push(held.apply(&m["grid_update"]));
    }
    assert!(
        window_cells.iter().all(|&n| n <= 2 * 3),
        "windows of {window_cells:?} cells for a change of 2 × 3"
    );
    // The plain client got the same change as a whole grid.
    loop {
        let m = next_grid_message(&mut plain).await;
        assert_eq!(m["type"], "grid", "{m}");
        if m["grid"]["stamp_ns"] == STAMP_NS + 1 {
            break;
        }
    }

    // Most cells changed: the whole grid.
    let everywhere: Vec<(usize, u8, f32)> = (0..600 * 600).map(|i| (i, 10, 700.0)).collect();
    let (o3, f3) = map_grids(STAMP_NS + 2, &everywhere);
    s.h.robot.heat_flux.put(&f3).await.unwrap();
    s.h.robot.occupancy.put(&o3).await.unwrap();
    loop {
        let m = next_grid_message(&mut ws).await;
        if m["type"] == "grid_update" {
            held.apply(&m["grid_update"]);
            continue;
        }
        held = Held::from_grid(&m["grid"]);
        if held.stamp_ns == o3.stamp_ns && held.flux == f3.data {
            break;
        }
    }
    assert_eq!(held.occupancy, o3.data);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_stream_sends_the_fleet_when_it_changes_at_most_twice_a_second() {
    let s = serve(GatewayOptions::default()).await;
    let mut ws = connect(s.addr, "", None).await.unwrap();
    // The fleet as it is comes once the state is there: spot1 alone, no fleet map.
    let first = next_of(&mut ws, "fleet").await;
    let robots = first["fleet"]["robots"].as_array().unwrap();
    assert_eq!(robots.len(), 1, "{first}");
    assert_eq!(robots[0]["robot_id"], "spot1");
    assert_eq!(first["fleet"]["fires"], json!([]));
    assert_eq!(first["fleet"]["fires_stamp_ns"], Value::Null);

    // Another robot comes and walks; the fleet's fire map arrives.
    let spot2 = s.h.robot.bus.with_robot(common::spot2());
    let poses = spot2.publisher(topic::POSE, true).await.unwrap();
    let fleet_fires = common::fleet_publisher(&s.h.robot.bus).await;
    // Puts on fresh publishers go nowhere until the session knows the gateway subscribes.
    tokio::time::timeout(common::WAIT, async {
        poses.wait_for_subscribers().await.unwrap();
        fleet_fires.wait_for_subscribers().await.unwrap();
    })
    .await
    .expect("the gateway subscribes");
    let map = common::fleet_map(STAMP_NS + 3);
    fleet_fires.put(&map).await.unwrap();
    let started = tokio::time::Instant::now();
    let steps = 40_u32;
    for i in 0..=steps {
        let x_m = f64::from(i) / 10.0;
        poses
            .put(&common::pose_of(
                &common::spot2(),
                STAMP_NS + u64::from(i),
                x_m,
                -2.0,
                0.0,
            ))
            .await
            .unwrap();
    }
    // Fleet messages until the one with spot2 at its last pose and the fleet's fire.
    let mut fleets = 0_u32;
    let last = loop {
        let v = next_of(&mut ws, "fleet").await;
        fleets += 1;
        let fleet = &v["fleet"];
        let at_end = fleet["robots"]
            .as_array()
            .unwrap()
            .iter()
            .any(|r| r["robot_id"] == "spot2" && r["pose"]["x_m"] == 4.0);
        if at_end && !fleet["fires"].as_array().unwrap().is_empty() {
            break v;
        }
    };
    let elapsed_s = started.elapsed().as_secs_f64();
    // 41 poses and a fire map, but the fleet goes at most twice a second.
    assert!(
        f64::from(fleets) <= 2.0 * elapsed_s + 2.0,
        "{fleets} fleet messages in {elapsed_s} s"
    );
    let fleet = &last["fleet"];
    let robots = fleet["robots"].as_array().unwrap();
    assert_eq!(
        robots
            .iter()
            .map(|r| r["robot_id"].clone())
            .collect::<Vec<_>>(),
        [json!("spot1"), json!("spot2")]
    );
    assert_eq!(
        robots[1]["pose"],
        json!({"x_m": 4.0, "y_m": -2.0, "yaw_rad": 0.0})
    );
    assert_eq!(fleet["fires"], serde_json::to_value(&map.fires).unwrap());
    assert_eq!(fleet["fires_stamp_ns"], STAMP_NS + 3);
    // The same body as the route's.
    let (_, route) = s.h.get("/api/v1/fleet", None).await;
    assert_eq!(
        (&route["fires"], &route["robots"][1]["pose"]),
        (&fleet["fires"], &robots[1]["pose"])
    );

    // The fleet's fire map changes: a new fleet message says so.
    let mut moved = common::fleet_map(STAMP_NS + 4);
    moved.fires[0].x_m = -3.0;
    fleet_fires.put(&moved).await.unwrap();
    let v = loop {
        let v = next_of(&mut ws, "fleet").await;
        if v["fleet"]["fires_stamp_ns"] == STAMP_NS + 4 {
            break v;
        }
    };
    assert_eq!(v["fleet"]["fires"][0]["x_m"], -3.0);
}
