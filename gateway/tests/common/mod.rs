//! A gateway on a real in-process Zenoh session, and a "robot" session that plays the other
//! services: it publishes state for the gateway to see and receives what the gateway sends.

#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::sync::Arc;
use std::time::Duration;

use axum::body::Body;
use axum::http::{Method, Request, StatusCode};
use firefield_bus::{AliveToken, Bus, BusConfig, Publisher, SimClock, Subscriber};
use firefield_gateway::{Gateway, GatewayOptions, Role, Tokens, tokens};
use firefield_proto::keys::{self, Service, topic};
use firefield_proto::msg::{
    FieldConfig, Fire, FireSource, Fires, FleetFire, FleetFires, Goal, Grid, GridSpec, Header,
    OperatorFire, PlanState, Pose, Status, Stop,
};
use firefield_proto::{Message, RobotId};
use http_body_util::BodyExt as _;
use serde_json::Value;
use tower::ServiceExt as _;

pub const WAIT: Duration = Duration::from_secs(10);
pub const OPERATOR: &str = "operator-secret";
pub const VIEWER: &str = "viewer-secret";
pub const STAMP_NS: u64 = 1_700_000_000_000_000_000;

pub fn spot() -> RobotId {
    RobotId::new("spot1").unwrap()
}

/// The second robot of a fleet.
pub fn spot2() -> RobotId {
    RobotId::new("spot2").unwrap()
}

/// A pose of `robot` at `(x_m, y_m)` facing `yaw_rad`.
pub fn pose_of(robot: &RobotId, stamp_ns: u64, x_m: f64, y_m: f64, yaw_rad: f64) -> Pose {
    Pose::new(Header::map(stamp_ns, robot), x_m, y_m, 0.0, yaw_rad)
}

/// The fleet's fire map as the edge's fleet service puts it on `firefield/fleet/fires`: one
/// fire both robots hold, spot2's estimate (its fire 3).
pub fn fleet_map(stamp_ns: u64) -> FleetFires {
    FleetFires {
        stamp_ns,
        frame_id: "map".to_owned(),
        robot_id: String::new(),
        fires: vec![FleetFire {
            id: 7,
            x_m: 1.5,
            y_m: -2.25,
            radius_m: 0.5,
            power_w: 78_539.8,
            source: FireSource::Observed,
            robot_id: "spot2".to_owned(),
            fire_id: 3,
            last_seen_ns: stamp_ns - 5,
            seen_by: vec!["spot1".to_owned(), "spot2".to_owned()],
        }],
    }
}

/// A latched publisher of the fleet's fire map on `bus`, as the fleet service's.
pub async fn fleet_publisher(bus: &Bus) -> Publisher<FleetFires> {
    bus.publisher_key(keys::fleet_fires(), true).await.unwrap()
}

/// A tokens file with one operator and one viewer.
pub fn tokens() -> Tokens {
    let text = format!(
        "{}{}",
        tokens::entry("olga", Role::Operator, OPERATOR).unwrap(),
        tokens::entry("victor", Role::Viewer, VIEWER).unwrap()
    );
    Tokens::from_toml(&text).unwrap()
}

/// Runs `f` until it returns `Some`, or panics after [`WAIT`].
pub async fn eventually<T, F, Fut>(what: &str, mut f: F) -> T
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
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

pub async fn recv<T: Message>(sub: &mut Subscriber<T>) -> T {
    tokio::time::timeout(WAIT, sub.recv())
        .await
        .expect("timed out waiting for a message")
        .expect("the session closed")
}

/// The other side of the gateway: what the robot and the edge services publish.
pub struct Robot {
    pub bus: Bus,
    pub pose: Publisher<Pose>,
    pub occupancy: Publisher<Grid>,
    pub heat_flux: Publisher<Grid>,
    pub fires: Publisher<Fires>,
    pub config: Publisher<FieldConfig>,
    pub status: Publisher<Status>,
    pub goals: Subscriber<Goal>,
    pub stops: Subscriber<Stop>,
    pub configs: Subscriber<FieldConfig>,
    pub operator_fires: Subscriber<OperatorFire>,
    pub alive: Vec<AliveToken>,
}

pub struct Harness {
    pub gateway: Gateway,
    pub robot: Robot,
    pub clock: SimClock,
}

