//! The ROS 2 face on real sessions: what a ROS 2 participant on rmw_zenoh sees of firefield's
//! nodes (tokens, data keys, attachments, CDR), the map for a late subscriber, and inputs from
//! bag players and older distributions.

use firefield_bus::ros2::RosNode;
use firefield_ros2::msg::builtin_interfaces::Time;
use firefield_ros2::msg::geometry_msgs::{Point, Pose, PoseStamped, Quaternion};
use firefield_ros2::msg::nav_msgs::{MapMetaData, OccupancyGrid};
use firefield_ros2::msg::std_msgs::Header;
use firefield_ros2::msg::{self, RosMessage};
use firefield_ros2::rmw::{Attachment, Qos};

use crate::common::{connect_to, eventually, listener, liveliness_keys, within};

fn map(stamp_sec: i32) -> OccupancyGrid {
    OccupancyGrid {
        header: Header {
            stamp: Time {
                sec: stamp_sec,
                nanosec: 5,
            },
            frame_id: "map".into(),
        },
        info: MapMetaData {
            map_load_time: Time::default(),
            resolution: 0.5,
            width: 3,
            height: 2,
            origin: Pose {
                position: Point {
                    x: -1.0,
                    y: 2.0,
                    z: 0.0,
                },
                orientation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                },
            },
        },
        data: vec![0, 100, -1, 50, 0, 0],
    }
}

async fn node(bus: &firefield_bus::Bus, name: &str) -> RosNode {
    within("node", bus.ros2_node(0, "/", name)).await.unwrap()
}

