//! The ROS 2 face: RViz2 and Nav2 see the maps, fires and plan; a Spot's ROS 2 sensors reach
//! perception.

use super::*;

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
