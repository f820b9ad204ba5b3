//! Faults on the robot–edge split, with real processes on TCP loopback (issue 7): the edge
//! killed with SIGKILL and restarted comes back with its fire map and goal, the robot holds
//! position (`link_lost`) while its plans are missing, and a cut TCP link recovers without
//! restarting anything.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::float_cmp,
    clippy::too_many_lines
)]

mod common;

use std::io::{Read as _, Write as _};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::{data, free_port, now_ns, path_str, spawn};
use firefield_bus::{Bus, BusConfig, Subscriber};
use firefield_proto::RobotId;
use firefield_proto::keys::{Service, topic};
use firefield_proto::msg::{
    Fires, Header, OperatorFire, OperatorFireAction, PlanState, Pose, Status,
};

/// How long the robot may take, on a loaded 2-core machine, to report `link_lost` once its
/// link to the planner is gone. What the product guarantees: at once when the planner's
/// liveliness token goes (the sockets of a killed process close, and so do a cut link's), and
/// otherwise at its watchdog's `stale_plan` (1 s) after the last path arrived, plus one 50 ms
/// tick (`SimOptions::stale_plan`). That timing is tested exactly nowhere: the watchdog is
/// private to the robot's shell, on tokio's clock, with no virtual-time test;
/// `the_robot_holds_without_fresh_plans_and_after_a_stop` (tests/services/planner.rs) sees it fire.
/// It is the limit of the wait for the report: past it the test fails, "nothing within".
const LINK_LOST_WITHIN: Duration = Duration::from_secs(10);

/// How long a restarted process may take, on a loaded 2-core machine, to be back: a path, the
/// fires, a grid, the gateway's state. The product's timers add a few seconds at most: the
/// state comes from disk and from the keys' late-joiner answers at start-up (asked for at most
/// `DEFAULT_HISTORY_TIMEOUT`, 2 s), the peers redial a lost link every 250 ms to 1 s
/// (`firefield_bus::config`), and an input waits at most the services' 2 s hold. About 1 s at
/// most on a quiet machine (the tests print it); the bound catches a restart that waits on
/// something slow, not the machine's speed. None of it is timed on virtual time: these are
/// start-ups of processes, not a timer's decision. The limit of each wait for them, as above.
const BACK_WITHIN: Duration = Duration::from_secs(15);

/// Poses watched to see the robot hold: ticks of its 20 Hz loop, so at least 1.5 s of its own
/// time whatever the machine's speed (a loaded machine's ticks come late, not fewer).
const HOLD_POSES: usize = 30;

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

/// A peer session connected to `endpoints`, retried while the processes start.
async fn observer(endpoints: &[String]) -> Bus {
    let config = BusConfig {
        connect: endpoints.to_vec(),
        listen: vec!["tcp/127.0.0.1:0".to_owned()],
        ..BusConfig::new(RobotId::new("spot1").unwrap())
    };
    tokio::time::timeout(Duration::from_secs(30), async {
        loop {
            match Bus::open(&config).await {
                Ok(bus) => break bus,
                Err(_) => tokio::time::sleep(Duration::from_millis(200)).await,
            }
        }
    })
    .await
    .expect("the observer connects within 30 s")
}

/// The first message on `sub` that `pick` accepts, within `limit`.
async fn first<T: firefield_proto::Message>(
    sub: &mut Subscriber<T>,
    limit: Duration,
    what: &str,
    mut pick: impl FnMut(&T) -> bool,
) -> T {
    tokio::time::timeout(limit, async {
        while let Some(m) = sub.recv().await {
            if pick(&m) {
                return m;
            }
        }
        panic!("{what}: the subscription ended");
    })
    .await
    .unwrap_or_else(|_| panic!("{what}: nothing within {limit:?}"))
}

/// Drops what is waiting on `sub`.
fn drain<T: firefield_proto::Message>(sub: &mut Subscriber<T>) {
    while sub.try_recv().is_some() {}
}

