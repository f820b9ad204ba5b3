//! Mutual TLS and the router's access control (issue 7): certificates from `make_certs`, a
//! router with the edge's certificate and the ACL, and clients of each role on `tls/`.

use std::path::Path;

use firefield_bus::tls::{Role, Tls, make_certs};
use firefield_bus::{Bus, BusConfig};
use firefield_proto::keys::topic;
use firefield_proto::msg::{FieldConfig, Goal, Grid, GridSpec, Header, PlanState, Status};

use crate::common::{STAMP_NS, pose, spot, within};

fn router_config(dir: &Path) -> BusConfig {
    BusConfig {
        mode: Some("router".to_owned()),
        listen: vec!["tls/127.0.0.1:0".to_owned()],
        tls: Some(Tls {
            dir: dir.to_owned(),
            role: Role::Edge,
        }),
        access_control: true,
        ..BusConfig::new(spot())
    }
}

fn client_config(dir: &Path, role: Role, router: &[String]) -> BusConfig {
    BusConfig {
        mode: Some("client".to_owned()),
        connect: router.to_vec(),
        tls: Some(Tls {
            dir: dir.to_owned(),
            role,
        }),
        ..BusConfig::new(spot())
    }
}

fn goal() -> Goal {
    let h = Header::map(STAMP_NS, &spot());
    Goal {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        goal_id: "g1".to_owned(),
        x_m: 1.0,
        y_m: 2.0,
    }
}

fn occupancy() -> Grid {
    let spec = GridSpec {
        width: 2,
        height: 2,
        resolution_m: 0.1,
        origin_x_m: 0.0,
        origin_y_m: 0.0,
    };
    Grid::occupancy_from_u8(Header::map(STAMP_NS, &spot()), spec, vec![0, 254, 0, 0]).unwrap()
}

fn field_config() -> FieldConfig {
    let h = Header::map(STAMP_NS, &spot());
    FieldConfig {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        caution: 1.0,
        beta: 10.0,
        h_robot_m: 0.5,
        robot_radius_m: 0.3,
    }
}

/// Everything the client's link carried before this has been through the router: a
/// subscription's history query (on the same link, after them) has been answered. A query
/// that goes unanswered (seen about once in three runs on a loaded machine, right after the
/// TLS session opens) is asked again by a new subscription, up to 10 s in all.
async fn barrier(client: &Bus) {
    within("the barrier's answer", async {
        loop {
            let mut config = client.subscribe(topic::FIELD_CONFIG, 1).await.unwrap();
            if tokio::time::timeout(std::time::Duration::from_secs(3), config.recv())
                .await
                .is_ok_and(|c| c.is_some())
            {
                return;
            }
        }
    })
    .await;
}

