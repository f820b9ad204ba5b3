//! Each service's contract on real Zenoh sessions in one process (a router on
//! tcp/127.0.0.1:0, the service and the test as its clients, scouting off): a message in, the
//! expected message out. Every await is under a timeout; nothing sleeps to wait for a message.

// Tests: a panic is a failure with its message.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::naive_bytecount)]

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use firefield_bus::{Bus, BusConfig, Clock, SimClock};
use firefield_core::field::FieldParams;
use firefield_core::grid::GridSpec;
use firefield_nodes::perception::PerceptionParams;
use firefield_proto::RobotId;
use firefield_proto::keys::{Service, Topic, topic};
use firefield_proto::msg::{
    Goal, Grid, Header, HotClusters, Path, PlanState, PointCloud, Pose, Status,
};
use firefield_services::{
    FieldOptions, PlannerOptions, ShutdownHandle, run_field, run_perception, run_planner,
};
use firefield_sim::{Scenario, Sim};

mod basics;
mod end_to_end;
mod large_maps;
mod planner;
mod ros2;

const T0: u64 = 1_765_000_000_000_000_000;

async fn within<T>(what: &str, f: impl Future<Output = T>) -> T {
    tokio::time::timeout(Duration::from_secs(60), f)
        .await
        .unwrap_or_else(|_| panic!("timed out waiting for {what}"))
}

/// A router on loopback and a client bus for a service.
async fn network() -> (Bus, BusConfig) {
    let robot = RobotId::new("spot1").unwrap();
    let hub = within(
        "the router",
        Bus::open(&BusConfig {
            mode: Some("router".into()),
            ..BusConfig::loopback_test(robot.clone())
        }),
    )
    .await
    .unwrap();
    let client = BusConfig {
        connect: hub.locators().await,
        mode: Some("client".into()),
        ..BusConfig::new(robot)
    };
    (hub, client)
}

async fn wait_alive(hub: &Bus, service: Service) {
    let key = firefield_proto::keys::alive(hub.robot_id(), service);
    within("the liveliness token", async {
        loop {
            let replies = hub.session().liveliness().get(&key).await.unwrap();
            if replies.recv_async().await.is_ok() {
                return;
            }
            tokio::task::yield_now().await;
        }
    })
    .await;
}

/// The field service on `spec`, on the simulated clock at T0, as a client of the router `hub`;
/// returns once it is up: its liveliness token is there and its start-up config answers (the
/// token comes first, its subscriptions and publishers after; the config is published last).
async fn start_field(
    hub: &Bus,
    client: &BusConfig,
    spec: GridSpec,
) -> (
    ShutdownHandle,
    tokio::task::JoinHandle<Result<(), firefield_services::ServiceError>>,
) {
    start_field_on(hub, client, spec, SimClock::new(T0)).await
}

/// A simulated clock from T0 that runs at the pace of tokio's clock (for the services' timers:
/// the hold of an input, the republish, the planner's refresh and grid age all run on the
/// service's clock).
fn running_clock() -> SimClock {
    let clock = SimClock::new(T0);
    let driven = clock.clone();
    tokio::spawn(async move {
        let start = tokio::time::Instant::now();
        loop {
            tokio::time::sleep(Duration::from_millis(5)).await;
            driven.set(T0 + u64::try_from(start.elapsed().as_nanos()).unwrap());
        }
    });
    clock
}

/// [`start_field`] on `clock`.
async fn start_field_on(
    hub: &Bus,
    client: &BusConfig,
    spec: GridSpec,
    clock: SimClock,
) -> (
    ShutdownHandle,
    tokio::task::JoinHandle<Result<(), firefield_services::ServiceError>>,
) {
    let bus = within("the service session", Bus::open(client))
        .await
        .unwrap();
    start_field_with(hub, bus, spec, clock).await
}

/// [`start_field_on`] on a session already open (one a recorder shares, say).
async fn start_field_with(
    hub: &Bus,
    bus: Bus,
    spec: GridSpec,
    clock: SimClock,
) -> (
    ShutdownHandle,
    tokio::task::JoinHandle<Result<(), firefield_services::ServiceError>>,
) {
    let handle = ShutdownHandle::new();
    let clock: Arc<dyn Clock> = Arc::new(clock);
    let options = FieldOptions {
        spec,
        params: FieldParams::default(),
        state_dir: None,
    };
    let task = tokio::spawn(run_field(bus, clock, options, handle.subscribe()));
    wait_alive(hub, Service::Field).await;
    let config = firefield_proto::keys::field_config(hub.robot_id());
    within("the field's start-up config", async {
        loop {
            let replies = hub.session().get(&config).await.unwrap();
            if replies.recv_async().await.is_ok() {
                return;
            }
            tokio::task::yield_now().await;
        }
    })
    .await;
    (handle, task)
}

/// Hot clusters at T0 of one flame, 0.5 m × 0.4 m × 0.5 m standing on the floor at `(x, y)`.
fn flame(robot: &RobotId, [x, y]: [f64; 2]) -> HotClusters {
    let h = Header::map(T0, robot);
    HotClusters {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        clusters: vec![firefield_proto::msg::HotCluster {
            id: 0,
            n_points: 300,
            centroid: [x, y, 0.3],
            min: [x - 0.25, y - 0.2, 0.0],
            max: [x + 0.25, y + 0.2, 0.5],
            max_temperature_k: 465.65,
        }],
        fire: Some(0),
        n_hot: 300,
        view: None,
    }
}

