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

#[test]
fn perception_turns_a_thermal_and_depth_frame_into_hot_clusters() {
    runtime().block_on(async {
        let (hub, client) = network().await;
        let handle = ShutdownHandle::new();
        let bus = within("the service session", Bus::open(&client))
            .await
            .unwrap();
        let task = tokio::spawn(run_perception(
            bus,
            PerceptionParams::default(),
            handle.subscribe(),
        ));
        wait_alive(&hub, Service::Perception).await;
        let mut clusters = hub.subscribe(topic::HOT_CLUSTERS, 4).await.unwrap();
        let mut cloud = hub.subscribe(topic::THERMAL_CLOUD, 4).await.unwrap();
        let thermal = hub.publisher(topic::THERMAL, false).await.unwrap();
        let depth = hub.publisher(topic::DEPTH, false).await.unwrap();
        within("perception's subscriptions", thermal.wait_for_subscribers())
            .await
            .unwrap();
        within("perception's subscriptions", depth.wait_for_subscribers())
            .await
            .unwrap();
        // The simulated Spot 3 m from the lit device, looking at it.
        let mut scenario = Scenario::builtin("wide-margin").unwrap();
        scenario.start = [-3.0, 0.0];
        let sim = Sim::new(&scenario, T0).unwrap();
        let now = T0 + 1_000_000_000;
        thermal.put(&sim.thermal(now)).await.unwrap();
        depth.put(&sim.depth(now)).await.unwrap();
        let hot = within("hot clusters", clusters.recv()).await.unwrap();
        let fire = hot.fire.expect("the device is in view and lit");
        let c = hot.clusters.iter().find(|c| c.id == fire).unwrap();
        let (cx, cy) = (0.5 * (c.min[0] + c.max[0]), 0.5 * (c.min[1] + c.max[1]));
        assert!(
            cx.hypot(cy) < 0.3,
            "the fire is found at the device: ({cx}, {cy})"
        );
        assert!(
            hot.view.is_some(),
            "the camera's view travels with the clusters"
        );
        let cloud = within("the thermal cloud", cloud.recv()).await.unwrap();
        assert!(cloud.has_temperature && cloud.n_points > 0);
        stop_service(&handle, task, "perception to stop").await;
    });
}

