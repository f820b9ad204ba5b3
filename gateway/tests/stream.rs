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
use firefield_proto::msg::{Header, Pose};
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
    let deadline = tokio::time::Instant::now() + WAIT;
    loop {
        let frame = tokio::time::timeout_at(deadline, socket.next())
            .await
            .unwrap_or_else(|_| panic!("timed out waiting for a {kind} message"))
            .expect("the stream ended")
            .unwrap();
        if let Message::Text(text) = frame {
            let v: Value = serde_json::from_str(text.as_str()).unwrap();
            if v["type"] == kind {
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
    let start = tokio::time::Instant::now();
    let mut stamps = Vec::new();
    loop {
        let g = next_of(&mut ws, "grid").await;
        stamps.push(g["grid"]["stamp_ns"].as_u64().unwrap());
        if stamps.last() == Some(&last_stamp) {
            break;
        }
    }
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
    let reply = next_of(&mut ws, "reply").await;
    assert_eq!(reply["request_id"], "g1");
    assert_eq!(reply["status"], 202);
    let goal = recv(&mut s.h.robot.goals).await;
    assert_eq!(reply["body"]["goal_id"], goal.goal_id.as_str());
    // The goal the gateway sent comes back as an update.
    let update = next_of(&mut ws, "goal").await;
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