/// The test map: 20 m × 20 m at 0.1 m, origin (-10, -10); a wall of lethal cells at
/// x ∈ [2, 2.5), and a heat flux of 4100 W/m² in the cell around (0, 5), 1000 W/m² elsewhere.
pub fn grids(stamp_ns: u64) -> (Grid, Grid) {
    let spec = GridSpec {
        width: 200,
        height: 200,
        resolution_m: 0.1,
        origin_x_m: -10.0,
        origin_y_m: -10.0,
    };
    let header = Header::map(stamp_ns, &spot());
    let mut occupancy = vec![0_u8; 200 * 200];
    let mut flux = vec![1000.0_f32; 200 * 200];
    for row in 0..200 {
        for col in 120..125 {
            occupancy[row * 200 + col] = 254;
        }
    }
    // Unknown cells are planned as free.
    occupancy[0] = 255;
    let hot = 150 * 200 + 100; // row 150 (y 5.0..5.1), col 100 (x 0.0..0.1)
    flux[hot] = 4100.0;
    occupancy[hot] = 200;
    (
        Grid::occupancy_from_u8(header.clone(), spec, occupancy).unwrap(),
        Grid::heat_flux_from_f32(header, spec, &flux).unwrap(),
    )
}

pub fn fires_message(stamp_ns: u64, fires: Vec<Fire>) -> Fires {
    let header = Header::map(stamp_ns, &spot());
    Fires {
        stamp_ns: header.stamp_ns,
        frame_id: header.frame_id,
        robot_id: header.robot_id,
        fires,
        caution: 1.0,
        q_danger_w_m2: 2500.0,
    }
}

pub fn observed_fire(id: u32) -> Fire {
    Fire {
        id,
        x_m: 0.0,
        y_m: 0.0,
        radius_m: 0.342,
        power_w: 78_500.0,
        source: FireSource::Observed,
        last_seen_ns: STAMP_NS,
    }
}

pub fn config_message(stamp_ns: u64) -> FieldConfig {
    let header = Header::map(stamp_ns, &spot());
    FieldConfig {
        stamp_ns: header.stamp_ns,
        frame_id: header.frame_id,
        robot_id: header.robot_id,
        caution: 1.0,
        beta: 10.0,
        h_robot_m: 0.42,
        robot_radius_m: 0.0,
    }
}

pub fn status_message(stamp_ns: u64, goal_id: &str, state: PlanState) -> Status {
    let header = Header::map(stamp_ns, &spot());
    Status {
        stamp_ns: header.stamp_ns,
        frame_id: header.frame_id,
        robot_id: header.robot_id,
        goal_id: goal_id.into(),
        state,
        message: String::new(),
    }
}

impl Harness {
    /// A gateway with `options`, and a robot session connected to it.
    pub async fn start(options: GatewayOptions) -> Self {
        let robot_bus = Bus::open(&BusConfig::loopback_test(spot())).await.unwrap();
        let gateway_bus = Bus::open(&BusConfig {
            listen: Vec::new(),
            connect: robot_bus.locators().await,
            ..BusConfig::loopback_test(spot())
        })
        .await
        .unwrap();
        let clock = SimClock::new(STAMP_NS);
        let robot = Robot {
            pose: robot_bus.publisher(topic::POSE, true).await.unwrap(),
            occupancy: robot_bus.publisher(topic::OCCUPANCY, true).await.unwrap(),
            heat_flux: robot_bus.publisher(topic::HEAT_FLUX, true).await.unwrap(),
            fires: robot_bus.publisher(topic::FIRES, true).await.unwrap(),
            config: robot_bus
                .publisher(topic::FIELD_CONFIG, true)
                .await
                .unwrap(),
            status: robot_bus.publisher(topic::STATUS, true).await.unwrap(),
            goals: robot_bus.subscribe(topic::GOAL, 16).await.unwrap(),
            stops: robot_bus.subscribe(topic::STOP, 16).await.unwrap(),
            configs: robot_bus.subscribe(topic::FIELD_CONFIG, 16).await.unwrap(),
            operator_fires: robot_bus
                .subscribe(topic::OPERATOR_FIRES, 16)
                .await
                .unwrap(),
            alive: vec![
                robot_bus.alive(Service::Field).await.unwrap(),
                robot_bus.alive(Service::Planner).await.unwrap(),
            ],
            bus: robot_bus,
        };
        let gateway = Gateway::start(gateway_bus, Arc::new(clock.clone()), options)
            .await
            .unwrap();
        let h = Self {
            gateway,
            robot,
            clock,
        };
        // The robot is known once its services' liveliness has arrived.
        eventually("the robot's liveliness", || async {
            let (status, body) = h.get("/healthz", None).await;
            (status == StatusCode::OK && body["robots"]["spot1"]["field"] == true).then_some(())
        })
        .await;
        h
    }