// One story, told in order: the certificates, then each role at the router.
#[allow(clippy::too_many_lines)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn roles_publish_only_their_own_keys_and_strangers_cannot_connect() {
    let tmp = tempfile::tempdir().unwrap();
    let certs = make_certs(tmp.path(), &[], false).unwrap();
    assert_eq!(certs.roles.len(), 4);
    for (_, cert, key) in &certs.roles {
        let text = std::fs::read_to_string(cert).unwrap();
        assert!(text.starts_with("-----BEGIN CERTIFICATE-----"), "{text}");
        assert!(
            std::fs::read_to_string(key)
                .unwrap()
                .contains("PRIVATE KEY")
        );
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt as _;
            let mode = std::fs::metadata(key).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, 0o600, "{}", key.display());
        }
    }
    // Not over an existing set without being told.
    let again = make_certs(tmp.path(), &[], false).unwrap_err();
    assert!(again.contains("--force"), "{again}");

    let router = within("the router", Bus::open(&router_config(tmp.path())))
        .await
        .unwrap();
    let locators = within("locators", router.locators()).await;
    assert!(
        locators.iter().all(|l| l.starts_with("tls/127.0.0.1:")),
        "{locators:?}"
    );
    let mut goals = router.subscribe(topic::GOAL, 8).await.unwrap();
    let mut grids = router.subscribe(topic::OCCUPANCY, 8).await.unwrap();
    let mut poses = router.subscribe(topic::POSE, 8).await.unwrap();
    let mut plan_statuses = router.subscribe(topic::STATUS, 8).await.unwrap();
    let mut own_statuses = router.subscribe(topic::ROBOT_STATUS, 8).await.unwrap();
    // The router's latest config answers the barrier queries.
    let config = router.publisher(topic::FIELD_CONFIG, true).await.unwrap();
    config.put(&field_config()).await.unwrap();

    // An operator tool may send a goal, not an occupancy grid.
    let operator = within(
        "the operator's session",
        Bus::open(&client_config(tmp.path(), Role::Operator, &locators)),
    )
    .await
    .unwrap();
    operator
        .publisher(topic::OCCUPANCY, false)
        .await
        .unwrap()
        .put(&occupancy())
        .await
        .unwrap();
    operator
        .publisher(topic::GOAL, false)
        .await
        .unwrap()
        .put(&goal())
        .await
        .unwrap();
    barrier(&operator).await;
    assert_eq!(
        within("the operator's goal", goals.recv()).await,
        Some(goal())
    );
    assert_eq!(
        grids.try_recv(),
        None,
        "an operator published field/occupancy"
    );

    // A viewer may send nothing.
    let viewer = within(
        "the viewer's session",
        Bus::open(&client_config(tmp.path(), Role::Viewer, &locators)),
    )
    .await
    .unwrap();
    viewer
        .publisher(topic::GOAL, false)
        .await
        .unwrap()
        .put(&goal())
        .await
        .unwrap();
    barrier(&viewer).await;
    assert_eq!(goals.try_recv(), None, "a viewer published a goal");

    // The robot may send its pose, not a goal.
    let robot = within(
        "the robot's session",
        Bus::open(&client_config(tmp.path(), Role::Robot, &locators)),
    )
    .await
    .unwrap();
    robot
        .publisher(topic::GOAL, false)
        .await
        .unwrap()
        .put(&goal())
        .await
        .unwrap();
    robot
        .publisher(topic::POSE, false)
        .await
        .unwrap()
        .put(&pose(1.5))
        .await
        .unwrap();
    // Its own link_lost report passes on state/status; plan/status is the planner's.
    let lost = Status {
        stamp_ns: STAMP_NS,
        frame_id: "map".to_owned(),
        robot_id: "spot1".to_owned(),
        goal_id: "g1".to_owned(),
        state: PlanState::LinkLost,
        message: "no fresh plan for 1.0 s".to_owned(),
    };
    for status in [topic::STATUS, topic::ROBOT_STATUS] {
        robot
            .publisher(status, false)
            .await
            .unwrap()
            .put(&lost)
            .await
            .unwrap();
    }
    barrier(&robot).await;
    assert_eq!(
        within("the robot's pose", poses.recv()).await,
        Some(pose(1.5))
    );
    assert_eq!(goals.try_recv(), None, "the robot published a goal");
    assert_eq!(
        within("the robot's own status", own_statuses.recv()).await,
        Some(lost)
    );
    assert_eq!(
        plan_statuses.try_recv(),
        None,
        "the robot published plan/status"
    );

    // Without a certificate, or with one from another CA, no session.
    let no_cert = tmp.path().join("no-cert.json5");
    std::fs::write(
        &no_cert,
        format!(
            "{{ mode: \"client\", connect: {{ endpoints: [\"{}\"] }}, \
             transport: {{ link: {{ tls: {{ root_ca_certificate: \"{}\" }} }} }} }}",
            locators[0],
            certs.ca.display()
        ),
    )
    .unwrap();
    let stranger = BusConfig {
        zenoh_config: Some(no_cert),
        ..BusConfig::new(spot())
    };
    assert!(
        within("a session without a certificate", Bus::open(&stranger))
            .await
            .is_err(),
        "a session without a certificate connected"
    );
    let other = tempfile::tempdir().unwrap();
    make_certs(other.path(), &[], false).unwrap();
    let foreign = client_config(other.path(), Role::Operator, &locators);
    assert!(
        within(
            "a session with another CA's certificate",
            Bus::open(&foreign)
        )
        .await
        .is_err(),
        "a session with a foreign certificate connected"
    );
    // A plain TCP client is refused locally: tls/ needs certificates.
    let plain = BusConfig {
        connect: locators.clone(),
        ..BusConfig::new(spot())
    };
    let err = Bus::open(&plain).await.unwrap_err().to_string();
    assert!(err.contains("--tls-dir"), "{err}");

    for bus in [operator, viewer, robot, router] {
        within("close", bus.close()).await;
    }
}

/// A ROS 2 goal from RViz2 (`/goal_pose`).
fn goal_pose() -> firefield_ros2::msg::geometry_msgs::PoseStamped {
    let mut g = firefield_ros2::msg::geometry_msgs::PoseStamped::default();
    g.header.frame_id = "map".into();
    g.pose.position.x = 3.0;
    g.pose.orientation.w = 1.0;
    g
}