async fn tokens(bus: &firefield_bus::Bus) -> Vec<String> {
    liveliness_keys(bus, "@ros2_lv/0/**").await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_ros_tool_sees_the_node_its_publisher_and_the_map_as_rmw_zenoh_writes_them() {
    let a = listener().await;
    let b = connect_to(&a).await;
    let firefield = node(&a, "firefield_field").await;
    let maps = within(
        "publisher",
        firefield.publisher::<OccupancyGrid>("/firefield/occupancy", Qos::map()),
    )
    .await
    .unwrap();

    // The graph, as `ros2 node list` / `ros2 topic list` read it.
    let zid = a.session().zid().to_string();
    let hash = msg::type_hash::<OccupancyGrid>();
    let found = eventually("tokens", || async {
        let t = tokens(&b).await;
        (t.len() >= 2).then_some(t)
    })
    .await;
    let node_token = found.iter().find(|t| t.contains("/NN/")).unwrap();
    assert_eq!(firefield.token(), node_token);
    let parts: Vec<&str> = node_token.split('/').collect();
    assert_eq!(parts[..3], ["@ros2_lv", "0", zid.as_str()]);
    assert_eq!(parts[3], parts[4], "a node's entity id is its node id");
    assert_eq!(parts[5..], ["NN", "%", "%", "firefield_field"]);
    let pub_token = found.iter().find(|t| t.contains("/MP/")).unwrap();
    assert!(
        pub_token.ends_with(&format!(
            "/MP/%/%/firefield_field/%firefield%occupancy/nav_msgs::msg::dds_::OccupancyGrid_/{hash}/:1:,1:,:,:,,"
        )),
        "{pub_token}"
    );

    // The data, as a ROS 2 subscription takes it.
    let raw = within(
        "raw subscriber",
        b.session()
            .declare_subscriber("0/firefield/occupancy/nav_msgs::msg::dds_::OccupancyGrid_/*"),
    )
    .await
    .unwrap();
    let wanted = map(1_700_000_000);
    let sample = eventually("the map reaches a plain subscriber", || async {
        within("put", maps.put(&wanted)).await.unwrap();
        tokio::time::timeout(std::time::Duration::from_millis(200), raw.recv_async())
            .await
            .ok()
            .and_then(Result::ok)
    })
    .await;
    assert_eq!(
        sample.key_expr().as_str(),
        format!("0/firefield/occupancy/nav_msgs::msg::dds_::OccupancyGrid_/{hash}")
    );
    let payload = sample.payload().to_bytes();
    assert_eq!(payload[..4], [0, 1, 0, 0], "CDR little-endian");
    assert_eq!(msg::decode::<OccupancyGrid>(&payload).unwrap(), wanted);
    let attachment = sample
        .attachment()
        .expect("rmw_zenoh drops samples without one");
    let bytes = attachment.to_bytes();
    assert_eq!(bytes.len(), 33);
    let attachment = Attachment::parse(&bytes).unwrap();
    assert!(attachment.sequence_number >= 1);
    assert_eq!(attachment.gid, maps.gid());
    assert!(attachment.source_timestamp_ns > 1_700_000_000_000_000_000);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_late_transient_local_subscription_gets_the_map_from_the_publishers_cache() {
    let a = listener().await;
    let firefield = node(&a, "firefield_field").await;
    let maps = within(
        "publisher",
        firefield.publisher::<OccupancyGrid>("/firefield/occupancy", Qos::map()),
    )
    .await
    .unwrap();
    within("put", maps.put(&map(1))).await.unwrap();
    within("put", maps.put(&map(2))).await.unwrap();

    // RViz2 started after the map was published.
    let b = connect_to(&a).await;
    let rviz = node(&b, "rviz").await;
    let mut late = within(
        "subscriber",
        rviz.subscriber::<OccupancyGrid>("/firefield/occupancy", Qos::map(), 4),
    )
    .await
    .unwrap();
    let got = within("the cached map", late.recv()).await.unwrap();
    assert_eq!(got.msg, map(2), "depth 1: only the last map");
    assert_eq!(got.attachment.map(|a| a.gid), Some(maps.gid()));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn inputs_come_with_any_type_hash_with_or_without_attachment_and_junk_is_counted() {
    let a = listener().await;
    let b = connect_to(&a).await;
    let firefield = node(&a, "firefield_planner").await;
    let mut goals = within(
        "subscriber",
        firefield.subscriber::<PoseStamped>("/goal_pose", Qos::default_profile(), 8),
    )
    .await
    .unwrap();
    let goal = PoseStamped {
        header: Header {
            stamp: Time { sec: 3, nanosec: 0 },
            frame_id: "map".into(),
        },
        pose: Pose {
            position: Point {
                x: 1.5,
                y: -2.0,
                z: 0.0,
            },
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
        },
    };
    let payload = msg::encode(&goal).unwrap();
    // A Humble-era publisher (no type hash) through a bridge that drops attachments, then junk.
    let key = "0/goal_pose/geometry_msgs::msg::dds_::PoseStamped_/TypeHashNotSupported";
    // Put until the subscription is matched (Zenoh says nothing when it is).
    let got = within("a goal without attachment", async {
        loop {
            b.session().put(key, payload.clone()).await.unwrap();
            let wait = std::time::Duration::from_millis(200);
            if let Ok(Some(got)) = tokio::time::timeout(wait, goals.recv()).await {
                break got;
            }
        }
    })
    .await;
    assert_eq!(got.msg, goal);
    assert_eq!(got.attachment, None);
    assert_eq!(got.key, key);
    while goals.try_recv().is_some() {}
    within("put junk", b.session().put(key, vec![0_u8, 1, 0, 0, 7]))
        .await
        .unwrap();
    let mut later = goal.clone();
    later.pose.position.x = 4.0;
    within("put", b.session().put(key, msg::encode(&later).unwrap()))
        .await
        .unwrap();
    let next = within("the goal after the junk", goals.recv())
        .await
        .unwrap();
    assert_eq!(next.msg, later);
    assert_eq!(goals.dropped_total(), 1, "{:?}", goals.dropped());
    assert_eq!(PoseStamped::NAME, "geometry_msgs/msg/PoseStamped");
}
