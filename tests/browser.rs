//! The operator console in a real headless browser (Debian's chromium + chromedriver, which
//! `.ci/run` installs), against a running `firefield demo`: load the console, click a goal on
//! the map, see the path drawn and the status reach `reached`; and against a gateway watching a
//! fleet of two robots: pick the other robot, see the console switch to it, with the first
//! one drawn beside it.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::float_cmp,
    clippy::too_many_lines
)]

use std::io::{BufRead as _, BufReader};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::Duration;

mod common;

use common::{Reaped, free_port};
use fantoccini::actions::{InputSource as _, MOUSE_BUTTON_LEFT, MouseActions, PointerAction};
use fantoccini::{Client, ClientBuilder, Locator};
use firefield_bus::{Bus, BusConfig, WallClock};
use firefield_gateway::{Gateway, GatewayOptions};
use firefield_proto::RobotId;
use firefield_proto::keys::{self, topic};
use firefield_proto::msg::{FireSource, FleetFire, FleetFires, Header, Pose};
use serde_json::{Value, json};

const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
const WAIT: Duration = Duration::from_secs(60);

/// Starts `firefield demo` with its console on a free loopback port; returns it and the URL.
fn start_demo() -> (Reaped, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_firefield"))
        .args([
            "demo",
            "--scenario",
            "wide-margin",
            "--listen-http",
            "127.0.0.1:0",
            "--speedup",
            "4",
            "--json",
        ])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut lines = BufReader::new(stdout).lines();
        for line in lines.by_ref() {
            let Ok(line) = line else { break };
            let _ = tx.send(line);
        }
    });
    let line = rx
        .recv_timeout(WAIT)
        .expect("the demo did not print its console URL");
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .unwrap_or_else(|| panic!("no URL in {line:?}"))
        .trim_end_matches(';')
        .to_owned();
    // Keep reading (the summary comes at the end) so the pipe never fills.
    std::thread::spawn(move || while rx.recv().is_ok() {});
    (Reaped(child), url)
}