// The ROS 2 face behind the router's access control: the edge's latched map reaches a viewer
// that subscribes late (through zenoh-ext's `@adv` keys), an operator's RViz2 may send a goal,
// a viewer may not.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_acl_opens_the_ros2_domain_of_the_face_to_the_roles_that_speak_it() {
    use firefield_ros2::msg::geometry_msgs::PoseStamped;
    use firefield_ros2::msg::nav_msgs::OccupancyGrid;
    use firefield_ros2::rmw::Qos;

    let tmp = tempfile::tempdir().unwrap();
    make_certs(tmp.path(), &[], false).unwrap();
    let router_config = BusConfig {
        ros2_domains: vec![7],
        ..router_config(tmp.path())
    };
    let router = within("the router", Bus::open(&router_config))
        .await
        .unwrap();
    let locators = within("locators", router.locators()).await;
    let config = router.publisher(topic::FIELD_CONFIG, true).await.unwrap();
    config.put(&field_config()).await.unwrap();
    let probe = within("the router's node", router.ros2_node(7, "/", "probe"))
        .await
        .unwrap();
    let mut goals = probe
        .subscriber::<PoseStamped>("/goal_pose", Qos::default_profile(), 8)
        .await
        .unwrap();

    // The edge's face, a client of the router here, publishes the map (TRANSIENT_LOCAL).
    let edge = within(
        "the edge's session",
        Bus::open(&client_config(tmp.path(), Role::Edge, &locators)),
    )
    .await
    .unwrap();
    let face = within("the face's node", edge.ros2_node(7, "/", "firefield_edge"))
        .await
        .unwrap();
    let maps = face
        .publisher::<OccupancyGrid>("/firefield/occupancy", Qos::map())
        .await
        .unwrap();
    let mut map = OccupancyGrid::default();
    map.header.frame_id = "map".into();
    map.info.width = 2;
    map.info.height = 1;
    map.info.resolution = 0.5;
    map.data = vec![0, 100];
    maps.put(&map).await.unwrap();
    barrier(&edge).await;

    // A viewer (RViz2 for watching) started after it gets the map from the edge's cache.
    let viewer = within(
        "the viewer's session",
        Bus::open(&client_config(tmp.path(), Role::Viewer, &locators)),
    )
    .await
    .unwrap();
    let rviz = within("the viewer's node", viewer.ros2_node(7, "/", "rviz"))
        .await
        .unwrap();
    let mut late = rviz
        .subscriber::<OccupancyGrid>("/firefield/occupancy", Qos::map(), 2)
        .await
        .unwrap();
    let got = within("the latched map through the ACL", late.recv())
        .await
        .unwrap();
    assert_eq!(got.msg, map);

    // The viewer's goal is refused at the router; the operator's passes.
    let viewer_goals = rviz
        .publisher::<PoseStamped>("/goal_pose", Qos::default_profile())
        .await
        .unwrap();
    viewer_goals.put(&goal_pose()).await.unwrap();
    barrier(&viewer).await;
    assert!(goals.try_recv().is_none(), "a viewer published /goal_pose");
    let operator = within(
        "the operator's session",
        Bus::open(&client_config(tmp.path(), Role::Operator, &locators)),
    )
    .await
    .unwrap();
    let operator_rviz = within("the operator's node", operator.ros2_node(7, "/", "rviz"))
        .await
        .unwrap();
    let operator_goals = operator_rviz
        .publisher::<PoseStamped>("/goal_pose", Qos::default_profile())
        .await
        .unwrap();
    let got = within("the operator's goal", async {
        loop {
            // Until the router's subscription has reached the operator's session.
            operator_goals.put(&goal_pose()).await.unwrap();
            let wait = std::time::Duration::from_millis(500);
            if let Ok(Some(g)) = tokio::time::timeout(wait, goals.recv()).await {
                break g;
            }
        }
    })
    .await;
    assert_eq!(got.msg, goal_pose());
}

#[test]
fn the_acl_names_the_ros2_keys_only_of_the_domains_it_is_given() {
    let closed = firefield_bus::tls::access_control(&[]).to_string();
    assert!(!closed.contains("@ros2_lv"), "{closed}");
    let open = firefield_bus::tls::access_control(&[3]).to_string();
    for key in firefield_bus::tls::ros2_keys(3) {
        assert!(open.contains(&format!("\"{key}\"")), "{key}: {open}");
    }
    // Every key expression in it is one Zenoh accepts.
    let acl: serde_json::Value = serde_json::from_str(&open).unwrap();
    for rule in acl["rules"].as_array().unwrap() {
        for key in rule["key_exprs"].as_array().unwrap() {
            let key = key.as_str().unwrap();
            assert!(zenoh::key_expr::KeyExpr::try_from(key).is_ok(), "{key}");
        }
    }
}