/// The runtime of one test; with `RUST_LOG` set, the services' logs go to stderr.
fn runtime() -> tokio::runtime::Runtime {
    if std::env::var_os("RUST_LOG").is_some() {
        firefield_bus::init_tracing();
    }
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

/// Stops a service and waits for it to end, without error.
async fn stop_service(
    handle: &ShutdownHandle,
    task: tokio::task::JoinHandle<Result<(), firefield_services::ServiceError>>,
    what: &str,
) {
    handle.stop();
    within(what, task).await.unwrap().unwrap();
}

/// Publishers of poses and LiDAR scans, once the field service has subscribed them.
async fn scan_publishers(
    hub: &Bus,
) -> (
    firefield_bus::Publisher<Pose>,
    firefield_bus::Publisher<PointCloud>,
) {
    let poses = hub.publisher(topic::POSE, false).await.unwrap();
    let lidar = hub.publisher(topic::LIDAR, false).await.unwrap();
    within("field's subscriptions", poses.wait_for_subscribers())
        .await
        .unwrap();
    within("field's subscriptions", lidar.wait_for_subscribers())
        .await
        .unwrap();
    (poses, lidar)
}

/// LiDAR points of a flat floor at z = 0, one at each 0.1 m cell's centre within `half_m` of
/// the origin (along x and y).
fn flat_ground(half_m: f32) -> Vec<[f32; 3]> {
    let n = (half_m * 10.0).round() as i32;
    (-n..n)
        .flat_map(|i| (-n..n).map(move |j| [i as f32 * 0.1 + 0.05, j as f32 * 0.1 + 0.05, 0.0]))
        .collect()
}

/// A pose and a LiDAR scan (map frame) stamped `stamp_ns`.
fn scan_at(robot: &RobotId, stamp_ns: u64, points: &[[f32; 3]]) -> (Pose, PointCloud) {
    let h = Header::map(stamp_ns, robot);
    (
        Pose::new(h.clone(), 0.0, 0.0, 0.0, 0.0),
        PointCloud::from_xyz(h, points).unwrap(),
    )
}

/// The planner service, on the simulated clock at T0, as a client of the router `hub`: its
/// outputs subscribed, and publishers of its inputs that it has subscribed.
struct Planner {
    handle: ShutdownHandle,
    task: tokio::task::JoinHandle<Result<(), firefield_services::ServiceError>>,
    paths: firefield_bus::Subscriber<Path>,
    statuses: firefield_bus::Subscriber<Status>,
    /// The grid and the pose are state (late joiners get them); the goal is an event.
    grids: firefield_bus::Publisher<Grid>,
    poses: firefield_bus::Publisher<Pose>,
    goals: firefield_bus::Publisher<Goal>,
}

impl Planner {
    async fn start(hub: &Bus, client: &BusConfig, options: PlannerOptions) -> Self {
        Self::start_on(hub, client, options, SimClock::new(T0)).await
    }

    async fn start_on(
        hub: &Bus,
        client: &BusConfig,
        options: PlannerOptions,
        clock: SimClock,
    ) -> Self {
        let handle = ShutdownHandle::new();
        let clock: Arc<dyn Clock> = Arc::new(clock);
        let bus = within("the service session", Bus::open(client))
            .await
            .unwrap();
        let task = tokio::spawn(run_planner(bus, clock, options, handle.subscribe()));
        wait_alive(hub, Service::Planner).await;
        let paths = hub.subscribe(topic::PATH, 64).await.unwrap();
        let statuses = hub.subscribe(topic::STATUS, 16).await.unwrap();
        let grids = hub.publisher(topic::OCCUPANCY, true).await.unwrap();
        let poses = hub.publisher(topic::POSE, true).await.unwrap();
        let goals = hub.publisher(topic::GOAL, false).await.unwrap();
        within("the planner's subscriptions", goals.wait_for_subscribers())
            .await
            .unwrap();
        within("the planner's subscriptions", grids.wait_for_subscribers())
            .await
            .unwrap();
        Self {
            handle,
            task,
            paths,
            statuses,
            grids,
            poses,
            goals,
        }
    }
}

/// A 10 m map at T0 with a wall across the middle (column 50, rows 20 to 79), open at both
/// ends; with `unknown`, its first cell unknown.
fn wall_grid(robot: &RobotId, unknown: bool) -> Grid {
    let spec = firefield_proto::msg::GridSpec {
        width: 100,
        height: 100,
        resolution_m: 0.1,
        origin_x_m: -5.0,
        origin_y_m: -5.0,
    };
    let mut occ = vec![0.0f32; 100 * 100];
    for row in 20..80 {
        occ[row * 100 + 50] = 1.0;
    }
    if unknown {
        occ[0] = f32::NAN;
    }
    Grid::occupancy_from_f32(Header::map(T0, robot), spec, &occ).unwrap()
}
