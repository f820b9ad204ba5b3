//! The robot–edge split as deployed: `firefield edge` and `firefield robot` as separate OS
//! processes connected over TCP loopback, observed by a third Zenoh session the way an
//! operator tool would; and every file of deploy/ parsed.

// Tests: a panic is a failure with its message.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::process::Command;
use std::time::Duration;

use common::{data, free_port, path_str, spawn};
use firefield_bus::{Bus, BusConfig};
use firefield_proto::RobotId;
use firefield_proto::keys::topic;
use firefield_proto::msg::PlanState;

fn deploy(name: &str) -> std::path::PathBuf {
    data("../../deploy").join(name)
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

/// A session on `config` once the edge accepts it (it may still be starting): tried again
/// for 30 s.
async fn open_when_up(config: &BusConfig) -> Bus {
    tokio::time::timeout(Duration::from_secs(30), async {
        loop {
            match Bus::open(config).await {
                Ok(bus) => break bus,
                Err(_) => tokio::time::sleep(Duration::from_millis(200)).await,
            }
        }
    })
    .await
    .expect("the edge router accepts a session within 30 s")
}

#[test]
fn robot_and_edge_processes_reach_the_goal_over_tcp() {
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let edge_config = deploy("zenoh/edge.json5");
    let _edge = spawn(&[
        "edge",
        "--zenoh",
        path_str(&edge_config),
        "--listen",
        &endpoint,
        "--scenario",
        "fire-off",
    ]);
    let _robot = spawn(&[
        "robot",
        "--connect",
        &endpoint,
        // Loopback only: the robot's own listener must not open on every interface.
        "--listen",
        "tcp/127.0.0.1:0",
        "--scenario",
        "fire-off",
        "--send-goal",
    ]);

    runtime().block_on(async {
        let observer = BusConfig {
            connect: vec![endpoint.clone()],
            mode: Some("client".to_owned()),
            ..BusConfig::new(RobotId::new("spot1").unwrap())
        };
        let bus = open_when_up(&observer).await;
        let mut status = bus.subscribe(topic::STATUS, 16).await.unwrap();
        let reached = tokio::time::timeout(Duration::from_secs(90), async {
            while let Some(s) = status.recv().await {
                if s.state == PlanState::Reached {
                    return s;
                }
            }
            panic!("status stream ended");
        })
        .await
        .expect("the robot reaches the goal within 90 s");
        assert_eq!(reached.robot_id, "spot1");
        bus.close().await;
    });
}

#[test]
fn robot_and_edge_reach_the_goal_over_mutual_tls_with_roles() {
    let certs = tempfile::tempdir().unwrap();
    let dir = path_str(certs.path());
    let made = common::firefield(&["certs", "new", "--out", dir, "--json"]);
    made.assert_ok();
    assert_eq!(made.json()["roles"].as_array().unwrap().len(), 4);
    let endpoint = format!("tls/127.0.0.1:{}", free_port());
    let mut edge = spawn(&[
        "edge",
        "--tls-dir",
        dir,
        "--listen",
        &endpoint,
        "--scenario",
        "fire-off",
    ]);
    let _robot = spawn(&[
        "robot",
        "--tls-dir",
        dir,
        "--connect",
        &endpoint,
        "--listen",
        "tcp/127.0.0.1:0",
        "--scenario",
        "fire-off",
    ]);
    runtime().block_on(async {
        let operator = BusConfig {
            connect: vec![endpoint.clone()],
            mode: Some("client".to_owned()),
            tls: Some(firefield_bus::tls::Tls {
                dir: certs.path().to_owned(),
                role: firefield_bus::tls::Role::Operator,
            }),
            ..BusConfig::new(RobotId::new("spot1").unwrap())
        };
        let bus = tokio::time::timeout(Duration::from_secs(60), async {
            loop {
                // An edge that could not start (its port taken) fails the test at once, saying so.
                if let Some(status) = edge.0.try_wait().unwrap() {
                    panic!("the TLS edge exited: {status}");
                }
                match tokio::time::timeout(Duration::from_secs(5), Bus::open(&operator)).await {
                    Ok(Ok(bus)) => break bus,
                    Ok(Err(e)) => eprintln!("operator session not open yet: {e}"),
                    Err(_) => eprintln!("operator session not open after 5 s: trying again"),
                }
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
        })
        .await
        .expect("the edge accepts the operator's certificate within 60 s");
        let mut status = bus.subscribe(topic::STATUS, 16).await.unwrap();
        let goals = bus.publisher(topic::GOAL, false).await.unwrap();
        tokio::time::timeout(Duration::from_secs(30), goals.wait_for_subscribers())
            .await
            .expect("the planner subscribes within 30 s")
            .unwrap();
        let h = firefield_proto::msg::Header::map(1, bus.robot_id());
        goals
            .put(&firefield_proto::msg::Goal {
                stamp_ns: h.stamp_ns,
                frame_id: h.frame_id,
                robot_id: h.robot_id,
                goal_id: "over-tls".to_owned(),
                x_m: 5.0,
                y_m: 0.0,
            })
            .await
            .unwrap();
        // The robot's sensors reach the field service and the plan reaches the robot, all
        // through the edge's access control.
        let reached = tokio::time::timeout(Duration::from_secs(90), async {
            while let Some(s) = status.recv().await {
                if s.state == PlanState::Reached {
                    return s;
                }
            }
            panic!("status stream ended");
        })
        .await
        .expect("the robot reaches the goal over TLS within 90 s");
        assert_eq!(reached.goal_id, "over-tls");
        bus.close().await;
    });
}

/// Issue 18.1: with the shipped deploy files (only endpoints rewritten), an operator tool
/// started with nothing but `--connect` to the edge sees the whole key space: the robot's pose,
/// sensors and perception too, not only the edge's outputs. The robot is a peer that accepts no
/// connection, so a tool in Zenoh's default peer mode reaches it only through the router's
/// brokering, which needs the router's gossip.
#[test]
fn an_operator_tool_with_only_connect_sees_the_robot_through_the_edge() {
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let _edge = spawn(&[
        "edge",
        "--zenoh",
        path_str(&deploy("zenoh/edge.json5")),
        "--listen",
        &endpoint,
        "--scenario",
        "wall",
    ]);
    let _robot = spawn(&[
        "robot",
        "--zenoh",
        path_str(&deploy("zenoh/robot.json5")),
        "--connect",
        &endpoint,
        "--scenario",
        "wall",
    ]);
    runtime().block_on(async {
        // A session in Zenoh's default mode (peer), told only where the edge is (and to listen
        // on loopback alone, as every test here does).
        let tool = BusConfig {
            connect: vec![endpoint.clone()],
            listen: vec!["tcp/127.0.0.1:0".to_owned()],
            ..BusConfig::new(RobotId::new("spot1").unwrap())
        };
        let bus = open_when_up(&tool).await;
        let mut poses = bus.subscribe(topic::POSE, 4).await.unwrap();
        let mut clusters = bus.subscribe(topic::HOT_CLUSTERS, 4).await.unwrap();
        let pose = tokio::time::timeout(Duration::from_secs(60), poses.recv())
            .await
            .expect("the robot's pose reaches a peer tool within 60 s");
        assert_eq!(pose.unwrap().robot_id, "spot1");
        tokio::time::timeout(Duration::from_secs(60), clusters.recv())
            .await
            .expect("perception's clusters reach a peer tool within 60 s");
        // The robot's services are alive to it, as a gateway started so would show them.
        for service in ["sim", "perception", "field", "planner"] {
            let key = format!("firefield/spot1/alive/{service}");
            let alive = tokio::time::timeout(Duration::from_secs(30), async {
                loop {
                    let replies = bus.session().liveliness().get(&key).await.unwrap();
                    if replies.recv_async().await.is_ok() {
                        return;
                    }
                    // Not declared yet (the edge may still be starting): ask again.
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            })
            .await;
            assert!(
                alive.is_ok(),
                "{service} is not alive to a peer tool within 30 s"
            );
        }
        bus.close().await;
    });
    // A zenoh-python session, in peer and in client mode, hears the robot too.
    for mode in ["peer", "client"] {
        let heard = python_tool(&endpoint, mode);
        assert!(
            heard.status.success(),
            "zenoh-python in {mode} mode: {heard:?}"
        );
    }
    // And `firefield record` started with nothing but --connect records the robot's keys.
    let topics = record_with_only_connect(&endpoint);
    for key in [
        "state/pose",
        "sensors/lidar",
        "perception/hot_clusters",
        "field/occupancy",
    ] {
        assert!(
            topics.contains(&format!("firefield/spot1/{key}")),
            "the recording lacks {key}: {topics:?}"
        );
    }
    // And `firefield foxglove` so started shows the edge's map to the Foxglove app.
    foxglove_with_only_connect(&endpoint);
}

/// `firefield foxglove --connect endpoint`: a WebSocket client speaking the Foxglove protocol
/// lists the channels, subscribes to the occupancy grid and decodes one.
fn foxglove_with_only_connect(endpoint: &str) {
    use futures_util::{SinkExt as _, StreamExt as _};
    use tokio_tungstenite::tungstenite::Message;
    use tokio_tungstenite::tungstenite::client::IntoClientRequest as _;

    let addr = format!("127.0.0.1:{}", free_port());
    let _server = spawn(&[
        "foxglove",
        "--listen",
        &addr,
        "--connect",
        endpoint,
        "--zenoh-listen",
        "tcp/127.0.0.1:0",
    ]);
    runtime().block_on(async {
        let grid = tokio::time::timeout(Duration::from_secs(60), async {
            let mut socket = loop {
                let mut request = format!("ws://{addr}/").into_client_request().unwrap();
                request.headers_mut().insert(
                    "sec-websocket-protocol",
                    "foxglove.websocket.v1".parse().unwrap(),
                );
                match tokio_tungstenite::connect_async(request).await {
                    Ok((socket, _)) => break socket,
                    // Not listening yet.
                    Err(_) => tokio::time::sleep(Duration::from_millis(200)).await,
                }
            };
            loop {
                match socket.next().await.unwrap().unwrap() {
                    Message::Text(t) => {
                        let v: serde_json::Value = serde_json::from_str(&t).unwrap();
                        if v["op"] != "advertise" {
                            continue;
                        }
                        for c in v["channels"].as_array().unwrap() {
                            if c["topic"] == "/foxglove/spot1/occupancy" {
                                assert_eq!(c["schemaName"], "foxglove.Grid");
                                let sub = serde_json::json!({
                                    "op": "subscribe",
                                    "subscriptions": [{"id": 1, "channelId": c["id"]}],
                                });
                                socket
                                    .send(Message::Text(sub.to_string().into()))
                                    .await
                                    .unwrap();
                            }
                        }
                    }
                    Message::Binary(b) if b.len() > 13 && b[0] == 1 => {
                        assert_eq!(u32::from_le_bytes(b[1..5].try_into().unwrap()), 1);
                        break serde_json::from_slice::<serde_json::Value>(&b[13..]).unwrap();
                    }
                    _ => {}
                }
            }
        })
        .await
        .expect("the edge's map reaches the Foxglove client within 60 s");
        assert_eq!(grid["frame_id"], "map", "{grid}");
        assert!(grid["column_count"].as_u64().unwrap() > 0, "{grid}");
    });
}

/// The keys `firefield record --connect endpoint` (and a loopback listener) records in 4 s.
fn record_with_only_connect(endpoint: &str) -> std::collections::BTreeSet<String> {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("tool.mcap");
    let recorded = common::firefield(&[
        "record",
        "--out",
        path_str(&file),
        "--connect",
        endpoint,
        "--listen",
        "tcp/127.0.0.1:0",
        "--duration-s",
        "4",
        "--json",
    ]);
    recorded.assert_ok();
    firefield_record::messages(&file)
        .unwrap()
        .filter_map(Result::ok)
        .map(|m| m.topic)
        .collect()
}

/// Runs `tests/python/peer_tool.py` (a zenoh-python session told only `endpoint`) in `mode`;
/// `FIREFIELD_PYTHON` names the interpreter (default `python3`), which needs the
/// `eclipse-zenoh` package of the Zenoh firefield links (.ci/run installs it).
fn python_tool(endpoint: &str, mode: &str) -> std::process::Output {
    let python = std::env::var("FIREFIELD_PYTHON").unwrap_or_else(|_| "python3".to_owned());
    let has_zenoh = Command::new(&python)
        .args(["-c", "import zenoh"])
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        has_zenoh,
        "{python} cannot import zenoh: pip install eclipse-zenoh==1.10.2 (what .ci/run does)"
    );
    let script = data("../python/peer_tool.py");
    let out = Command::new(&python)
        .arg(&script)
        .args([endpoint, mode])
        .output()
        .expect("run python");
    eprintln!("{}", String::from_utf8_lossy(&out.stdout).trim());
    out
}

#[test]
fn deploy_zenoh_configs_open() {
    for (file, mode) in [
        ("edge.json5", "router"),
        ("edge-tls.json5", "router"),
        ("robot.json5", "peer"),
        ("operator.json5", "client"),
    ] {
        let path = deploy(&format!("zenoh/{file}"));
        let config = BusConfig {
            zenoh_config: Some(path.clone()),
            ..BusConfig::new(RobotId::new("spot1").unwrap())
        };
        let zenoh = config
            .to_zenoh()
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let text = format!("{zenoh:?}");
        assert!(text.contains(mode), "{file} is not in {mode} mode");
    }
}

#[test]
fn deploy_systemd_units_run_existing_commands_and_files() {
    for unit in ["firefield-edge.service", "firefield-robot.service"] {
        let text = std::fs::read_to_string(deploy(&format!("systemd/{unit}"))).unwrap();
        for section in ["[Unit]", "[Service]", "[Install]"] {
            assert!(text.contains(section), "{unit}: no {section}");
        }
        let exec = text
            .lines()
            .find_map(|l| l.strip_prefix("ExecStart="))
            .unwrap_or_else(|| panic!("{unit}: no ExecStart"));
        let args: Vec<&str> = exec.split_whitespace().collect();
        assert_eq!(args[0], "/usr/local/bin/firefield");
        // The subcommand exists and takes every flag the unit gives it.
        let help = Command::new(env!("CARGO_BIN_EXE_firefield"))
            .args([args[1], "--help"])
            .output()
            .unwrap();
        assert!(
            help.status.success(),
            "{unit}: `firefield {}` does not exist",
            args[1]
        );
        let help = String::from_utf8_lossy(&help.stdout);
        for flag in args.iter().filter(|a| a.starts_with("--")) {
            assert!(
                help.contains(flag),
                "{unit}: `firefield {}` has no {flag}",
                args[1]
            );
        }
        // The files it names are the ones deploy/ ships (installed under /etc/firefield).
        for file in args
            .iter()
            .filter_map(|a| a.strip_prefix("/etc/firefield/"))
        {
            assert!(
                deploy(file).is_file(),
                "{unit}: deploy/{file} does not exist"
            );
        }
    }
}

#[test]
fn a_service_shuts_down_cleanly_on_sigterm() {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let mut child = spawn(&[
        "run",
        "planner",
        "--listen",
        &endpoint,
        "--scenario",
        "fire-off",
    ]);
    // Up means its liveliness token is visible on Zenoh.
    runtime().block_on(async {
        let observer = BusConfig {
            connect: vec![endpoint.clone()],
            mode: Some("client".to_owned()),
            ..BusConfig::new(RobotId::new("spot1").unwrap())
        };
        tokio::time::timeout(Duration::from_secs(30), async {
            loop {
                if let Ok(bus) = Bus::open(&observer).await {
                    let replies = bus
                        .session()
                        .liveliness()
                        .get("firefield/spot1/alive/planner")
                        .await
                        .unwrap();
                    if replies.recv_async().await.is_ok() {
                        bus.close().await;
                        return;
                    }
                    bus.close().await;
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        })
        .await
        .expect("the planner declares its liveliness within 30 s");
    });
    let pid = child.0.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success()
    );
    let deadline = std::time::Instant::now() + Duration::from_secs(15);
    let status = loop {
        if let Some(status) = child.0.try_wait().unwrap() {
            break status;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "still running 15 s after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "a clean shutdown exits 0, got {status}");
}