/// Starts chromedriver on a free loopback port; returns it and the port.
fn start_driver() -> (Reaped, u16) {
    assert!(
        std::path::Path::new(CHROMEDRIVER).exists() && std::path::Path::new(CHROMIUM).exists(),
        "this test needs Debian's chromium and chromium-driver: apt-get install chromium chromium-driver (.ci/run does)"
    );
    let port = free_port();
    let driver = Reaped(
        Command::new(CHROMEDRIVER)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    (driver, port)
}

async fn browser(port: u16) -> Client {
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".to_owned(),
        json!({
            "binary": CHROMIUM,
            "args": [
                "--headless=new", "--no-sandbox", "--disable-gpu",
                "--disable-background-networking", "--disable-component-update",
                "--disable-sync", "--disable-dev-shm-usage", "--window-size=1280,900",
            ],
        }),
    );
    let connector = hyper_util::client::legacy::connect::HttpConnector::new();
    let deadline = std::time::Instant::now() + WAIT;
    loop {
        match ClientBuilder::new(connector.clone())
            .capabilities(caps.clone())
            .connect(&format!("http://127.0.0.1:{port}"))
            .await
        {
            Ok(client) => return client,
            Err(e) if std::time::Instant::now() < deadline => {
                let _ = e;
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            Err(e) => panic!("cannot start a browser session through chromedriver: {e}"),
        }
    }
}

/// Polls `f` until it returns `Some`, for at most [`WAIT`].
async fn until<T, F, Fut>(what: &str, mut f: F) -> T
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Option<T>>,
{
    let deadline = tokio::time::Instant::now() + WAIT;
    loop {
        if let Some(v) = f().await {
            return v;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "timed out waiting for {what}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

async fn attr(client: &Client, id: &str, name: &str) -> Option<String> {
    let element = client.find(Locator::Id(id)).await.ok()?;
    element.attr(name).await.ok().flatten()
}

async fn text(client: &Client, id: &str) -> Option<String> {
    let element = client.find(Locator::Id(id)).await.ok()?;
    element.text().await.ok()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_operator_clicks_a_goal_and_the_robot_reaches_it() {
    let (mut demo, url) = start_demo();
    let (_driver, port) = start_driver();
    let client = browser(port).await;
    client.goto(&url).await.unwrap();

    // The map arrives over the WebSocket and is drawn, with the robot.
    until("the map to be drawn", || async {
        let stamp = attr(&client, "map", "data-grid-stamp").await?;
        let robot = attr(&client, "map", "data-robot-drawn").await?;
        (!stamp.is_empty() && robot == "1").then_some(())
    })
    .await;
    assert_eq!(
        text(&client, "connection").await.as_deref(),
        Some("connected")
    );
    assert_eq!(text(&client, "status").await.as_deref(), Some("idle"));

    // A windowed update, as a large map's grids come (the demo's 200 × 200 grids always come
    // whole): the console patches the cells of the grid it holds, and ignores an update on
    // any other grid.
    until("the heat flux with the map", || async {
        let c = client
            .execute("return window.firefield.cell(0);", vec![])
            .await
            .ok()?;
        c["heat_flux_w_m2"].is_number().then_some(())
    })
    .await;
    let patched = client
        .execute(
            r#"const f = window.firefield, g = f.grid, base = g.stamp;
             const next = (BigInt(base) + 1n).toString();
             const b64 = (bytes) => btoa(String.fromCharCode(...bytes));
             const flux = new Uint8Array(new Float32Array([1234.5, 6.25]).buffer);
             const update = (on, stamp) => `{"type":"grid_update","grid_update":{"base_stamp_ns":${on},"col":3,"heat_flux_b64":"${b64(flux)}","heat_flux_max_w_m2":5000.0,"occupancy_b64":"${b64([254, 7])}","row":2,"stamp_ns":${stamp},"window_height":1,"window_width":2}}`;
             const i = 2 * g.width + 3;
             f.receive(update('17', '18'));
             const ignored = [f.grid.stamp === base, f.cell(i)];
             f.receive(update(base, next));
             return [ignored, f.grid.stamp === next, f.cell(i), f.cell(i + 1)];"#,
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(
        patched[0][0], true,
        "an update on another grid was applied: {patched}"
    );
    assert_ne!(patched[0][1]["heat_flux_w_m2"], 1234.5, "{patched}");
    assert_eq!(patched[1], true, "the stamp did not move on: {patched}");
    assert_eq!(
        (&patched[2], &patched[3]),
        (
            &json!({"occupancy": 254, "heat_flux_w_m2": 1234.5}),
            &json!({"occupancy": 7, "heat_flux_w_m2": 6.25})
        ),
        "{patched}"
    );

    // Click the goal at (5, 0): offsets from the canvas centre, as WebDriver wants them.
    let offsets = client
        .execute(
            "const c = document.getElementById('map'); const r = c.getBoundingClientRect();
             const p = window.firefield.worldToClient(5.0, 0.0);
             return [Math.round(p.x - r.width / 2), Math.round(p.y - r.height / 2)];",
            vec![],
        )
        .await
        .unwrap();
    let (dx, dy) = (offsets[0].as_f64().unwrap(), offsets[1].as_f64().unwrap());
    let canvas = client.find(Locator::Id("map")).await.unwrap();
    let click = MouseActions::new("mouse".to_owned())
        .then(PointerAction::MoveToElement {
            element: canvas,
            duration: None,
            x: dx,
            y: dy,
        })
        .then(PointerAction::Down {
            button: MOUSE_BUTTON_LEFT,
        })
        .then(PointerAction::Up {
            button: MOUSE_BUTTON_LEFT,
        });
    client.perform_actions(click).await.unwrap();

    // The goal went out, a path is drawn, the robot follows it to the goal.
    let points = until("the path to be drawn", || async {
        let n: usize = attr(&client, "map", "data-path-points")
            .await?
            .parse()
            .ok()?;
        (n > 1).then_some(n)
    })
    .await;
    assert!(points > 10, "a path of {points} poses");
    let goal: Value = client
        .execute("return window.firefield.state.goal;", vec![])
        .await
        .unwrap();
    let (gx, gy) = (goal["x_m"].as_f64().unwrap(), goal["y_m"].as_f64().unwrap());
    assert!(
        (gx - 5.0).abs() < 0.15 && gy.abs() < 0.15,
        "the clicked goal: {goal}"
    );
    let length: f64 = until("the path's exposure", || async {
        text(&client, "path-length").await?.trim().parse().ok()
    })
    .await;
    assert!(
        length > 10.0,
        "the detour around the fire is longer than 10 m: {length}"
    );
    until("the status to reach `reached`", || async {
        (text(&client, "status").await? == "reached").then_some(())
    })
    .await;
    let pose: Value = client
        .execute("return window.firefield.state.pose;", vec![])
        .await
        .unwrap();
    let (px, py) = (pose["x_m"].as_f64().unwrap(), pose["y_m"].as_f64().unwrap());
    assert!(
        (px - gx).hypot(py - gy) < 0.5,
        "the robot at {pose}, the goal {goal}"
    );
    client.close().await.unwrap();

    // Ctrl-C ends the demo cleanly.
    let pid = demo.0.id().to_string();
    let killed = Command::new("kill").args(["-INT", &pid]).status().unwrap();
    assert!(killed.success());
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(status) = demo.0.try_wait().unwrap() {
            break status;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the demo outlived SIGINT by 20 s"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(status.success(), "{status}");
}

/// Runs `f` within [`WAIT`].
async fn within<T>(what: &str, f: impl std::future::Future<Output = T>) -> T {
    tokio::time::timeout(WAIT, f)
        .await
        .unwrap_or_else(|_| panic!("timed out: {what}"))
}

/// The value of `canvas.dataset[name]` of the map, as a number.
async fn map_count(client: &Client, name: &str) -> Option<u32> {
    let script = format!("return document.getElementById('map').dataset.{name} ?? null;");
    let v = client.execute(&script, vec![]).await.ok()?;
    v.as_str()?.parse().ok()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_picker_switches_the_console_between_the_robots_of_a_fleet() {
    let (_driver, port) = start_driver();
    // An edge with two robots (one Zenoh session plays both) and a gateway watching it, in
    // this process.
    let (spot1, spot2) = (
        RobotId::new("spot1").unwrap(),
        RobotId::new("spot2").unwrap(),
    );
    let edge = within(
        "edge session",
        Bus::open(&BusConfig::loopback_test(spot1.clone())),
    )
    .await
    .unwrap();
    // Each robot stands somewhere; the fleet's map has a fire only spot1 saw. All latched: the
    // gateway, started next, gets them when it subscribes.
    let stamp_ns = 1_700_000_000_000_000_000;
    let pose1 = edge.publisher(topic::POSE, true).await.unwrap();
    let pose2 = edge
        .with_robot(spot2.clone())
        .publisher(topic::POSE, true)
        .await
        .unwrap();
    let fleet_fires = edge
        .publisher_key::<FleetFires>(keys::fleet_fires(), true)
        .await
        .unwrap();
    let fire = FleetFire {
        id: 1,
        x_m: 2.0,
        y_m: 5.0,
        radius_m: 0.4,
        power_w: 60_000.0,
        source: FireSource::Observed,
        robot_id: "spot1".to_owned(),
        fire_id: 4,
        last_seen_ns: stamp_ns,
        seen_by: vec!["spot1".to_owned()],
    };
    let map = FleetFires {
        stamp_ns,
        frame_id: "map".to_owned(),
        robot_id: String::new(),
        fires: vec![fire],
    };
    within("fleet fires", fleet_fires.put(&map)).await.unwrap();
    within(
        "pose 1",
        pose1.put(&Pose::new(
            Header::map(stamp_ns, &spot1),
            -4.0,
            -3.0,
            0.0,
            0.0,
        )),
    )
    .await
    .unwrap();
    within(
        "pose 2",
        pose2.put(&Pose::new(
            Header::map(stamp_ns, &spot2),
            4.0,
            3.0,
            0.0,
            1.5,
        )),
    )
    .await
    .unwrap();
    let bus = within(
        "gateway session",
        Bus::open(&BusConfig {
            listen: Vec::new(),
            connect: edge.locators().await,
            ..BusConfig::loopback_test(spot1.clone())
        }),
    )
    .await
    .unwrap();
    let edge_zid = edge.session().zid();
    until("the gateway's session to reach the edge", || async {
        let peers: Vec<_> = bus.session().info().peers_zid().await.collect();
        peers.contains(&edge_zid).then_some(())
    })
    .await;
    let gateway = within(
        "gateway",
        Gateway::start(bus, Arc::new(WallClock), GatewayOptions::default()),
    )
    .await
    .unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(gateway.clone().serve(listener, async move {
        let _ = stopped.await;
    }));

    let client = browser(port).await;
    client.goto(&format!("http://{addr}/")).await.unwrap();

    // The picker lists both robots; the console shows the first, with the other drawn beside it.
    until("the picker to list both robots", || async {
        let ids = client
            .execute(
                "return Array.from(document.getElementById('robot-picker').options, (o) => o.value);",
                vec![],
            )
            .await
            .ok()?;
        (ids == json!(["spot1", "spot2"])).then_some(())
    })
    .await;
    until("spot1 shown, spot2 drawn beside it", || async {
        let shown = text(&client, "robot-id").await?;
        let robot = attr(&client, "map", "data-robot-drawn").await?;
        let others = map_count(&client, "othersDrawn").await?;
        (shown == "spot1" && robot == "1" && others == 1).then_some(())
    })
    .await;
    assert_eq!(
        map_count(&client, "fleetFiresDrawn").await,
        Some(0),
        "spot1's own fire map holds the fleet's fire"
    );

    // Choosing spot2 switches the console to it.
    let picker = client.find(Locator::Id("robot-picker")).await.unwrap();
    picker.select_by_value("spot2").await.unwrap();
    until("the console to show spot2", || async {
        let shown = text(&client, "robot-id").await?;
        let state_of = client
            .execute(
                "const s = window.firefield.state; return s.pose ? s.robot_id : null;",
                vec![],
            )
            .await
            .ok()?;
        (shown == "spot2" && state_of == "spot2").then_some(())
    })
    .await;
    let search: Value = client
        .execute("return location.search;", vec![])
        .await
        .unwrap();
    assert_eq!(search, "?robot=spot2");
    let pose: Value = client
        .execute("return window.firefield.state.pose;", vec![])
        .await
        .unwrap();
    assert_eq!(
        (pose["x_m"].as_f64(), pose["y_m"].as_f64()),
        (Some(4.0), Some(3.0)),
        "{pose}"
    );
    until(
        "spot1 drawn as the other robot, its fire as the fleet's",
        || async {
            let robot = attr(&client, "map", "data-robot-drawn").await?;
            let others = map_count(&client, "othersDrawn").await?;
            let fires = map_count(&client, "fleetFiresDrawn").await?;
            (robot == "1" && others >= 1 && fires == 1).then_some(())
        },
    )
    .await;
    assert_eq!(
        text(&client, "connection").await.as_deref(),
        Some("connected")
    );
    client.close().await.unwrap();
    stop.send(()).unwrap();
    within("the gateway to stop", server)
        .await
        .unwrap()
        .unwrap();
}
