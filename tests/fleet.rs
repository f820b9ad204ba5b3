//! A fleet on one edge, as deployed: `firefield edge --robots` and one `firefield robot` per
//! robot as separate OS processes over TCP loopback, observed by an operator's Zenoh session.
//! The in-process demo of a fleet is in tests/scenarios.rs.

// Tests: a panic is a failure with its message.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::process::{Command, Stdio};
use std::time::Duration;

use common::{Reaped, data, free_port, path_str};
use firefield_bus::{Bus, BusConfig};
use firefield_proto::RobotId;
use firefield_proto::keys::{self, topic};
use firefield_proto::msg::FleetFires;

fn spawn(args: &[&str]) -> Reaped {
    Reaped(
        Command::new(env!("CARGO_BIN_EXE_firefield"))
            .args(args)
            .env("RUST_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start firefield"),
    )
}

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