#[test]
fn field_turns_lidar_and_hot_clusters_into_grids_and_fires() {
    runtime().block_on(async {
        let (hub, client) = network().await;
        let spec = GridSpec::square(20.0, 0.1, None).unwrap();
        let (handle, task) = start_field_on(&hub, &client, spec, running_clock()).await;
        let mut occupancy = hub.subscribe(topic::OCCUPANCY, 4).await.unwrap();
        let mut fires = hub.subscribe(topic::FIRES, 4).await.unwrap();
        let lidar = hub.publisher(topic::LIDAR, false).await.unwrap();
        within("field's subscriptions", lidar.wait_for_subscribers())
            .await
            .unwrap();
        let sim = Sim::new(&Scenario::builtin("wall").unwrap(), T0).unwrap();
        lidar.put(&sim.lidar(T0)).await.unwrap();
        let grid = within("the occupancy grid", occupancy.recv())
            .await
            .unwrap();
        let first_grid = grid.clone();
        assert_eq!((grid.width, grid.height), (200, 200));
        let lethal = grid
            .occupancy_u8()
            .unwrap()
            .iter()
            .filter(|&&v| v == 254)
            .count();
        // One scan from the start sees most of the 4 m wall (40 cells long).
        assert!(
            lethal >= 20,
            "the wall is an obstacle: {lethal} lethal cells"
        );
        let none = within("the fires", fires.recv()).await.unwrap();
        assert!(none.fires.is_empty());
        // A hot cluster of a flame: a fire appears, and so does its heat.
        let hot = hub.publisher(topic::HOT_CLUSTERS, false).await.unwrap();
        within("field's subscriptions", hot.wait_for_subscribers())
            .await
            .unwrap();
        hot.put(&flame(hub.robot_id(), [0.0, 0.0])).await.unwrap();
        // The clusters wait in the field's sequencer for the pose, which never comes, until
        // they have been held 2 s; meanwhile the field republishes its last outputs.
        let one = within("the fire", async {
            loop {
                let f = fires.recv().await.unwrap();
                if !f.fires.is_empty() {
                    break f;
                }
            }
        })
        .await;
        assert_eq!(one.fires.len(), 1);
        let grid = within("the new grid", async {
            loop {
                let g = occupancy.recv().await.unwrap();
                if g.stamp_ns != first_grid.stamp_ns || g.data != first_grid.data {
                    break g;
                }
            }
        })
        .await;
        assert!(
            grid.occupancy_u8()
                .unwrap()
                .iter()
                .filter(|&&v| v == 254)
                .count()
                > lethal
        );
        stop_service(&handle, task, "field to stop").await;
    });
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

/// A goal at T0.
fn goal_at(robot: &RobotId, goal_id: &str, [x_m, y_m]: [f64; 2]) -> Goal {
    let h = Header::map(T0, robot);
    Goal {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        goal_id: goal_id.into(),
        x_m,
        y_m,
    }
}

/// The planner's `max_grid_age` counts the field's heartbeats of a large grid as the grid
/// confirmed: while they come, the plan stands; once they stop, `link_lost`.
///
/// The limit is the product's default (5 s) and the heartbeats come every 0.5 s, so only a
/// stall of the planner's loop of more than 4.5 s could make the grid look old while they come.
/// The planner runs on a simulated clock that keeps tokio's pace. The exact decision (a grid
/// last heard more than `max_grid_age` ago, checked at the planner's refresh) is the planner
/// machine's, on virtual time: firefield-nodes'
/// `the_planner_refreshes_its_path_and_reports_link_lost_past_max_grid_age`.
#[test]
fn the_planner_keeps_a_large_grid_its_heartbeats_confirm_and_reports_link_lost_without_them() {
    runtime().block_on(async {
        let (hub, client) = network().await;
        let options = PlannerOptions::default();
        let max_grid_age = options.max_grid_age;
        let Planner {
            handle,
            task,
            mut paths,
            mut statuses,
            grids,
            poses,
            goals,
        } = Planner::start_on(&hub, &client, options, running_clock()).await;
        let beats = hub.publisher(topic::OCCUPANCY_UPDATE, false).await.unwrap();
        within("the planner's subscriptions", beats.wait_for_subscribers())
            .await
            .unwrap();
        let robot = hub.robot_id().clone();
        // 1024 × 512 (512 KiB): large enough for windowed updates and heartbeats.
        let spec = firefield_proto::msg::GridSpec {
            width: 1024,
            height: 512,
            resolution_m: 0.1,
            origin_x_m: -51.2,
            origin_y_m: -25.6,
        };
        let grid = Grid::occupancy_from_f32(Header::map(T0, &robot), spec, &vec![0.0; 1024 * 512])
            .unwrap();
        let beat = firefield_proto::updates::heartbeat_of(&grid).unwrap();
        grids.put(&grid).await.unwrap();
        poses
            .put(&Pose::new(Header::map(T0, &robot), -3.0, 0.0, 0.0, 0.0))
            .await
            .unwrap();
        goals.put(&goal_at(&robot, "g8", [3.0, 0.0])).await.unwrap();
        assert_eq!(within("a path", paths.recv()).await.unwrap().goal_id, "g8");

        // Heartbeats every 0.5 s until the grid (put once, before the first path) is more than
        // max_grid_age old, and then until a path the planner refreshed after that: the plan
        // stands (the path keeps coming, no status but following).
        //
        // That last path is the proof, not the time waited: the planner sends no path once it
        // has reported link_lost (nothing but a new full grid plans again, and none comes), and
        // its paths and statuses go from its one session to the hub at the same priority, in
        // order, each sample handed to the hub's subscribers as it arrives; so every status the
        // planner published before that path is already in `statuses` when the path is here.
        let window = max_grid_age + Duration::from_secs(1);
        let until = tokio::time::Instant::now() + window;
        let mut every = tokio::time::interval(Duration::from_millis(500));
        let check = |s: &Status| {
            assert!(
                matches!(s.state, PlanState::Planning | PlanState::Following),
                "{:?} while the heartbeats came: {}",
                s.state,
                s.message
            );
        };
        within("a path refreshed past max_grid_age", async {
            loop {
                tokio::select! {
                    _ = every.tick() => beats.put(&beat).await.unwrap(),
                    Some(p) = paths.recv() => {
                        assert_eq!(p.goal_id, "g8");
                        if tokio::time::Instant::now() >= until {
                            break;
                        }
                    }
                    Some(s) = statuses.recv() => check(&s),
                }
            }
        })
        .await;
        while let Some(s) = statuses.try_recv() {
            check(&s);
        }
        // No more heartbeats, nor grids: link_lost once the grid is max_grid_age old.
        let lost = within("link_lost", async {
            loop {
                let s = statuses.recv().await.unwrap();
                if s.state == PlanState::LinkLost {
                    return s;
                }
            }
        })
        .await;
        assert!(
            lost.message.contains("no occupancy grid"),
            "{}",
            lost.message
        );
        stop_service(&handle, task, "planner to stop").await;
    });
}

#[test]
fn planner_turns_a_goal_a_grid_and_a_pose_into_a_path() {
    runtime().block_on(async {
        let (hub, client) = network().await;
        let Planner {
            handle,
            task,
            mut paths,
            mut statuses,
            grids,
            poses,
            goals,
        } = Planner::start(&hub, &client, PlannerOptions::default()).await;
        let robot = hub.robot_id().clone();
        grids.put(&wall_grid(&robot, false)).await.unwrap();
        poses
            .put(&Pose::new(Header::map(T0, &robot), -3.0, 0.0, 0.0, 0.0))
            .await
            .unwrap();
        goals.put(&goal_at(&robot, "g7", [3.0, 0.0])).await.unwrap();
        let path = within("a path", paths.recv()).await.unwrap();
        assert_eq!(path.goal_id, "g7");
        assert_eq!(path.poses.first(), Some(&[-3.0, 0.0]));
        assert_eq!(path.poses.last(), Some(&[3.0, 0.0]));
        assert!(
            path.length_m > 6.5,
            "around the wall, not through it: {}",
            path.length_m
        );
        let status = within("the status", async {
            loop {
                let s = statuses.recv().await.unwrap();
                if s.state != PlanState::Planning {
                    return s;
                }
            }
        })
        .await;
        assert_eq!(status.state, PlanState::Following);
        // At the goal: reached.
        poses
            .put(&Pose::new(Header::map(T0 + 1, &robot), 2.9, 0.05, 0.0, 0.0))
            .await
            .unwrap();
        let reached = within("reached", statuses.recv()).await.unwrap();
        assert_eq!(reached.state, PlanState::Reached);
        stop_service(&handle, task, "the planner to stop").await;
    });
}

fn path_msg(goal_id: &str, to: [f64; 2]) -> Path {
    path_between(goal_id, [-5.0, 0.0], to)
}

fn path_between(goal_id: &str, from: [f64; 2], to: [f64; 2]) -> Path {
    let h = Header::map(T0, &RobotId::new("spot1").unwrap());
    Path {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        goal_id: goal_id.to_owned(),
        poses: vec![from, to],
        length_m: 10.0,
        cost: 10.0,
        max_heat_flux_w_m2: 0.0,
        heat_dose_j_m2: 0.0,
    }
}

/// How far the robot moves over the next `n` poses: `n` ticks of its 20 Hz loop (6 poses are
/// 0.3 s of its time at least, more on a loaded machine, whose ticks come late).
async fn moved_over(poses: &mut firefield_bus::Subscriber<Pose>, n: usize) -> f64 {
    while poses.try_recv().is_some() {}
    moved_since(poses, 0, n).await
}

/// How far the robot moves over `n` poses from its first pose stamped at or after `since_ns`
/// (the robot's clock: the stamp of one of its own reports).
async fn moved_since(poses: &mut firefield_bus::Subscriber<Pose>, since_ns: u64, n: usize) -> f64 {
    let first = within("a pose", async {
        loop {
            let p = poses.recv().await.unwrap();
            if p.stamp_ns >= since_ns {
                return p;
            }
        }
    })
    .await;
    let mut last = first.clone();
    for _ in 0..n {
        last = within("a pose", poses.recv()).await.unwrap();
    }
    (last.x_m - first.x_m).hypot(last.y_m - first.y_m)
}

/// Puts `path` every 100 ms, as the planner refreshes its path, until aborted.
fn refreshing(paths: &firefield_bus::Publisher<Path>, path: Path) -> tokio::task::JoinHandle<()> {
    let paths = paths.clone();
    tokio::spawn(async move {
        let mut every = tokio::time::interval(Duration::from_millis(100));
        loop {
            every.tick().await;
            paths.put(&path).await.unwrap();
        }
    })
}

/// Waits until the robot is more than 5 cm from where it stood at `held`.
async fn walks_from(poses: &mut firefield_bus::Subscriber<Pose>, held: &Pose) {
    within("the robot walking again", async {
        loop {
            let p = poses.recv().await.unwrap();
            if (p.x_m - held.x_m).hypot(p.y_m - held.y_m) > 0.05 {
                return;
            }
        }
    })
    .await;
}

/// The next status in `state`.
async fn status_in(statuses: &mut firefield_bus::Subscriber<Status>, state: PlanState) -> Status {
    within(state.as_str(), async {
        loop {
            let s = statuses.recv().await.unwrap();
            if s.state == state {
                return s;
            }
        }
    })
    .await
}

#[test]
fn the_robot_holds_without_fresh_plans_and_after_a_stop() {
    use firefield_services::{Pace, SimOptions, run_sim};
    runtime().block_on(async {
        let (hub, client) = network().await;
        let handle = ShutdownHandle::new();
        let bus = within("the sim's session", Bus::open(&client))
            .await
            .unwrap();
        let clock: Arc<dyn Clock> = Arc::new(firefield_bus::WallClock);
        let scenario = Scenario::builtin("fire-off").unwrap();
        // The watchdog's limit: 2 s (the product's is 1 s, against the planner's 250 ms
        // refresh), so that a scheduling stall of the loaded machine is not a link loss.
        let mut options = SimOptions::new(Pace::RealTime);
        options.stale_plan = Duration::from_secs(2);
        let task = tokio::spawn(run_sim(bus, clock, scenario, options, handle.subscribe()));
        wait_alive(&hub, Service::Sim).await;
        // A planner that stays alive but falls silent after one path.
        let _planner = hub.alive(Service::Planner).await.unwrap();
        let mut statuses = hub.subscribe(topic::STATUS, 16).await.unwrap();
        let mut own = hub.subscribe(topic::ROBOT_STATUS, 16).await.unwrap();
        let mut poses = hub.subscribe(topic::POSE, 64).await.unwrap();
        let paths = hub.publisher(topic::PATH, false).await.unwrap();
        within("the sim's subscription", paths.wait_for_subscribers())
            .await
            .unwrap();
        paths.put(&path_msg("g1", [5.0, 0.0])).await.unwrap();
        let lost = status_in(&mut statuses, PlanState::LinkLost).await;
        assert_eq!(lost.goal_id, "g1");
        assert!(lost.message.contains("no fresh plan"), "{}", lost.message);
        // The same report on the robot's own key, which the edge's access control lets it
        // publish.
        assert_eq!(status_in(&mut own, PlanState::LinkLost).await, lost);
        // From its first pose stamped at or after the report: in one turn of its loop the robot
        // holds, reports, then steps and publishes its pose, stamping both on its clock.
        let moved = moved_since(&mut poses, lost.stamp_ns, 6).await;
        assert!(moved < 0.01, "it walks {moved} m without a plan");
        let held = within("a pose", poses.recv()).await.unwrap();

        // Fresh paths for the goal, as the planner refreshes them (every 100 ms here, far
        // inside the watchdog's limit), until the stop below has been taken: the robot follows
        // when the stop comes, whatever the machine's speed.
        let refresher = refreshing(&paths, path_msg("g1", [5.0, 0.0]));
        // It walks again and says so.
        let resumed = status_in(&mut statuses, PlanState::Following).await;
        assert_eq!(resumed.goal_id, "g1");
        assert_eq!(status_in(&mut own, PlanState::Following).await, resumed);
        assert!(
            resumed.message.contains("fresh plan"),
            "{}",
            resumed.message
        );
        walks_from(&mut poses, &held).await;

        // A stop: it holds, and a path of the stopped goal still in flight does not move it.
        let stop = hub.publisher(topic::STOP, false).await.unwrap();
        let h = Header::map(T0, hub.robot_id());
        stop.put(&firefield_proto::msg::Stop {
            stamp_ns: h.stamp_ns,
            frame_id: h.frame_id,
            robot_id: h.robot_id,
            reason: "operator".into(),
            goal_id: String::new(),
        })
        .await
        .unwrap();
        within("the robot to stand", async {
            while moved_over(&mut poses, 2).await > 1e-6 {}
        })
        .await;
        // The paths still coming are the stopped goal's: they did not move it. No more now.
        refresher.abort();
        assert!(refresher.await.unwrap_err().is_cancelled());
        // Another late path of the stopped goal leads west, a new goal's path east (the robot
        // stands on y = 0 between its start and (5, 0), far from both ends). The new one is the
        // marker: both go from one publisher on one key to the robot's one subscriber, so the
        // robot takes them in that order, and when it walks east on the new goal's path it has
        // already taken the stopped goal's. Had that one moved it, the robot would have walked
        // west (it steps straight toward its carrot) from then until it took the new one: seen
        // on every run where a tick of its loop falls between the two, as it does when the
        // stopped goal's path arrives within the six poses watched before the new one goes.
        while poses.try_recv().is_some() {}
        paths
            .put(&path_between("g1", [5.0, 0.0], [-9.0, 0.0]))
            .await
            .unwrap();
        let standing = within("a pose", poses.recv()).await.unwrap();
        let mut watched = 0;
        within("the robot walking east on a new goal's path", async {
            loop {
                let p = poses.recv().await.unwrap();
                let (dx, dy) = (p.x_m - standing.x_m, p.y_m - standing.y_m);
                if dx.hypot(dy) > 0.01 {
                    assert!(
                        dx > 0.0,
                        "a stopped goal's path moved it: ({dx:.3}, {dy:.3}) m after {watched} poses"
                    );
                    if dx > 0.05 {
                        break;
                    }
                }
                watched += 1;
                if watched == 6 {
                    paths.put(&path_msg("g2", [9.0, 0.0])).await.unwrap();
                }
            }
        })
        .await;
        assert!(watched >= 6, "it walked before the new goal's path went");
        stop_service(&handle, task, "the sim to stop").await;
    });
}

/// The first grid stamped `stamp_ns` that `grids` returns (those before it skipped).
async fn grid_stamped(
    what: &str,
    grids: &mut firefield_bus::GridSubscriber,
    stamp_ns: u64,
) -> Grid {
    within(what, async {
        loop {
            let g = grids.recv().await.unwrap();
            if g.stamp_ns == stamp_ns {
                break g;
            }
        }
    })
    .await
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

/// Issue 6, windowed grids: on a 2000 × 2000 map (200 m at 0.1 m) a LiDAR scan that changes one
/// small region goes out as an update of its window, far smaller than the grid; a subscriber
/// assembling full grids and updates holds exactly the field's grid, and a late joiner's `get`
/// answers the current full grid.
#[test]
#[allow(clippy::too_many_lines)] // One mission, step by step: its inputs, then what each gives.
fn a_large_map_sends_the_changed_window_and_a_late_joiner_gets_the_full_grid() {
    use firefield_nodes::field::{FieldInput, FieldNode};
    use firefield_proto::msg::{OperatorFire, OperatorFireAction};
    runtime().block_on(async {
        let (hub, client) = network().await;
        let robot = hub.robot_id().clone();
        let spec = GridSpec::square(200.0, 0.1, None).unwrap();
        let (handle, task) = start_field_on(&hub, &client, spec, running_clock()).await;
        let mut occupancy = hub.subscribe_grid(topic::OCCUPANCY, 4).await.unwrap();
        let mut heat_flux = hub.subscribe_grid(topic::HEAT_FLUX, 4).await.unwrap();
        let mut occupancy_updates = hub
            .subscribe(topic::OCCUPANCY_UPDATE, 4)
            .await
            .unwrap();
        let mut flux_updates = hub
            .subscribe(topic::HEAT_FLUX_UPDATE, 4)
            .await
            .unwrap();
        let (poses, lidar) = scan_publishers(&hub).await;
        let operator = hub
            .publisher(topic::OPERATOR_FIRES, false)
            .await
            .unwrap();
        within("field's subscriptions", operator.wait_for_subscribers())
            .await
            .unwrap();
        // The same inputs into the node, for the grids the field must give.
        let mut node = FieldNode::new(robot.clone(), spec, FieldParams::default());

        // Flat ground within 10 m of the robot (the local ground), and a fire.
        let ground = flat_ground(10.0);
        let (pose, scan) = scan_at(&robot, T0 + 1_000_000_000, &ground);
        poses.put(&pose).await.unwrap();
        lidar.put(&scan).await.unwrap();
        let h = Header::map(T0 + 2_000_000_000, &robot);
        let fire = OperatorFire {
            stamp_ns: h.stamp_ns,
            frame_id: h.frame_id,
            robot_id: h.robot_id,
            action: OperatorFireAction::Add {
                fire_id: None,
                x_m: 5.0,
                y_m: 0.0,
                power_w: 78_500.0,
            },
        };
        operator.put(&fire).await.unwrap();
        for input in [
            FieldInput::Pose(pose),
            FieldInput::Lidar(scan),
            FieldInput::OperatorFire(fire),
        ] {
            node.step(&input).unwrap();
        }
        let full = grid_stamped("the grid with the fire", &mut occupancy, T0 + 2_000_000_000).await;
        let full_bytes = firefield_proto::encode(&full).unwrap().len();

        // A 3 m wall 30 m away, on the floor seen around it (the services' local ground is
        // each region's own): a few cells flip, in one small region.
        let mut wall: Vec<[f32; 3]> = (0..300)
            .map(|k| [30.0 + k as f32 * 0.01, -20.05, 1.5])
            .collect();
        wall.extend((0..30).flat_map(|i| {
            (0..20).map(move |j| [30.05 + i as f32 * 0.1, -20.95 + j as f32 * 0.1, 0.0])
        }));
        let stamp = T0 + 3_000_000_000;
        let (pose, scan) = scan_at(&robot, stamp, &wall);
        poses.put(&pose).await.unwrap();
        lidar.put(&scan).await.unwrap();
        let want_occupancy = node.step(&FieldInput::Pose(pose)).unwrap();
        assert!(want_occupancy.occupancy.is_none());
        let want = node.step(&FieldInput::Lidar(scan)).unwrap();
        let want_occupancy = want
            .occupancy
            .expect("the wall changes the occupancy")
            .snapshot();

        // The fire's own change (its heat near it) came as an update too: the wall's follows.
        let update = within("the wall's occupancy update", async {
            loop {
                let u = occupancy_updates.recv().await.unwrap();
                if u.stamp_ns == stamp {
                    break u;
                }
                println!(
                    "2000 × 2000 occupancy, a fire added: update of a {} × {} window, {} bytes",
                    u.window_width,
                    u.window_height,
                    firefield_proto::encode(&u).unwrap().len()
                );
            }
        })
        .await;
        let update_bytes = firefield_proto::encode(&update).unwrap().len();
        println!(
            "2000 × 2000 occupancy: full grid {full_bytes} bytes, update of a {} × {} window {update_bytes} bytes",
            update.window_width, update.window_height
        );
        assert_eq!((update.base_stamp_ns, update.stamp_ns), (full.stamp_ns, stamp));
        assert!(
            update_bytes * 100 < full_bytes,
            "{update_bytes} bytes for a {full_bytes}-byte grid"
        );
        // The subscriber assembling full grids and updates holds the field's grid, bit for bit.
        let assembled = grid_stamped("the assembled grid", &mut occupancy, stamp).await;
        assert_eq!(assembled, want_occupancy);
        // A late joiner's `get` answers the current full grid.
        let mut late = hub.subscribe(topic::OCCUPANCY, 1).await.unwrap();
        let current = within("the late joiner's grid", late.recv()).await.unwrap();
        assert_eq!(current, want_occupancy);

        // The heat flux: its change is the wall's shadow, out to the map's edge.
        if let Some(want_flux) = want.heat_flux.map(|h| h.snapshot()) {
            let flux = grid_stamped("the assembled heat flux", &mut heat_flux, stamp).await;
            assert_eq!(flux, want_flux);
            let full_flux = firefield_proto::encode(&want_flux).unwrap().len();
            // Already here if it came as an update: the grid it gives was assembled.
            match std::iter::from_fn(|| flux_updates.try_recv()).find(|u| u.stamp_ns == stamp) {
                Some(u) => println!(
                    "2000 × 2000 heat flux: full grid {full_flux} bytes, update of a {} × {} window {} bytes",
                    u.window_width,
                    u.window_height,
                    firefield_proto::encode(&u).unwrap().len()
                ),
                None => println!("2000 × 2000 heat flux: sent in full, {full_flux} bytes"),
            }
        }
        // Refused updates are counted, not failures, and both causes are the design's, not
        // the code's: an update overtakes its base (full grids are bulk, sent at a lower Zenoh
        // priority; the update is held for it, `RESYNC_GRACE`), or Zenoh dropped the base (a
        // put of bulk is dropped, not blocked, when the link's queue is full, as it is when a
        // loaded machine drains 16 MB grids slowly), and the subscriber resynchronises. What
        // matters is asserted above, bit for bit: the grids it holds after either.
        let refused = occupancy.refused() + heat_flux.refused();
        let stale = occupancy.stale() + heat_flux.stale();
        if refused + stale > 0 {
            println!("{refused} update(s) refused for a lost base, {stale} overtaken by a full grid");
        }
        stop_service(&handle, task, "field to stop").await;
    });
}

/// Issue 6, the republish of a large map: an unchanged 2000 × 2000 occupancy grid (4 MB) goes
/// in full again only every 4 s (1 MB/s), and at the republish ticks in between as its
/// heartbeat, one cell on the grid itself; a subscriber holding the grid hears the heartbeat
/// (`GridSubscriber::heard_at`) and knows its grid current.
#[test]
fn a_large_unchanged_map_goes_as_heartbeats_between_its_full_republishes() {
    runtime().block_on(async {
        let (hub, client) = network().await;
        let robot = hub.robot_id().clone();
        let spec = GridSpec::square(200.0, 0.1, None).unwrap();
        let (handle, task) = start_field_on(&hub, &client, spec, running_clock()).await;
        let mut assembled = hub.subscribe_grid(topic::OCCUPANCY, 4).await.unwrap();
        let mut full = hub.subscribe(topic::OCCUPANCY, 8).await.unwrap();
        let mut updates = hub.subscribe(topic::OCCUPANCY_UPDATE, 8).await.unwrap();
        let (poses, lidar) = scan_publishers(&hub).await;
        let ground = flat_ground(5.0);
        let stamp = T0 + 1_000_000_000;
        let (pose, scan) = scan_at(&robot, stamp, &ground);
        // Before the scan goes: no grid of it can have been put before this instant.
        let scanned_at = tokio::time::Instant::now();
        poses.put(&pose).await.unwrap();
        lidar.put(&scan).await.unwrap();
        let grid = within("the scanned grid", async {
            loop {
                let g = full.recv().await.unwrap();
                if g.stamp_ns == stamp {
                    break g;
                }
            }
        })
        .await;
        assert_eq!(grid.data.len(), 4_000_000);

        // Two heartbeats of the grid, and the full grids that came meanwhile.
        let mut beats = Vec::new();
        let mut fulls = 0;
        within("two heartbeats", async {
            while beats.len() < 2 {
                tokio::select! {
                    Some(u) = updates.recv() => beats.push(u),
                    Some(g) = full.recv() => {
                        assert_eq!(g, grid, "the grid, unchanged");
                        fulls += 1;
                    }
                }
            }
        })
        .await;
        let beats_at = tokio::time::Instant::now();
        for beat in &beats {
            assert_eq!((beat.stamp_ns, beat.base_stamp_ns), (stamp, stamp));
            assert_eq!(
                (beat.col, beat.row, beat.window_width, beat.window_height),
                (0, 0, 1, 1)
            );
            assert_eq!(beat.data, grid.data[..1]);
        }
        // The byte budget, on the field's own timeline: an unchanged 4 MB grid goes in full
        // again only once its last full put is 4 s old (`republish_interval_ns`, less the 100 ms
        // a tick may come early). Every full grid counted here is a republish of the grid
        // first received, which was put after `scanned_at` (it holds the scan); the k-th
        // republish was therefore put at least k × 3.9 s after `scanned_at`, and, received
        // before the second heartbeat, before `beats_at`. So however slow the machine (a late
        // tick may rightly send two in a row), no more than (beats_at − scanned_at) / 3.9 s of
        // them. On time, two ticks 2 s apart, that is one at most: at every tick, as before the
        // heartbeat, it would be two or more. (The field runs on a simulated clock that keeps
        // tokio's pace; the exact schedule of full grids and heartbeats is the field machine's
        // on virtual time, firefield-nodes'
        // `an_unchanged_large_grid_goes_in_full_within_its_byte_budget_and_as_heartbeats_between`.)
        let min_gap = Duration::from_millis(3900);
        let span = beats_at - scanned_at;
        assert!(
            f64::from(fulls) <= span.as_secs_f64() / min_gap.as_secs_f64(),
            "{fulls} full grids within two heartbeats, {span:?} after the scan"
        );
        // The assembling subscriber holds the grid, and hears the heartbeats (they return no
        // grid: nothing changed), as the planner does to know its grid current.
        let held = within("the assembled grid", assembled.recv())
            .await
            .unwrap();
        assert_eq!(held, grid);
        let first_heard = assembled.heard_at(robot.as_str()).unwrap();
        within("a heartbeat heard", async {
            while assembled.heard_at(robot.as_str()) == Some(first_heard) {
                // Whatever comes meanwhile (a republish in full) is the same grid.
                let next = tokio::time::timeout(Duration::from_millis(100), assembled.recv()).await;
                if let Ok(g) = next {
                    assert_eq!(g.as_ref(), Some(&grid));
                }
            }
        })
        .await;
        assert_eq!(assembled.grid(robot.as_str()), Some(&grid));
        assert_eq!(assembled.refused(), 0);
        stop_service(&handle, task, "field to stop").await;
    });
}

#[test]
fn field_publishes_what_it_still_holds_when_it_stops() {
    runtime().block_on(async {
        let (hub, client) = network().await;
        let (handle, task) =
            start_field(&hub, &client, GridSpec::square(20.0, 0.1, None).unwrap()).await;
        let mut fires = hub.subscribe(topic::FIRES, 8).await.unwrap();
        let hot = hub.publisher(topic::HOT_CLUSTERS, false).await.unwrap();
        within("field's subscriptions", hot.wait_for_subscribers())
            .await
            .unwrap();
        // Before the put: the clusters' hold in the field starts after this instant.
        let put_at = tokio::time::Instant::now();
        hot.put(&flame(hub.robot_id(), [1.0, 2.0])).await.unwrap();
        // A query to the field's fires queryable (up since `start_field` returned) travels
        // behind the put on the same link: once it is answered, the clusters are in the field's
        // queue, where they wait for a pose (none comes) for up to 2 s. (Before the queryable
        // is declared the router answers the query itself, at once, and it is no barrier.)
        let replies = hub
            .session()
            .get(firefield_proto::keys::fires(hub.robot_id()))
            .await
            .unwrap();
        within("the barrier query", async {
            while replies.recv_async().await.is_ok() {}
        })
        .await;
        let stopped = tokio::time::Instant::now();
        stop_service(&handle, task, "field to stop").await;
        let ended = tokio::time::Instant::now();
        // Stopping does not lose them: the fire is computed and published on the way out. The
        // service has ended: whatever it published is on its way, nothing more can come.
        let fire = within("the fire, published as the field stops", async {
            loop {
                let f = fires.recv().await.unwrap();
                if !f.fires.is_empty() {
                    break f;
                }
            }
        })
        .await;
        assert_eq!(fire.fires.len(), 1);
        assert!((fire.fires[0].x_m - 1.0).abs() < 0.3, "{fire:?}");
        // Without the flush on the way out the fire would come only from the hold's own
        // release, `MAX_HOLD` (2 s, the field's shell) after the clusters arrived, so never
        // from a service that ended before `put_at` + 2 s: on such a run (nearly every one; a
        // slower one cannot tell the two apart, and says so) the fire is the flush's.
        let max_hold = Duration::from_secs(2);
        if ended >= put_at + max_hold {
            eprintln!(
                "the field ended {:?} after the clusters went: too late to tell its flush on \
                 stopping from the hold's release",
                ended - put_at
            );
        }
        // And stopping waits on nothing slow: the bound is for a loaded 2-core machine, the
        // product's is "at once" (the stop is taken at the loop's next turn, see `run_field`).
        assert!(
            stopped.elapsed() < Duration::from_secs(15),
            "the field stopped and published after {:?}, not at once",
            stopped.elapsed()
        );
    });
}

#[test]
fn end_to_end_a_fire_lit_or_gone_out_gives_a_new_path_timed_from_the_sensor_frame() {
    use firefield_services::latency::{EndToEndOptions, end_to_end};
    runtime().block_on(async {
        let options = EndToEndOptions {
            cycles: 3,
            // Still a bound on the machine's speed, whose cause is outside this file:
            // `latency::drive` sends its frames open loop, on a schedule, and each frame has
            // outputs of its own only while the pipeline keeps up with it (perception keeps the
            // latest two frames, the field folds more than four inputs due at once into one
            // update, and stops waiting for clusters more than 1 s of stamps behind). At 400 ms,
            // with this binary's other tests on the same two cores, it did not now and then (a
            // frame without its own clusters or path). Sending each frame once the last one's
            // outputs came, in `drive`, would make the test independent of the machine's speed.
            frame_period: Duration::from_secs(1),
            start_timeout: Duration::from_secs(60),
        };
        let measured = within("the end-to-end run", end_to_end(options))
            .await
            .unwrap();
        assert_eq!(measured.frames.len(), 9);
        for (i, frame) in measured.frames.iter().enumerate() {
            // Every frame: perception's clusters (with the view, lit or not) and a time for them.
            let hot = frame
                .hot_clusters_ms
                .unwrap_or_else(|| panic!("frame {i}: no clusters"));
            assert!(hot > 0.0, "frame {i}: clusters {hot} ms after the frame");
            match i % 3 {
                // Dark, once: the fire is kept (one cold frame), the plan stays.
                0 => assert_eq!(frame.path_detours, None, "frame {i}: {frame:?}"),
                // Dark, twice: the fire is cleared and the path goes straight.
                1 => assert_eq!(frame.path_detours, Some(false), "frame {i}: {frame:?}"),
                // Lit: the fire is found and the path goes around it.
                _ => assert_eq!(frame.path_detours, Some(true), "frame {i}: {frame:?}"),
            }
            if let (Some(path), Some(grid)) = (frame.path_ms, frame.occupancy_ms) {
                assert!(
                    hot <= grid && grid <= path,
                    "frame {i}: out of order: {frame:?}"
                );
            }
        }
        assert_eq!(measured.paths(), 6);
        let p50 = measured.path_p50_ms().unwrap();
        eprintln!("end to end (debug build): path p50 {p50:.1} ms, {measured:?}");
    });
}

/// Issue 19, one edge live and replayed: a field service that falls behind (more LiDAR scans
/// due at once than it updates one by one) folds them into one update; a recording of the
/// mission holds its steps, and the edge re-run on the recording gives the live outputs byte
/// for byte, the fold included.
#[test]
fn a_field_service_behind_is_rerun_from_its_recording_byte_for_byte() {
    use firefield_proto::msg::Step;
    use firefield_record::{RecordOptions, Recorder};
    runtime().block_on(async {
        let (hub, client) = network().await;
        let robot = hub.robot_id().clone();
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("behind.mcap");
        // The recorder shares the field service's session: it gets every output the service
        // puts, as the re-run gives them. (On the hub it would miss the bulk grids Zenoh drops
        // on a loaded link, and the comparison below would fail for it.)
        let service = within("the service session", Bus::open(&client))
            .await
            .unwrap();
        let recorder = within(
            "the recorder",
            Recorder::start(&service, &file, RecordOptions::default()),
        )
        .await
        .unwrap();
        let spec = GridSpec::square(20.0, 0.1, None).unwrap();
        let clock = SimClock::new(T0);
        let (handle, task) = start_field_with(&hub, service, spec, clock.clone()).await;
        let mut occupancy = hub.subscribe_grid(topic::OCCUPANCY, 8).await.unwrap();
        let mut live_steps = hub.subscribe(topic::FIELD_STEPS, 256).await.unwrap();
        let (poses, lidar) = scan_publishers(&hub).await;
        // The floor and six scans stamped 0.1 s apart, each with a wall of its own: all held
        // (perception has not been heard of for a second of stamps yet), until a pose a second
        // later lets them through at once, once the field has taken them all: more inputs due
        // at one step than the field updates one by one.
        let ground = flat_ground(5.0);
        let (pose, floor) = scan_at(&robot, T0, &ground);
        poses.put(&pose).await.unwrap();
        // One scan at a time, each once the field has taken the one before: a burst of puts
        // of bulk data may be dropped on a loaded link, which is not what this is about.
        let mut scans = vec![floor];
        for k in 1..=6u64 {
            let x = -3.0 + k as f32;
            let mut points = ground.clone();
            points.extend((0..10).map(|j| [x + 0.05, j as f32 * 0.1 + 0.05, 1.0]));
            scans.push(scan_at(&robot, T0 + k * 100_000_000, &points).1);
        }
        for scan in &scans {
            put_and_wait_taken(&lidar, scan, &mut live_steps).await;
        }
        // The update is stamped with the last scan (the pose waits for the next one).
        let last = T0 + 600_000_000;
        let (pose, _) = scan_at(&robot, T0 + 1_200_000_000, &[]);
        poses.put(&pose).await.unwrap();
        let grid = within("the occupancy after the six scans", async {
            loop {
                match tokio::time::timeout(Duration::from_secs(3), occupancy.recv()).await {
                    Ok(g) if g.as_ref().unwrap().stamp_ns == last => break g.unwrap(),
                    Ok(_) => {}
                    // The grid is a bulk put, which Zenoh drops when its queue is full; on the
                    // frozen clock nothing would come again. Time moves on, as it does on a
                    // robot, and the field's republish brings the grid (the re-run follows that
                    // step as it follows the others).
                    Err(_) => clock.advance_ns(2_500_000_000),
                }
            }
        })
        .await;
        // All six walls are in that one update.
        let lethal = grid.data.iter().filter(|&&c| c >= 99).count();
        assert!(lethal >= 6 * 10, "{lethal} lethal cells");
        stop_service(&handle, task, "the field service").await;
        // Every step and output is in before the recorder stops: the flush step is the last
        // thing the service publishes, and the recorder, on its session, has it before the hub.
        within("the field's last step", async {
            while !live_steps.recv().await.unwrap().flush {}
        })
        .await;
        let stats = within("the recorder", recorder.stop()).await.unwrap();
        assert_eq!(stats.dropped, 0);

        let recorded = firefield_record::messages(&file)
            .unwrap()
            .collect::<Result<Vec<_>, _>>()
            .unwrap();
        let outputs = |key: &str| -> Vec<Vec<u8>> {
            recorded
                .iter()
                .filter(|m| m.topic == format!("firefield/spot1/{key}"))
                .map(|m| m.data.clone())
                .collect()
        };
        let steps: Vec<Step> = outputs("field/steps")
            .iter()
            .map(|p| firefield_proto::decode(p).unwrap())
            .collect();
        // The seven scans (and the start-up configs, held with them) in one update.
        assert!(
            steps.iter().any(|s| s.merged >= 7),
            "the live service did not fold the scans: {steps:?}"
        );
        assert!(steps.last().unwrap().flush, "{steps:?}");

        let (again, stats) = rerun_field(&recorded, &robot, spec);
        assert_eq!(
            (stats.missing_inputs, stats.steps_lost),
            (0, 0),
            "{stats:?}"
        );
        for topic in [
            Topic::Occupancy,
            Topic::HeatFlux,
            Topic::Obstacles,
            Topic::Fires,
            Topic::FieldSteps,
        ] {
            let rerun: Vec<Vec<u8>> = again
                .iter()
                .filter(|(t, _)| *t == topic)
                .map(|(_, p)| p.clone())
                .collect();
            assert_same_outputs(topic, &outputs(&topic.suffix()), &rerun);
        }
    });
}

/// The recorded and the re-run outputs of `topic` are the same; if not, says how many each has
/// and where they first differ (rather than dump megabytes of grids).
fn assert_same_outputs(topic: Topic, live: &[Vec<u8>], rerun: &[Vec<u8>]) {
    let first = live.iter().zip(rerun).position(|(a, b)| a != b);
    assert!(
        live == rerun,
        "{topic:?}: {} recorded, {} re-run, first difference at {first:?}",
        live.len(),
        rerun.len()
    );
}

/// The field re-run on a recording, as `firefield replay --run-edge` makes it: what it
/// publishes, and how it went.
fn rerun_field(
    recorded: &[firefield_record::Recorded],
    robot: &RobotId,
    spec: GridSpec,
) -> (Vec<(Topic, Vec<u8>)>, firefield_nodes::rerun::RerunStats) {
    use firefield_nodes::edge::{FieldMachine, FieldTiming, PlannerMachine, PlannerTiming};
    use firefield_nodes::field::FieldNode;
    use firefield_nodes::planner::PlannerNode;
    use firefield_nodes::rerun::{Follow, Rerun};
    // The re-run, as `firefield replay --run-edge` makes it.
    let field = FieldMachine::new(
        FieldNode::new(robot.clone(), spec, FieldParams::default()),
        FieldTiming::default(),
    );
    let planner = PlannerMachine::new(PlannerNode::new(robot.clone()), PlannerTiming::default());
    let mut rerun = Rerun::new(
        field,
        planner,
        Follow {
            field: true,
            planner: false,
        },
    );
    let mut again: Vec<(Topic, Vec<u8>)> = Vec::new();
    for m in recorded {
        let Some(topic) = firefield_proto::keys::parse(&m.topic).and_then(|k| k.topic()) else {
            continue;
        };
        if !matches!(
            topic,
            Topic::Pose | Topic::Lidar | Topic::FieldConfig | Topic::FieldSteps
        ) {
            continue;
        }
        again.extend(rerun.on_recorded(topic, &m.data, m.log_time_ns).unwrap());
    }
    again.extend(rerun.finish().unwrap());
    (again, rerun.stats())
}

/// Puts `scan` and waits until the field service has taken it (a step names it), the field
/// releasing nothing meanwhile.
async fn put_and_wait_taken(
    lidar: &firefield_bus::Publisher<PointCloud>,
    scan: &PointCloud,
    steps: &mut firefield_bus::Subscriber<firefield_proto::msg::Step>,
) {
    lidar.put(scan).await.unwrap();
    within("the field taking the scan", async {
        loop {
            let step = steps.recv().await.unwrap();
            assert_eq!(step.merged, 0, "released before the pose: {step:?}");
            let taken = step
                .inputs
                .iter()
                .any(|i| i.topic == "sensors/lidar" && i.stamp_ns == scan.stamp_ns);
            if taken {
                return;
            }
        }
    })
    .await;
}

/// The edge's ROS 2 face, as RViz2 on rmw_zenoh uses it: the map (late, from the publisher's
/// cache), the fires as markers, a "2D Goal Pose" planned around the wall into a
/// `nav_msgs/Path`, and a goal in the wall refused in the planner's status.
#[test]
fn the_ros2_face_shows_rviz_the_map_and_fires_and_plans_its_goal() {
    use firefield_ros2::msg::geometry_msgs::PoseStamped;
    use firefield_ros2::msg::nav_msgs::{OccupancyGrid, Path as RosPath};
    use firefield_ros2::msg::visualization_msgs::MarkerArray;
    use firefield_ros2::rmw::Qos;
    use firefield_services::{Ros2Options, run_ros2_edge};

    runtime().block_on(async {
        let (hub, client) = network().await;
        let Planner {
            handle,
            task,
            mut paths,
            mut statuses,
            grids,
            poses,
            goals: _,
        } = Planner::start(&hub, &client, PlannerOptions::default()).await;
        let robot = hub.robot_id().clone();
        let face_bus = within("the face's session", Bus::open(&client))
            .await
            .unwrap();
        let face_handle = ShutdownHandle::new();
        let face = tokio::spawn(run_ros2_edge(
            face_bus,
            Arc::new(SimClock::new(T0)),
            Ros2Options::new(0),
            face_handle.subscribe(),
        ));

        let (grid, fire_map) = wall_and_fire(&robot);
        let fires_pub = hub.publisher(topic::FIRES, true).await.unwrap();

        // RViz2, on a session of its own.
        let rviz_bus = within("rviz's session", Bus::open(&client)).await.unwrap();
        let rviz = within("rviz's node", rviz_bus.ros2_node(0, "/", "rviz"))
            .await
            .unwrap();
        let mut markers = rviz
            .subscriber::<MarkerArray>("/firefield/fires", Qos::map(), 4)
            .await
            .unwrap();
        let mut plans = rviz
            .subscriber::<RosPath>("/firefield/plan", Qos::map(), 8)
            .await
            .unwrap();
        let goal_poses = rviz
            .publisher::<PoseStamped>("/goal_pose", Qos::default_profile())
            .await
            .unwrap();
        within("the face's subscriptions", fires_pub.wait_for_subscribers())
            .await
            .unwrap();
        grids.put(&grid).await.unwrap();
        fires_pub.put(&fire_map).await.unwrap();
        poses
            .put(&Pose::new(Header::map(T0, &robot), -3.0, 0.0, 0.0, 0.0))
            .await
            .unwrap();

        let got = within("the markers", markers.recv()).await.unwrap().msg;
        assert_fire_markers(&got);

        // A late subscriber of the map (RViz2's map display opened now) gets it at once.
        let mut maps = rviz
            .subscriber::<OccupancyGrid>("/firefield/occupancy", Qos::map(), 2)
            .await
            .unwrap();
        let map = within("the map", maps.recv()).await.unwrap().msg;
        assert_wall_map(&map);

        // "2D Goal Pose" beyond the wall: a path around it, in ROS.
        let plan = within("a plan for the goal", async {
            loop {
                // Until the face has subscribed (Zenoh says nothing when it has).
                goal_poses.put(&goal_pose(3.0, 0.0)).await.unwrap();
                let wait = Duration::from_millis(500);
                if let Ok(Some(plan)) = tokio::time::timeout(wait, plans.recv()).await {
                    break plan.msg;
                }
            }
        })
        .await;
        let ours = within("the planner's path", paths.recv()).await.unwrap();
        assert!(ours.goal_id.starts_with("ros2-"), "{}", ours.goal_id);
        assert_eq!(plan.poses.len(), ours.poses.len());
        let last = &plan.poses.last().unwrap().pose.position;
        assert_eq!((last.x, last.y), (3.0, 0.0));
        assert!(ours.length_m > 6.5, "around the wall: {}", ours.length_m);

        // A goal in the wall: refused, and the status says why.
        goal_poses.put(&goal_pose(0.05, 0.0)).await.unwrap();
        let refused = within("the refusal", async {
            loop {
                let s = statuses.recv().await.unwrap();
                if s.message.starts_with("refused") {
                    break s;
                }
            }
        })
        .await;
        assert_eq!(refused.state, PlanState::GoalInHazard);
        assert!(
            refused.message.contains("inside an obstacle"),
            "{}",
            refused.message
        );

        record_the_outputs_late(&client, &map, &plan).await;

        face_handle.stop();
        within("the face to stop", face).await.unwrap().unwrap();
        stop_service(&handle, task, "the planner to stop").await;
    });
}

/// `record --ros2` started after the face published still gets the map, the fires and the plan
/// (they are TRANSIENT_LOCAL), into a bag that rosbags and the mcap ROS 2 reader open.
async fn record_the_outputs_late(
    client: &BusConfig,
    map: &firefield_ros2::msg::nav_msgs::OccupancyGrid,
    plan: &firefield_ros2::msg::nav_msgs::Path,
) {
    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("outputs.mcap");
    let recorder_bus = within("the recorder's session", Bus::open(client))
        .await
        .unwrap();
    let options = firefield_record::BagRecordOptions {
        domain: 0,
        config: firefield_ros2::config::Ros2Config::default(),
        node_name: "firefield_recorder".into(),
    };
    let recorder = within(
        "the recorder",
        firefield_record::BagRecorder::start(&recorder_bus, &bag, options),
    )
    .await
    .unwrap();
    within("the latched outputs in the bag", async {
        let wanted = [
            "/firefield/occupancy",
            "/firefield/fires",
            "/firefield/plan",
        ];
        while !wanted.iter().all(|t| recorder.counts().contains_key(*t)) {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
    .await;
    let stats = within("the bag to finish", recorder.stop()).await.unwrap();
    assert!(stats.messages >= 3, "{stats:?}");
    assert_bag_holds(&bag, map, plan);
}

/// The bag of `record --ros2`: ros2msg schemas and cdr channels, the map and the plan as the
/// face sent them; and what rosbags and mcap-ros2-support read in it
/// (`tests/python/read_bag.py`).
fn assert_bag_holds(
    bag: &std::path::Path,
    map: &firefield_ros2::msg::nav_msgs::OccupancyGrid,
    plan: &firefield_ros2::msg::nav_msgs::Path,
) {
    use firefield_ros2::msg::nav_msgs::{OccupancyGrid, Path as RosPath};
    let info = firefield_record::info(bag).unwrap();
    assert!(firefield_record::ros2bag::is_rosbag2(&info), "{info:?}");
    for c in &info.channels {
        assert_eq!(c.message_encoding, "cdr", "{c:?}");
        assert_eq!(c.schema_encoding.as_deref(), Some("ros2msg"), "{c:?}");
    }
    let schema = |topic: &str| {
        info.channels
            .iter()
            .find(|c| c.topic == topic)
            .and_then(|c| c.schema_name.clone())
    };
    assert_eq!(
        schema("/firefield/occupancy").as_deref(),
        Some("nav_msgs/msg/OccupancyGrid")
    );
    assert_eq!(
        schema("/firefield/plan").as_deref(),
        Some("nav_msgs/msg/Path")
    );
    let messages: Vec<_> = firefield_record::messages(bag)
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    let last = |topic: &str| {
        messages
            .iter()
            .rev()
            .find(|m| m.topic == topic)
            .unwrap_or_else(|| panic!("no {topic} in the bag"))
    };
    let got_map: OccupancyGrid =
        firefield_ros2::msg::decode(&last("/firefield/occupancy").data).unwrap();
    assert_eq!(&got_map, map);
    let got_plan: RosPath = firefield_ros2::msg::decode(&last("/firefield/plan").data).unwrap();
    assert_eq!(&got_plan, plan);

    let python = std::env::var("FIREFIELD_PYTHON").unwrap_or_else(|_| "python3".to_owned());
    let script =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/read_bag.py");
    let out = std::process::Command::new(&python)
        .arg(&script)
        .arg(bag)
        .output()
        .unwrap_or_else(|e| panic!("{python}: {e}"));
    assert!(
        out.status.success(),
        "{python} {}: {} (pip install rosbags==0.11.9 mcap-ros2-support==0.6.0, as .ci/run does)",
        script.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let read: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for reader in ["rosbags", "mcap_ros2"] {
        let occupancy = &read[reader]["/firefield/occupancy"]["last"];
        assert_eq!(occupancy["width"], map.info.width, "{reader}: {read}");
        assert_eq!(occupancy["height"], map.info.height, "{reader}: {read}");
        assert_eq!(occupancy["frame_id"], "map", "{reader}: {read}");
        let path = &read[reader]["/firefield/plan"]["last"];
        assert_eq!(path["poses"], plan.poses.len(), "{reader}: {read}");
        let fires = &read[reader]["/firefield/fires"]["last"];
        assert!(fires["markers"].as_u64().unwrap() >= 3, "{reader}: {read}");
    }
    let occupancy = &read["rosbags"]["/firefield/occupancy"];
    assert_eq!(occupancy["type"], "nav_msgs/msg/OccupancyGrid", "{read}");
    assert_eq!(occupancy["durability"], "transient_local", "{read}");
    assert_eq!(occupancy["reliability"], "reliable", "{read}");
    // What `ros2 bag info` reads of a single-file bag: the profile, the channels' type hashes
    // and the `rosbag2` metadata record.
    let hash = firefield_ros2::msg::type_hash::<OccupancyGrid>();
    assert_eq!(read["profile"], "ros2", "{read}");
    assert_eq!(
        read["topic_type_hash"]["/firefield/occupancy"], hash,
        "{read}"
    );
    let meta = &read["rosbag2"];
    assert_eq!(meta["version"], 9, "{read}");
    assert_eq!(meta["storage_identifier"], "mcap", "{read}");
    assert_eq!(meta["message_count"], read["message_count"], "{read}");
    let topic = &meta["topics"]["/firefield/occupancy"];
    assert_eq!(topic["type"], "nav_msgs/msg/OccupancyGrid", "{read}");
    assert_eq!(topic["hash"], hash, "{read}");
    assert_eq!(
        topic["count"], read["rosbags"]["/firefield/occupancy"]["count"],
        "{read}"
    );
    assert_eq!(topic["qos"][0]["durability"], "transient_local", "{read}");
    assert_eq!(topic["qos"][0]["depth"], 1, "{read}");
}

/// The field's outputs for the ROS 2 face's test: a wall across the middle of a 10 m map, open
/// at both ends, one unknown cell, and one 20 kW fire.
fn wall_and_fire(robot: &RobotId) -> (Grid, firefield_proto::msg::Fires) {
    use firefield_proto::msg::{Fire, FireSource, Fires};
    let grid = wall_grid(robot, true);
    let fire = Fire {
        id: 4,
        x_m: -3.0,
        y_m: 3.5,
        radius_m: 0.3,
        power_w: 20_000.0,
        source: FireSource::Observed,
        last_seen_ns: T0,
    };
    let h = Header::map(T0, robot);
    let fire_map = Fires {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        fires: vec![fire],
        caution: 1.0,
        q_danger_w_m2: 2500.0,
    };

    (grid, fire_map)
}

/// The fire map as RViz2 gets it: everything old deleted, then the fire's cylinder, its ring at
/// the safe distance and its power.
fn assert_fire_markers(got: &firefield_ros2::msg::visualization_msgs::MarkerArray) {
    use firefield_ros2::msg::visualization_msgs::Marker;
    assert_eq!(got.markers[0].action, Marker::DELETEALL);
    let kinds: Vec<(&str, i32, i32)> = got.markers[1..]
        .iter()
        .map(|m| (m.ns.as_str(), m.id, m.type_))
        .collect();
    assert_eq!(
        kinds,
        [
            ("fires", 4, Marker::CYLINDER),
            ("safe_distance", 4, Marker::LINE_STRIP),
            ("power", 4, Marker::TEXT_VIEW_FACING)
        ]
    );
    let ring = &got.markers[2];
    let r = ring.points[0].x.hypot(ring.points[0].y);
    let safe = firefield_core::fire::safe_distance_m(20_000.0, 2500.0);
    assert!(
        (r - safe).abs() < 1e-9,
        "ring at {r} m, safe distance {safe} m"
    );
    assert_eq!(got.markers[3].text, "20.0 kW");
}

/// [`wall_and_fire`]'s grid as RViz2 gets it: its geometry, −1 unknown, 100 lethal.
fn assert_wall_map(map: &firefield_ros2::msg::nav_msgs::OccupancyGrid) {
    assert_eq!(map.header.frame_id, "map");
    assert_eq!((map.info.width, map.info.height), (100, 100));
    assert_eq!(
        (map.info.origin.position.x, map.info.origin.position.y),
        (-5.0, -5.0)
    );
    assert!((f64::from(map.info.resolution) - 0.1).abs() < 1e-7);
    assert_eq!(map.data[0], -1);
    assert_eq!(map.data[20 * 100 + 50], 100);
    assert_eq!(map.data[20 * 100 + 51], 0);
}

/// RViz2's "2D Goal Pose" at `(x, y)` in the map frame.
fn goal_pose(x: f64, y: f64) -> firefield_ros2::msg::geometry_msgs::PoseStamped {
    use firefield_ros2::msg::geometry_msgs::{Point, Pose, PoseStamped, Quaternion};
    use firefield_ros2::msg::std_msgs::Header;
    PoseStamped {
        header: Header {
            stamp: firefield_ros2::msg::builtin_interfaces::Time { sec: 1, nanosec: 0 },
            frame_id: "map".into(),
        },
        pose: Pose {
            position: Point { x, y, z: 0.0 },
            orientation: Quaternion::default(),
        },
    }
}

/// A Spot's ROS 2 driver as the robot side takes it: the simulated Spot's thermal and depth
/// frames as `16UC1` images (decikelvin, millimetres) with their camera infos, the mounts on
/// `/tf_static` and the body's pose on `/tf`. Perception, fed through the ROS 2 face, finds the
/// fire at the device, as it does from firefield's own sensor messages.
#[test]
fn a_spots_ros2_sensors_and_tf_reach_perception_through_the_robot_side() {
    use firefield_services::{Ros2Options, run_ros2_robot};

    runtime().block_on(async {
        let (hub, client) = network().await;
        let handle = ShutdownHandle::new();
        let bus = within("the service session", Bus::open(&client))
            .await
            .unwrap();
        let options = Ros2Options {
            node_name: "firefield_perception".into(),
            ..Ros2Options::new(0)
        };
        let face = tokio::spawn(run_ros2_robot(bus.clone(), options, handle.subscribe()));
        let task = tokio::spawn(run_perception(
            bus,
            PerceptionParams::default(),
            handle.subscribe(),
        ));
        wait_alive(&hub, Service::Perception).await;
        let mut clusters = hub.subscribe(topic::HOT_CLUSTERS, 4).await.unwrap();

        let driver = SpotDriver::start(&client).await;

        // The simulated Spot 3 m from the lit device, looking at it.
        let mut scenario = Scenario::builtin("wide-margin").unwrap();
        scenario.start = [-3.0, 0.0];
        let sim = Sim::new(&scenario, T0).unwrap();
        let now = T0 + 1_000_000_000;
        let (t, d) = (sim.thermal(now), sim.depth(now));
        assert_eq!(t.encoding, firefield_proto::msg::ThermalEncoding::CountsU16);
        assert!((d.depth_scale_m - 0.001).abs() < 1e-12);
        let hot = within("hot clusters through the ROS 2 face", async {
            loop {
                // Until every subscription is matched (Zenoh says nothing when it is).
                driver.send(now, &t, &d).await;
                let wait = Duration::from_millis(500);
                if let Ok(Some(hot)) = tokio::time::timeout(wait, clusters.recv()).await {
                    break hot;
                }
            }
        })
        .await;
        let fire = hot.fire.expect("the device is in view and lit");
        let c = hot.clusters.iter().find(|c| c.id == fire).unwrap();
        let (cx, cy) = (0.5 * (c.min[0] + c.max[0]), 0.5 * (c.min[1] + c.max[1]));
        assert!(
            cx.hypot(cy) < 0.3,
            "the fire is found at the device: ({cx}, {cy})"
        );
        handle.stop();
        within("the face to stop", face).await.unwrap().unwrap();
        within("perception to stop", task).await.unwrap().unwrap();
    });
}

/// A Spot's ROS 2 driver: TF, the two cameras' infos and images, on a session of its own.
struct SpotDriver {
    _bus: Bus,
    _node: firefield_bus::ros2::RosNode,
    tf_static: firefield_bus::ros2::RosPublisher<firefield_ros2::msg::tf2_msgs::TFMessage>,
    tf: firefield_bus::ros2::RosPublisher<firefield_ros2::msg::tf2_msgs::TFMessage>,
    thermal_info: firefield_bus::ros2::RosPublisher<firefield_ros2::msg::sensor_msgs::CameraInfo>,
    depth_info: firefield_bus::ros2::RosPublisher<firefield_ros2::msg::sensor_msgs::CameraInfo>,
    thermal: firefield_bus::ros2::RosPublisher<firefield_ros2::msg::sensor_msgs::Image>,
    depth: firefield_bus::ros2::RosPublisher<firefield_ros2::msg::sensor_msgs::Image>,
}

impl SpotDriver {
    async fn start(client: &BusConfig) -> Self {
        use firefield_ros2::rmw::{Durability, Qos};
        let bus = within("the driver's session", Bus::open(client))
            .await
            .unwrap();
        let node = bus.ros2_node(0, "/", "spot_driver").await.unwrap();
        let latched = Qos {
            durability: Durability::TransientLocal,
            depth: 100,
            ..Qos::default_profile()
        };
        let sensor = Qos::sensor_data();
        Self {
            tf_static: node.publisher("/tf_static", latched).await.unwrap(),
            tf: node.publisher("/tf", Qos::default_profile()).await.unwrap(),
            thermal_info: node
                .publisher("/firefield/thermal/camera_info", sensor)
                .await
                .unwrap(),
            depth_info: node
                .publisher("/firefield/depth/camera_info", sensor)
                .await
                .unwrap(),
            thermal: node
                .publisher("/firefield/thermal/image", sensor)
                .await
                .unwrap(),
            depth: node
                .publisher("/firefield/depth/image", sensor)
                .await
                .unwrap(),
            _node: node,
            _bus: bus,
        }
    }

    /// The simulated Spot's frames at `now` as the driver sends them: `16UC1` images
    /// (decikelvin, millimetres), camera infos, the mounts on `/tf_static`, the pose on `/tf`.
    async fn send(
        &self,
        now: u64,
        t: &firefield_proto::msg::ThermalImage,
        d: &firefield_proto::msg::DepthImage,
    ) {
        use firefield_ros2::msg::tf2_msgs::TFMessage;
        use firefield_ros2::sensors_out;
        let (thermal, thermal_info, thermal_mount) = sensors_out::thermal(t, "body").unwrap();
        let (depth, depth_info, depth_mount) = sensors_out::depth(d, "body").unwrap();
        assert_eq!(thermal.encoding, "16UC1", "decikelvin counts");
        let mounts = TFMessage {
            transforms: vec![thermal_mount, depth_mount],
        };
        self.tf_static.put(&mounts).await.unwrap();
        let pose = sensors_out::pose_tf(now, "map", "body", &t.map_from_robot).unwrap();
        self.tf.put(&pose).await.unwrap();
        self.thermal_info.put(&thermal_info).await.unwrap();
        self.depth_info.put(&depth_info).await.unwrap();
        self.thermal.put(&thermal).await.unwrap();
        self.depth.put(&depth).await.unwrap();
    }
}