    /// Publishes a pose, the grids, fires and the config, and waits until the gateway has them.
    ///
    /// Puts again every second what has not arrived by then, as the field service republishes
    /// its state: Zenoh drops a put whose link queue is full (congestion control `Drop`, its
    /// default for data), which a loaded machine can cause with grids of 40 and 160 KB put back
    /// to back. What has arrived is not put again: a copy still on its way when this returns
    /// would come after what a test puts next (a config of the robot's after the gateway's).
    pub async fn publish_state(&self) {
        let (occupancy, flux) = grids(STAMP_NS);
        let header = Header::map(STAMP_NS, &spot());
        let deadline = tokio::time::Instant::now() + WAIT;
        let mut s = Value::Null;
        loop {
            if s["pose"].is_null() {
                self.robot
                    .pose
                    .put(&Pose::new(header.clone(), -5.0, 1.0, 0.0, 0.5))
                    .await
                    .unwrap();
            }
            if s["grid"]["heat_flux_age_s"].is_null() {
                self.robot.heat_flux.put(&flux).await.unwrap();
            }
            if s["grid"].is_null() {
                self.robot.occupancy.put(&occupancy).await.unwrap();
            }
            if s["fires"].is_null() {
                self.robot
                    .fires
                    .put(&fires_message(STAMP_NS, vec![observed_fire(3)]))
                    .await
                    .unwrap();
            }
            if s["config"].is_null() {
                self.robot
                    .config
                    .put(&config_message(STAMP_NS))
                    .await
                    .unwrap();
            }
            let round = tokio::time::Instant::now() + Duration::from_secs(1);
            loop {
                (_, s) = self.get("/api/v1/robots/spot1/state", Some(OPERATOR)).await;
                let complete = !s["pose"].is_null()
                    && !s["grid"].is_null()
                    && !s["grid"]["heat_flux_age_s"].is_null()
                    && !s["fires"].is_null()
                    && !s["config"].is_null();
                if complete {
                    return;
                }
                let now = tokio::time::Instant::now();
                assert!(
                    now < deadline,
                    "timed out waiting for the state at the gateway: {s}"
                );
                if now >= round {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        }
    }

    pub async fn request(
        &self,
        method: Method,
        uri: &str,
        token: Option<&str>,
        body: Option<&str>,
    ) -> (StatusCode, axum::http::HeaderMap, Vec<u8>) {
        let mut req = Request::builder().method(method).uri(uri);
        if let Some(t) = token {
            req = req.header("authorization", format!("Bearer {t}"));
        }
        let body = match body {
            Some(b) => {
                req = req.header("content-type", "application/json");
                Body::from(b.to_owned())
            }
            None => Body::empty(),
        };
        let response = self
            .gateway
            .router()
            .oneshot(req.body(body).unwrap())
            .await
            .unwrap();
        let status = response.status();
        let headers = response.headers().clone();
        let bytes = response.into_body().collect().await.unwrap().to_bytes();
        (status, headers, bytes.to_vec())
    }

    /// A JSON request; every answer of the gateway is JSON, errors included.
    pub async fn json(
        &self,
        method: Method,
        uri: &str,
        token: Option<&str>,
        body: Option<&str>,
    ) -> (StatusCode, Value) {
        let (status, headers, bytes) = self.request(method, uri, token, body).await;
        assert_eq!(
            headers.get("content-type").map(|v| v.to_str().unwrap()),
            Some("application/json"),
            "{uri}: {}",
            String::from_utf8_lossy(&bytes)
        );
        let v: Value = serde_json::from_slice(&bytes).unwrap();
        if !status.is_success() {
            assert!(v["error"].is_string(), "{uri}: {v}");
        }
        (status, v)
    }

    pub async fn get(&self, uri: &str, token: Option<&str>) -> (StatusCode, Value) {
        self.json(Method::GET, uri, token, None).await
    }
}