/// Waits until `bus` no longer sees `service`'s liveliness token. The token of a killed
/// process goes when the link it came by closes, after what that link had brought was handed
/// to the subscribers: from then on nothing the dead process sent is on its way.
async fn gone(bus: &Bus, service: Service) {
    let key = firefield_proto::keys::alive(bus.robot_id(), service);
    tokio::time::timeout(Duration::from_secs(30), async {
        loop {
            let replies = bus.session().liveliness().get(&key).await.unwrap();
            if replies.recv_async().await.is_err() {
                return;
            }
            while replies.recv_async().await.is_ok() {}
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await
    .unwrap_or_else(|_| panic!("the token of {service:?} is still there after 30 s"));
}

/// Asserts the robot stands still over [`HOLD_POSES`] poses from its first pose stamped at or
/// after its `link_lost` report `lost` (in one turn of its loop the robot holds, reports, then
/// steps and publishes its pose, stamping both on its clock; so no pose from before the hold
/// counts, whatever order the two keys arrive in).
async fn assert_holds(poses: &mut Subscriber<Pose>, lost: &Status) {
    let since = lost.stamp_ns;
    let start = first(
        poses,
        Duration::from_secs(10),
        "a pose after link_lost",
        |p| p.stamp_ns >= since,
    )
    .await;
    for _ in 0..HOLD_POSES {
        let p = first(
            poses,
            Duration::from_secs(10),
            "a pose while holding",
            |_| true,
        )
        .await;
        let moved = (p.x_m - start.x_m).hypot(p.y_m - start.y_m);
        assert!(
            moved < 0.02,
            "the robot moved {moved:.3} m while it should hold"
        );
    }
}

/// An operator marks a 20 kW fire at (0, 8), off the route; returns it once the field service
/// has it and has saved it to `saved` (its fire map is written off the service's loop).
async fn mark_fire(
    bus: &Bus,
    operator: &firefield_bus::Publisher<OperatorFire>,
    fires: &mut Subscriber<Fires>,
    saved: &std::path::Path,
) -> firefield_proto::msg::Fire {
    let header = Header::map(1, bus.robot_id());
    operator
        .put(&OperatorFire {
            stamp_ns: header.stamp_ns,
            frame_id: header.frame_id,
            robot_id: header.robot_id,
            action: OperatorFireAction::Add {
                fire_id: None,
                x_m: 0.0,
                y_m: 8.0,
                power_w: 20_000.0,
            },
        })
        .await
        .unwrap();
    let marked = first(fires, Duration::from_secs(10), "the operator fire", |f| {
        f.fires.iter().any(|f| f.y_m == 8.0)
    })
    .await;
    tokio::time::timeout(Duration::from_secs(10), async {
        while !std::fs::read_to_string(saved).is_ok_and(|s| s.contains("20000")) {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await
    .expect("the fire map is saved");
    marked.fires.iter().find(|f| f.y_m == 8.0).unwrap().clone()
}

#[test]
fn an_edge_killed_with_sigkill_restarts_with_its_fire_map_and_goal() {
    let state = tempfile::tempdir().unwrap();
    let edge_port = free_port();
    let robot_port = free_port();
    let edge_endpoint = format!("tcp/127.0.0.1:{edge_port}");
    let robot_endpoint = format!("tcp/127.0.0.1:{robot_port}");
    let edge_config = data("../../deploy/zenoh/edge.json5");
    let edge_args = [
        "edge",
        "--zenoh",
        path_str(&edge_config),
        "--listen",
        &edge_endpoint,
        "--scenario",
        "fire-off",
        "--state-dir",
        path_str(state.path()),
    ];
    let mut edge = spawn(&edge_args);
    let _robot = spawn(&[
        "robot",
        "--connect",
        &edge_endpoint,
        "--listen",
        &robot_endpoint,
        "--scenario",
        "fire-off",
        "--send-goal",
    ]);

    runtime().block_on(async {
        let bus = observer(&[edge_endpoint.clone(), robot_endpoint.clone()]).await;
        let mut status = bus.subscribe(topic::STATUS, 64).await.unwrap();
        let mut paths = bus.subscribe(topic::PATH, 64).await.unwrap();
        let mut fires = bus.subscribe(topic::FIRES, 64).await.unwrap();
        let mut poses = bus.subscribe(topic::POSE, 256).await.unwrap();
        let operator = bus.publisher(topic::OPERATOR_FIRES, false).await.unwrap();

        // The robot walks its goal; an operator marks a fire off the route.
        let following = first(&mut status, Duration::from_secs(60), "following", |s| {
            s.state == PlanState::Following
        })
        .await;
        let goal_id = following.goal_id.clone();
        let fire = mark_fire(
            &bus,
            &operator,
            &mut fires,
            &state.path().join("fire_map.json"),
        )
        .await;
        let moving = first(&mut poses, Duration::from_secs(10), "a pose", |p| {
            p.x_m > -4.0
        })
        .await;
        assert!(
            moving.x_m < 4.0,
            "the robot is nearly there already: {moving:?}"
        );

        // kill -9: no clean shutdown, no chance to save anything more. The robot's report of
        // it is stamped after it (one machine, one wall clock): that, not a drain, tells it
        // from an earlier one. (A drain here lost it on a loaded machine: the report comes tens
        // of milliseconds after the kill, and the test's thread was not always back by then.)
        let killed_ns = now_ns();
        edge.0.kill().unwrap();
        edge.0.wait().unwrap();
        let killed = Instant::now();
        let lost = first(
            &mut status,
            LINK_LOST_WITHIN,
            "link_lost after the kill",
            |s| s.state == PlanState::LinkLost && s.stamp_ns >= killed_ns,
        )
        .await;
        let lost_after = killed.elapsed();
        assert_eq!(lost.goal_id, goal_id);
        assert_holds(&mut poses, &lost).await;

        // Restart it: the planner has the goal from disk, the field the fire. The path is one
        // the new process planned (stamped by its wall clock after the restart).
        drain(&mut paths);
        drain(&mut fires);
        let restarted_ns = now_ns();
        let _edge = spawn(&edge_args);
        let restarted = Instant::now();
        let path = first(&mut paths, BACK_WITHIN, "a path after restart", |p| {
            p.goal_id == goal_id && p.stamp_ns >= restarted_ns
        })
        .await;
        let back_after = restarted.elapsed();
        eprintln!(
            "link_lost {lost_after:?} after the kill; a path {back_after:?} after the restart"
        );
        assert!(path.poses.len() >= 2);
        let restored = first(&mut fires, BACK_WITHIN, "fires after restart", |f| {
            !f.fires.is_empty()
        })
        .await;
        let again = restored
            .fires
            .iter()
            .find(|f| f.y_m == 8.0)
            .expect("the operator fire survives the restart");
        assert_eq!(
            (again.id, again.x_m, again.power_w),
            (fire.id, fire.x_m, fire.power_w)
        );
        // The robot walks on, and reaches the goal it was given before the crash.
        let reached = first(&mut status, Duration::from_secs(60), "reached", |s| {
            s.state == PlanState::Reached
        })
        .await;
        assert_eq!(reached.goal_id, goal_id);
        bus.close().await;
    });
}

/// A TCP relay whose connections can be cut (and new ones refused) and restored.
struct Relay {
    port: u16,
    cut: Arc<AtomicBool>,
    open: Arc<Mutex<Vec<TcpStream>>>,
}

impl Relay {
    fn start(upstream: u16) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        let cut = Arc::new(AtomicBool::new(false));
        let open: Arc<Mutex<Vec<TcpStream>>> = Arc::default();
        let (cut2, open2) = (Arc::clone(&cut), Arc::clone(&open));
        std::thread::spawn(move || {
            for client in listener.incoming() {
                let Ok(client) = client else { continue };
                if cut2.load(Ordering::SeqCst) {
                    let _ = client.shutdown(Shutdown::Both);
                    continue;
                }
                let Ok(server) = TcpStream::connect(("127.0.0.1", upstream)) else {
                    continue;
                };
                let mut list = open2.lock().unwrap();
                list.push(client.try_clone().unwrap());
                list.push(server.try_clone().unwrap());
                drop(list);
                pipe(client.try_clone().unwrap(), server.try_clone().unwrap());
                pipe(server, client);
            }
        });
        Self { port, cut, open }
    }

    /// Drops every connection and refuses new ones.
    fn cut(&self) {
        self.cut.store(true, Ordering::SeqCst);
        for s in self.open.lock().unwrap().drain(..) {
            let _ = s.shutdown(Shutdown::Both);
        }
    }

    fn restore(&self) {
        self.cut.store(false, Ordering::SeqCst);
    }
}

fn pipe(mut from: TcpStream, mut to: TcpStream) {
    std::thread::spawn(move || {
        let mut buf = [0_u8; 16 * 1024];
        loop {
            match from.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => {
                    if to.write_all(&buf[..n]).is_err() {
                        break;
                    }
                }
            }
        }
        let _ = to.shutdown(Shutdown::Both);
    });
}

#[test]
fn a_cut_link_holds_the_robot_and_recovers_without_a_restart() {
    let edge_port = free_port();
    let robot_port = free_port();
    let edge_endpoint = format!("tcp/127.0.0.1:{edge_port}");
    let robot_endpoint = format!("tcp/127.0.0.1:{robot_port}");
    let edge_config = data("../../deploy/zenoh/edge.json5");
    let _edge = spawn(&[
        "edge",
        "--zenoh",
        path_str(&edge_config),
        "--listen",
        &edge_endpoint,
        "--scenario",
        "fire-off",
    ]);
    // The robot reaches the edge only through the relay.
    let relay = Relay::start(edge_port);
    let relayed = format!("tcp/127.0.0.1:{}", relay.port);
    let _robot = spawn(&[
        "robot",
        "--connect",
        &relayed,
        "--listen",
        &robot_endpoint,
        "--scenario",
        "fire-off",
        "--send-goal",
    ]);

    runtime().block_on(async {
        // The observer stands by the robot and hears only the robot's own messages (it still
        // does while the link is cut); the goal is the scenario's, named after it.
        let bus = observer(std::slice::from_ref(&robot_endpoint)).await;
        let mut status = bus.subscribe(topic::STATUS, 64).await.unwrap();
        let mut poses = bus.subscribe(topic::POSE, 256).await.unwrap();
        let goal_id = "fire-off";
        first(
            &mut poses,
            Duration::from_secs(60),
            "the robot walking",
            |p| p.x_m > -4.0,
        )
        .await;

        // Reports stamped after the cut (the robot's wall clock is this machine's) are its.
        let cut_ns = now_ns();
        relay.cut();
        let cut = Instant::now();
        let lost = first(
            &mut status,
            LINK_LOST_WITHIN,
            "link_lost after the cut",
            |s| s.state == PlanState::LinkLost && s.stamp_ns >= cut_ns,
        )
        .await;
        let lost_after = cut.elapsed();
        assert_eq!(lost.goal_id, goal_id);
        assert_holds(&mut poses, &lost).await;

        let restored_ns = now_ns();
        relay.restore();
        let restored = Instant::now();
        let resumed = first(
            &mut status,
            Duration::from_secs(20),
            "following again",
            |s| {
                s.state == PlanState::Following
                    && s.message.contains("fresh plan")
                    && s.stamp_ns >= restored_ns
            },
        )
        .await;
        eprintln!(
            "link_lost {lost_after:?} after the cut; following again {:?} after the link came \
             back",
            restored.elapsed()
        );
        assert_eq!(resumed.goal_id, goal_id);
        // It walks on to the goal (5, 0).
        first(
            &mut poses,
            Duration::from_secs(60),
            "the robot at the goal",
            |p| (p.x_m - 5.0).hypot(p.y_m) < 0.35,
        )
        .await;
        bus.close().await;
    });
}

/// A Zenoh router in the test process, on loopback, that the edge services and the robot meet
/// at, so each edge service can run, die and restart as a process of its own.
async fn router() -> (Bus, String) {
    let config = BusConfig {
        mode: Some("router".to_owned()),
        listen: vec!["tcp/127.0.0.1:0".to_owned()],
        ..BusConfig::new(RobotId::new("spot1").unwrap())
    };
    let bus = tokio::time::timeout(Duration::from_secs(10), Bus::open(&config))
        .await
        .expect("the router opens within 10 s")
        .unwrap();
    let locator = bus
        .locators()
        .await
        .into_iter()
        .find(|l| l.starts_with("tcp/127.0.0.1:"))
        .expect("a loopback locator");
    (bus, locator)
}

#[test]
fn each_edge_service_killed_alone_comes_back_where_it_was() {
    let field_state = tempfile::tempdir().unwrap();
    let planner_state = tempfile::tempdir().unwrap();
    runtime().block_on(async {
        let (bus, hub) = router().await;
        let service = |name: &'static str, state: &std::path::Path| {
            vec![
                "run".to_owned(),
                name.to_owned(),
                "--connect".to_owned(),
                hub.clone(),
                "--listen".to_owned(),
                "tcp/127.0.0.1:0".to_owned(),
                "--scenario".to_owned(),
                "fire-off".to_owned(),
                "--state-dir".to_owned(),
                path_str(state).to_owned(),
            ]
        };
        let start = |args: &[String]| spawn(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let field_args = service("field", field_state.path());
        let planner_args = service("planner", planner_state.path());
        let mut field = start(&field_args);
        let mut planner = start(&planner_args);
        let _robot = spawn(&[
            "robot",
            "--connect",
            &hub,
            "--listen",
            "tcp/127.0.0.1:0",
            "--scenario",
            "fire-off",
            "--send-goal",
        ]);
        let mut status = bus.subscribe(topic::STATUS, 64).await.unwrap();
        let mut paths = bus.subscribe(topic::PATH, 64).await.unwrap();
        let mut fires = bus.subscribe(topic::FIRES, 64).await.unwrap();
        let mut poses = bus.subscribe(topic::POSE, 256).await.unwrap();
        let mut grids = bus.subscribe(topic::OCCUPANCY, 4).await.unwrap();
        let operator = bus.publisher(topic::OPERATOR_FIRES, false).await.unwrap();

        let following = first(&mut status, Duration::from_secs(60), "following", |s| {
            s.state == PlanState::Following
        })
        .await;
        let goal_id = following.goal_id.clone();
        let fire = mark_fire(
            &bus,
            &operator,
            &mut fires,
            &field_state.path().join("fire_map.json"),
        )
        .await;

        // The planner alone, kill -9: the robot holds; restarted, it plans the goal it had.
        // The robot's report of it is stamped after it (one machine, one wall clock; no drain,
        // as above).
        let killed_ns = now_ns();
        planner.0.kill().unwrap();
        planner.0.wait().unwrap();
        let killed = Instant::now();
        let lost = first(
            &mut status,
            LINK_LOST_WITHIN,
            "link_lost after the kill",
            |s| s.state == PlanState::LinkLost && s.stamp_ns >= killed_ns,
        )
        .await;
        let lost_after = killed.elapsed();
        assert_eq!(lost.goal_id, goal_id);
        assert_holds(&mut poses, &lost).await;
        drain(&mut paths);
        let restarted_ns = now_ns();
        let _planner = start(&planner_args);
        let restarted = Instant::now();
        // Planned by the new process (stamped by its wall clock), not a path still in flight.
        let path = first(&mut paths, BACK_WITHIN, "a path after restart", |p| {
            p.goal_id == goal_id && p.stamp_ns >= restarted_ns
        })
        .await;
        let planner_back = restarted.elapsed();
        assert!(path.poses.len() >= 2);
        first(
            &mut status,
            Duration::from_secs(10),
            "following again",
            |s| s.state == PlanState::Following && s.goal_id == goal_id,
        )
        .await;

        // The field service alone, kill -9: the planner keeps its last grid meanwhile;
        // restarted, the field has the operator fire again and publishes fresh grids.
        // Its outputs carry the stamps of its inputs, which can be older than the restart (the
        // mission's config): what tells the new process's from the old one's is that the old
        // one's have all arrived once its token is gone.
        field.0.kill().unwrap();
        field.0.wait().unwrap();
        gone(&bus, Service::Field).await;
        drain(&mut fires);
        drain(&mut grids);
        let _field = start(&field_args);
        let restarted = Instant::now();
        let restored = first(&mut fires, BACK_WITHIN, "fires after restart", |f| {
            f.fires.iter().any(|f| f.y_m == 8.0)
        })
        .await;
        let fires_back = restarted.elapsed();
        let again = restored.fires.iter().find(|f| f.y_m == 8.0).unwrap();
        assert_eq!(
            (again.id, again.x_m, again.power_w),
            (fire.id, fire.x_m, fire.power_w)
        );
        let grid = first(&mut grids, BACK_WITHIN, "a grid after restart", |_| true).await;
        let grid_back = restarted.elapsed();
        assert!(grid.width > 0 && grid.height > 0);
        eprintln!(
            "planner: link_lost {lost_after:?} after the kill, a path {planner_back:?} after \
             the restart; field: its fires {fires_back:?} and a grid {grid_back:?} after the \
             restart"
        );

        let reached = first(&mut status, Duration::from_secs(60), "reached", |s| {
            s.state == PlanState::Reached
        })
        .await;
        assert_eq!(reached.goal_id, goal_id);
        bus.close().await;
    });
}

/// The robot's state as the gateway at `url` reports it, once it has all of `pieces`.
async fn gateway_state(
    url: &str,
    pieces: &'static [&'static str],
    limit: Duration,
) -> serde_json::Value {
    let url = url.to_owned();
    tokio::task::spawn_blocking(move || {
        let deadline = Instant::now() + limit;
        loop {
            let (status, body) =
                common::http("GET", &url, "/api/v1/robots/spot1/state", None, None);
            if status == 200 {
                let v: serde_json::Value = serde_json::from_str(&body).unwrap();
                if pieces.iter().all(|p| !v[p].is_null()) {
                    return v;
                }
            }
            assert!(
                Instant::now() < deadline,
                "the gateway at {url} has not all of {pieces:?} within {limit:?}: {status} {body}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    })
    .await
    .unwrap()
}

#[test]
fn a_gateway_killed_with_sigkill_restarts_with_the_robots_state() {
    use firefield_proto::msg::{Fire, FireSource, Grid, GridSpec};
    const PIECES: &[&str] = &["pose", "status", "fires", "grid"];
    runtime().block_on(async {
        // The edge's and the robot's state, kept for late joiners as the services keep it.
        let (bus, hub) = router().await;
        let robot = bus.robot_id().clone();
        let h = Header::map(1_765_000_000_000_000_000, &robot);
        let spec = GridSpec {
            width: 200,
            height: 200,
            resolution_m: 0.1,
            origin_x_m: -10.0,
            origin_y_m: -10.0,
        };
        let occupancy = bus.publisher(topic::OCCUPANCY, true).await.unwrap();
        let heat = bus.publisher(topic::HEAT_FLUX, true).await.unwrap();
        let fires = bus.publisher(topic::FIRES, true).await.unwrap();
        let pose = bus.publisher(topic::POSE, true).await.unwrap();
        let status = bus.publisher(topic::STATUS, true).await.unwrap();
        let _field = bus.alive(Service::Field).await.unwrap();
        let _planner = bus.alive(Service::Planner).await.unwrap();
        occupancy
            .put(&Grid::occupancy_from_u8(h.clone(), spec, vec![0; 200 * 200]).unwrap())
            .await
            .unwrap();
        heat.put(&Grid::heat_flux_from_f32(h.clone(), spec, &vec![0.0_f32; 200 * 200]).unwrap())
            .await
            .unwrap();
        fires
            .put(&Fires {
                stamp_ns: h.stamp_ns,
                frame_id: h.frame_id.clone(),
                robot_id: h.robot_id.clone(),
                fires: vec![Fire {
                    id: 4,
                    x_m: 3.0,
                    y_m: 2.0,
                    radius_m: 0.34,
                    power_w: 78_500.0,
                    source: FireSource::Operator,
                    last_seen_ns: h.stamp_ns,
                }],
                caution: 1.0,
                q_danger_w_m2: 2500.0,
            })
            .await
            .unwrap();
        pose.put(&Pose::new(h.clone(), -5.0, 0.0, 0.0, 0.0))
            .await
            .unwrap();
        status
            .put(&Status {
                stamp_ns: h.stamp_ns,
                frame_id: h.frame_id.clone(),
                robot_id: h.robot_id.clone(),
                goal_id: "g1".into(),
                state: PlanState::Following,
                message: String::new(),
            })
            .await
            .unwrap();
        let mut goals = bus.subscribe(topic::GOAL, 8).await.unwrap();

        let (mut gateway, url) = common::start_gateway(&["--connect", &hub]);
        let before = gateway_state(&url, PIECES, Duration::from_secs(30)).await;
        gateway.0.kill().unwrap();
        gateway.0.wait().unwrap();

        // kill -9, then a new process: it has the whole state again, from the late-joiner
        // answers of the keys (nothing here publishes it again), and takes commands.
        let restarted = Instant::now();
        let (_gateway, url) = common::start_gateway(&["--connect", &hub]);
        let after = gateway_state(&url, PIECES, BACK_WITHIN).await;
        let back_after = restarted.elapsed();
        eprintln!("the restarted gateway had the robot's state {back_after:?} after the restart");
        assert!(back_after < BACK_WITHIN, "{back_after:?}");
        for piece in ["pose", "status", "fires"] {
            let strip = |v: &serde_json::Value| {
                let mut v = v[piece].clone();
                v.as_object_mut().unwrap().remove("age_s");
                v
            };
            assert_eq!(strip(&after), strip(&before), "{piece}");
        }
        assert_eq!(after["grid"]["width"], 200);
        let goal_url = url.clone();
        let (code, body) = tokio::task::spawn_blocking(move || {
            common::http(
                "POST",
                &goal_url,
                "/api/v1/robots/spot1/goal",
                None,
                Some(r#"{"x_m": 5.0, "y_m": 0.0}"#),
            )
        })
        .await
        .unwrap();
        assert_eq!(code, 202, "{body}");
        let goal = first(&mut goals, Duration::from_secs(10), "the goal", |_| true).await;
        assert_eq!((goal.x_m, goal.y_m), (5.0, 0.0));
        bus.close().await;
    });
}
