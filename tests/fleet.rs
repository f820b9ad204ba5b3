//! A fleet on one edge, as deployed: `firefield edge --robots` and one `firefield robot` per
//! robot as separate OS processes over TCP loopback, observed by an operator's Zenoh session.
//! The in-process demo of a fleet is in tests/scenarios.rs.

// Tests: a panic is a failure with its message.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::time::Duration;

use common::{Reaped, data, free_port, now_ns, path_str, spawn};
use firefield_bus::{Bus, BusConfig};
use firefield_proto::RobotId;
use firefield_proto::keys::{self, topic};
use firefield_proto::msg::FleetFires;

fn robot(endpoint: &str, id: &str, send_goal: bool) -> Reaped {
    let mut args = vec![
        "robot",
        "--connect",
        endpoint,
        "--listen",
        "tcp/127.0.0.1:0",
        "--scenario",
        "fleet",
        "--robot-id",
        id,
    ];
    if send_goal {
        args.push("--send-goal");
    }
    spawn(&args)
}

/// An operator's session, once the edge's router accepts it (tried again for 30 s).
async fn operator(endpoint: &str) -> Bus {
    let config = BusConfig {
        connect: vec![endpoint.to_owned()],
        mode: Some("client".to_owned()),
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
    .expect("the edge router accepts a session within 30 s")
}

/// `firefield edge --robots ROBOTS` with the shipped edge config, and spot1 (no thermal camera,
/// its goal beyond the fire) and spot2 (the spotter) as robot processes: the edge serves both,
/// the fleet's map holds the fire spot2 sees, and spot1's field models it.
fn a_fleet_edge_shares_the_fire_one_robot_sees(robots: &str) {
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let edge_config = data("../../deploy").join("zenoh/edge.json5");
    let _edge = spawn(&[
        "edge",
        "--zenoh",
        path_str(&edge_config),
        "--listen",
        &endpoint,
        "--scenario",
        "fleet",
        "--robots",
        robots,
    ]);
    let _spot1 = robot(&endpoint, "spot1", true);
    let _spot2 = robot(&endpoint, "spot2", false);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(async {
        let bus = operator(&endpoint).await;
        let mut fleet = bus
            .subscribe_key::<FleetFires>(keys::fleet_fires(), 16)
            .await
            .unwrap();
        let fire = tokio::time::timeout(Duration::from_secs(60), async {
            loop {
                let map = fleet.recv().await.expect("the fleet's map");
                if let Some(f) = map.fires.into_iter().find(|f| f.robot_id == "spot2") {
                    break f;
                }
            }
        })
        .await
        .expect("the fleet's map holds spot2's fire within 60 s");
        assert!(
            fire.x_m.hypot(fire.y_m) < 0.6,
            "the device burns at the origin: {fire:?}"
        );
        assert_eq!(fire.seen_by, ["spot2"]);

        // spot1 sees nothing itself; its view of the fleet holds the fire, and its own field's
        // heat flux rises around it.
        let spot1 = bus.with_robot(RobotId::new("spot1").unwrap());
        let mut view = spot1.subscribe(topic::FLEET_FIRES, 8).await.unwrap();
        let mut flux = spot1.subscribe_grid(topic::HEAT_FLUX, 8).await.unwrap();
        tokio::time::timeout(Duration::from_secs(30), async {
            loop {
                let v = view.recv().await.expect("spot1's view");
                if v.fires.iter().any(|f| f.id == fire.id) {
                    break;
                }
            }
        })
        .await
        .expect("spot1's field/fleet_fires holds the fire within 30 s");
        tokio::time::timeout(Duration::from_secs(30), async {
            loop {
                let g = flux.recv().await.expect("spot1's heat flux");
                let q = g.heat_flux_w_m2().unwrap();
                let spec = firefield_nodes::convert::grid_spec(&g).unwrap();
                let at = spec.cell_of(1.0, 0.0).unwrap();
                if q[spec.index(at)] > 1000.0 {
                    break;
                }
            }
        })
        .await
        .expect("spot1's field models the fleet's fire within 30 s");
        // And its planner plans for it, around the fire.
        let mut path = spot1.subscribe(topic::PATH, 8).await.unwrap();
        let p = tokio::time::timeout(Duration::from_secs(30), path.recv())
            .await
            .expect("spot1's planner sends a path within 30 s")
            .unwrap();
        assert!(!p.poses.is_empty());
        bus.close().await;
    });
}

#[test]
fn an_edge_for_listed_robots_shares_the_fleets_fires() {
    a_fleet_edge_shares_the_fire_one_robot_sees("spot1,spot2");
}

#[test]
fn an_edge_for_every_robot_that_announces_itself_shares_the_fleets_fires() {
    a_fleet_edge_shares_the_fire_one_robot_sees("*");
}

/// The load workload of `firefield bench --fleet` measures what it says: every robot's frames
/// give paths (two in three change the plan), with latencies and a CPU figure.
#[test]
fn the_fleet_load_workload_gives_each_robots_paths() {
    use firefield_services::fleet_load::{FleetLoadOptions, fleet_load};
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let options = FleetLoadOptions {
        robots: 2,
        frames: 30,
        ..FleetLoadOptions::default()
    };
    let load = runtime.block_on(fleet_load(options)).unwrap();
    assert_eq!((load.robots, load.frames), (2, 30));
    // 20 frames of 30 change each robot's plan; the last ones may still be on their way.
    assert!(
        load.path_ms.len() + load.missing_paths == 40,
        "{} paths, {} missing",
        load.path_ms.len(),
        load.missing_paths
    );
    assert!(load.missing_paths <= 4, "{load:?}");
    // Generous: on a loaded 2-core machine a frame waits up to a LiDAR period (0.5 s) and more.
    let p50 = load.path_quantile_ms(0.5).unwrap();
    assert!(p50 > 0.0 && p50 < 5_000.0, "{p50}");
    assert!(load.cpu_s > 0.0 && load.wall_s > 2.0, "{load:?}");
}

/// Whether a liveliness token `key` is alive, as `bus` sees it.
async fn token_alive(bus: &Bus, key: &str) -> bool {
    let Ok(replies) = bus.session().liveliness().get(key).await else {
        return false;
    };
    replies.recv_async().await.is_ok()
}

/// Until the token `key` is alive (for 60 s at most).
async fn until_alive(bus: &Bus, key: &str, what: &str) {
    tokio::time::timeout(Duration::from_secs(60), async {
        while !token_alive(bus, key).await {
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    })
    .await
    .unwrap_or_else(|_| panic!("{what} within 60 s"));
}

/// An operator's goal for `robot` (latched: whoever subscribes later asks for it).
async fn operator_goal(
    bus: &Bus,
    robot: &RobotId,
    goal_id: &str,
) -> firefield_bus::Publisher<firefield_proto::msg::Goal> {
    let goals = bus.publisher(topic::GOAL, true).await.unwrap();
    let header = firefield_proto::msg::Header::map(now_ns(), robot);
    goals
        .put(&firefield_proto::msg::Goal {
            stamp_ns: header.stamp_ns,
            frame_id: header.frame_id,
            robot_id: header.robot_id,
            goal_id: goal_id.into(),
            x_m: 5.0,
            y_m: 0.0,
        })
        .await
        .unwrap();
    goals
}

/// The first message of `sub` stamped after `after_ns` (30 s at most).
async fn first_after<T: firefield_proto::Message + Send + 'static>(
    sub: &mut firefield_bus::Subscriber<T>,
    after_ns: u64,
    what: &str,
) -> T {
    tokio::time::timeout(Duration::from_secs(30), async {
        loop {
            let m = sub.recv().await.unwrap();
            if m.stamp_ns() > after_ns {
                break m;
            }
        }
    })
    .await
    .unwrap_or_else(|_| panic!("{what} within 30 s"))
}

/// Two command posts, their routers connected: edge `a` serves spot1, which is connected to edge
/// `b` only; an operator on `b` gives it a goal and sees a's path for it. Edge `a` is killed: `b`
/// takes spot1 over, with its fire map and its goal, and the paths go on.
#[test]
fn a_second_command_post_takes_over_the_robots_of_one_that_dies() {
    let (port_a, port_b) = (free_port(), free_port());
    let (at_a, at_b) = (
        format!("tcp/127.0.0.1:{port_a}"),
        format!("tcp/127.0.0.1:{port_b}"),
    );
    let edge_config = data("../../deploy").join("zenoh/edge.json5");
    let edge = |id: &str, listen: &str, connect: Option<&str>| {
        let mut args = vec![
            "edge",
            "--zenoh",
            path_str(&edge_config),
            "--listen",
            listen,
            "--scenario",
            "wide-margin",
            "--robots",
            "*",
            "--edge-id",
            id,
        ];
        if let Some(other) = connect {
            args.extend(["--connect", other]);
        }
        spawn(&args)
    };
    let edge_a = edge("a", &at_a, None);
    let _edge_b = edge("b", &at_b, Some(&at_a));
    let _spot1 = spawn(&[
        "robot",
        "--connect",
        &at_b,
        "--listen",
        "tcp/127.0.0.1:0",
        "--scenario",
        "wide-margin",
    ]);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(async {
        let bus = operator(&at_b).await;
        let spot1 = RobotId::new("spot1").unwrap();
        let mut paths = bus.subscribe(topic::PATH, 64).await.unwrap();
        let mut fires = bus.subscribe(topic::FIRES, 16).await.unwrap();
        // Both claim spot1; a, the lowest id, serves it.
        until_alive(&bus, &keys::claim(&spot1, "b").unwrap(), "b's claim").await;
        until_alive(
            &bus,
            &keys::serving(&spot1, "a").unwrap(),
            "a serving spot1",
        )
        .await;
        assert!(!token_alive(&bus, &keys::serving(&spot1, "b").unwrap()).await);
        // The operator on b commands spot1, which a serves: the goal crosses the mesh.
        until_alive(
            &bus,
            &keys::alive(&spot1, keys::Service::Planner),
            "a's planner",
        )
        .await;
        let goals = operator_goal(&bus, &spot1, "from-b").await;
        let first = tokio::time::timeout(Duration::from_secs(60), async {
            loop {
                let p = paths.recv().await.unwrap();
                if p.goal_id == "from-b" {
                    break p;
                }
            }
        })
        .await
        .expect("a's path for b's goal within 60 s");
        // The goal is a's now, and the operator's publisher goes: whoever gives it to a later
        // planner, it is not this one.
        drop(goals);
        tokio::time::timeout(Duration::from_secs(60), async {
            while fires.recv().await.unwrap().fires.is_empty() {}
        })
        .await
        .expect("a's field sees the fire within 60 s");

        let killed_ns = now_ns();
        drop(edge_a);
        until_alive(
            &bus,
            &keys::serving(&spot1, "b").unwrap(),
            "b serving spot1",
        )
        .await;
        // b's first fire map (stamped on its clock after a died) starts from the one a
        // published: the fire is there at once.
        let taken = first_after(&mut fires, killed_ns, "b's fire map").await;
        assert!(
            !taken.fires.is_empty(),
            "b took the fire map over: {taken:?}"
        );
        // And b's planner plans for the goal spot1 had.
        let next = first_after(&mut paths, killed_ns, "b's path").await;
        assert_eq!(next.goal_id, first.goal_id);
        bus.close().await;
    });
}
