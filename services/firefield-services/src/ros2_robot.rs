//! The robot side of the ROS 2 face (docs/ros2.md, "Inputs"): a real Spot's ROS 2 sensors and
//! TF (spot_ros2, a thermal camera driver, a LiDAR driver) in, firefield's `sensors/*` and
//! `state/pose` out on the bus, for perception and the field. The conversions are
//! `firefield_ros2::inputs`; this shell moves the messages.

use firefield_bus::Bus;
use firefield_bus::ros2::{Received, RosPublisher, RosSubscriber};
use firefield_proto::keys::topic;
use firefield_ros2::inputs::{InputError, Outputs, RobotInputs};
use firefield_ros2::msg::RosMessage;
use firefield_ros2::msg::sensor_msgs::{CameraInfo, Image, PointCloud2};
use firefield_ros2::msg::tf2_msgs::TFMessage;
use firefield_ros2::rmw::{Durability, Qos};
use firefield_ros2::sensors_out;

use crate::ros2::Ros2Options;
use crate::{ServiceError, Shutdown};

/// `/tf_static`'s profile: every static transform a late subscription must still get.
fn tf_static_qos() -> Qos {
    Qos {
        durability: Durability::TransientLocal,
        depth: 100,
        ..Qos::default_profile()
    }
}

async fn subscribe<M: RosMessage>(
    node: &firefield_bus::ros2::RosNode,
    options: &Ros2Options,
    topic: &str,
    qos: Qos,
    capacity: usize,
) -> Result<RosSubscriber<M>, ServiceError> {
    Ok(node
        .subscriber(&options.config.resolve(topic), qos, capacity)
        .await?)
}

/// Runs the robot side until `shutdown`: every ROS 2 input converted and published on the
/// firefield keys of the bus's robot (the pose at each frame's stamp first). A dropped input is
/// counted per reason and logged (at most once a second per topic).
pub async fn run_ros2_robot(
    bus: Bus,
    options: Ros2Options,
    mut shutdown: Shutdown,
) -> Result<(), ServiceError> {
    let config = &options.config;
    let topics = &config.topics;
    let node = bus
        .ros2_node(options.domain, &config.namespace, &options.node_name)
        .await?;
    let sensor = Qos::sensor_data();
    let mut tf =
        subscribe::<TFMessage>(&node, &options, &topics.tf, Qos::default_profile(), 256).await?;
    let mut tf_static =
        subscribe::<TFMessage>(&node, &options, &topics.tf_static, tf_static_qos(), 64).await?;
    let mut thermal_info =
        subscribe::<CameraInfo>(&node, &options, &topics.thermal_camera_info, sensor, 4).await?;
    let mut depth_info =
        subscribe::<CameraInfo>(&node, &options, &topics.depth_camera_info, sensor, 4).await?;
    let mut thermal = subscribe::<Image>(&node, &options, &topics.thermal_image, sensor, 4).await?;
    let mut depth = subscribe::<Image>(&node, &options, &topics.depth_image, sensor, 4).await?;
    let mut lidar =
        subscribe::<PointCloud2>(&node, &options, &topics.lidar_points, sensor, 4).await?;
    let poses = bus.publisher(topic::POSE, true).await?;
    let thermal_out = bus.publisher(topic::THERMAL, false).await?;
    let depth_out = bus.publisher(topic::DEPTH, false).await?;
    let lidar_out = bus.publisher(topic::LIDAR, false).await?;
    let mut inputs = RobotInputs::new(bus.robot_id().clone(), config.clone());
    let mut warnings = Warnings::default();
    tracing::info!(domain = options.domain, node = %node.token(), "ROS 2 robot side up");
    loop {
        // Transforms and calibrations first: a frame is placed with what came before it.
        let result: Option<(String, Result<Outputs, InputError>)> = tokio::select! {
            biased;
            () = shutdown.wait() => break,
            Some(m) = tf_static.recv() => Some(posed(&m, inputs.on_tf(&m.msg, true))),
            Some(m) = tf.recv() => Some(posed(&m, inputs.on_tf(&m.msg, false))),
            Some(m) = thermal_info.recv() => noted(&m, inputs.on_thermal_info(&m.msg)),
            Some(m) = depth_info.recv() => noted(&m, inputs.on_depth_info(&m.msg)),
            Some(m) = lidar.recv() => Some((m.key.clone(), inputs.on_cloud(&m.msg))),
            Some(m) = thermal.recv() => Some((m.key.clone(), inputs.on_thermal(&m.msg))),
            Some(m) = depth.recv() => Some((m.key.clone(), inputs.on_depth(&m.msg))),
        };
        let Some((key, result)) = result else {
            continue;
        };
        match result {
            Ok(out) => {
                for pose in &out.poses {
                    poses.put(pose).await?;
                }
                if let Some(t) = &out.thermal {
                    thermal_out.put(t).await?;
                }
                if let Some(d) = &out.depth {
                    depth_out.put(d).await?;
                }
                if let Some(l) = &out.lidar {
                    lidar_out.put(l).await?;
                }
            }
            Err(e) => warnings.warn(&key, &e),
        }
    }
    tracing::info!(dropped = ?inputs.dropped(), "ROS 2 robot side stopped");
    Ok(())
}

/// A TF input: the poses it gives, to publish.
fn posed<M>(
    m: &Received<M>,
    result: Result<Vec<firefield_proto::msg::Pose>, InputError>,
) -> (String, Result<Outputs, InputError>) {
    let outputs = result.map(|poses| Outputs {
        poses,
        ..Outputs::default()
    });
    (m.key.clone(), outputs)
}

/// A calibration input: nothing to publish; an error is logged like a dropped frame.
fn noted<M>(
    m: &Received<M>,
    result: Result<(), InputError>,
) -> Option<(String, Result<Outputs, InputError>)> {
    match result {
        Ok(()) => None,
        Err(e) => Some((m.key.clone(), Err(e))),
    }
}

/// One warning per topic per second for dropped inputs (the counts per reason are the
/// machine's, [`RobotInputs::dropped`]).
#[derive(Default)]
struct Warnings {
    last: std::collections::BTreeMap<String, (std::time::Instant, u64)>,
}

impl Warnings {
    fn warn(&mut self, key: &str, e: &InputError) {
        let now = std::time::Instant::now();
        let entry = self.last.entry(key.to_owned()).or_insert((now, 0));
        if entry.1 > 0 && now.duration_since(entry.0) < std::time::Duration::from_secs(1) {
            entry.1 += 1;
            return;
        }
        let suppressed = entry.1.saturating_sub(1);
        *entry = (now, 1);
        tracing::warn!(
            key,
            reason = e.reason(),
            suppressed,
            "dropped a ROS 2 input: {e}"
        );
    }
}

/// The simulated Spot's sensors as its ROS 2 driver publishes them (`robot --ros2`): the pose on
/// `/tf`, the mounts on `/tf_static`, both cameras' images and infos, the LiDAR cloud.
pub(crate) struct RosDriver {
    _node: firefield_bus::ros2::RosNode,
    map_frame: String,
    body_frame: String,
    tf: RosPublisher<TFMessage>,
    tf_static: RosPublisher<TFMessage>,
    thermal_info: RosPublisher<CameraInfo>,
    depth_info: RosPublisher<CameraInfo>,
    thermal: RosPublisher<Image>,
    depth: RosPublisher<Image>,
    lidar: RosPublisher<PointCloud2>,
    /// The mounts seen so far, by child frame: `/tf_static` keeps one message, so each carries
    /// them all.
    mounts:
        std::collections::BTreeMap<String, firefield_ros2::msg::geometry_msgs::TransformStamped>,
}

impl RosDriver {
    pub(crate) async fn declare(bus: &Bus, options: &Ros2Options) -> Result<Self, ServiceError> {
        let config = &options.config;
        let topics = &config.topics;
        let node = bus
            .ros2_node(options.domain, &config.namespace, "firefield_sim")
            .await?;
        let sensor = Qos::sensor_data();
        let static_qos = Qos {
            depth: 1,
            ..tf_static_qos()
        };
        let resolve = |t: &str| config.resolve(t);
        Ok(Self {
            map_frame: config.map_frame.clone(),
            body_frame: config.body_frame.clone(),
            tf: node
                .publisher(&resolve(&topics.tf), Qos::default_profile())
                .await?,
            tf_static: node
                .publisher(&resolve(&topics.tf_static), static_qos)
                .await?,
            thermal_info: node
                .publisher(&resolve(&topics.thermal_camera_info), sensor)
                .await?,
            depth_info: node
                .publisher(&resolve(&topics.depth_camera_info), sensor)
                .await?,
            thermal: node
                .publisher(&resolve(&topics.thermal_image), sensor)
                .await?,
            depth: node
                .publisher(&resolve(&topics.depth_image), sensor)
                .await?,
            lidar: node
                .publisher(&resolve(&topics.lidar_points), sensor)
                .await?,
            mounts: std::collections::BTreeMap::new(),
            _node: node,
        })
    }

    fn setup(e: &firefield_ros2::convert::ConvertError) -> ServiceError {
        ServiceError::Setup(format!("the simulator's ROS 2 topics: {e}"))
    }

    pub(crate) async fn pose(
        &mut self,
        sim: &firefield_sim::Sim,
        now: u64,
    ) -> Result<(), ServiceError> {
        let map_from_robot = sim.map_from_robot();
        let tf = sensors_out::pose_tf(now, &self.map_frame, &self.body_frame, &map_from_robot)
            .map_err(|e| Self::setup(&e))?;
        self.tf.put(&tf).await?;
        Ok(())
    }

    async fn mount(
        &mut self,
        mount: firefield_ros2::msg::geometry_msgs::TransformStamped,
    ) -> Result<(), ServiceError> {
        if self.mounts.contains_key(&mount.child_frame_id) {
            return Ok(());
        }
        self.mounts.insert(mount.child_frame_id.clone(), mount);
        let all = TFMessage {
            transforms: self.mounts.values().cloned().collect(),
        };
        self.tf_static.put(&all).await?;
        Ok(())
    }

    pub(crate) async fn cameras(
        &mut self,
        sim: &firefield_sim::Sim,
        now: u64,
    ) -> Result<(), ServiceError> {
        let (image, info, mount) = sensors_out::thermal(&sim.thermal(now), &self.body_frame)
            .map_err(|e| Self::setup(&e))?;
        self.mount(mount).await?;
        self.thermal_info.put(&info).await?;
        self.thermal.put(&image).await?;
        let (image, info, mount) =
            sensors_out::depth(&sim.depth(now), &self.body_frame).map_err(|e| Self::setup(&e))?;
        self.mount(mount).await?;
        self.depth_info.put(&info).await?;
        self.depth.put(&image).await?;
        Ok(())
    }

    pub(crate) async fn lidar(
        &mut self,
        sim: &firefield_sim::Sim,
        now: u64,
    ) -> Result<(), ServiceError> {
        let cloud = sim.lidar(now);
        let map_from_robot = sim.map_from_robot();
        let (msg, mount) = sensors_out::lidar(&cloud, &map_from_robot, &self.body_frame)
            .map_err(|e| Self::setup(&e))?;
        self.mount(mount).await?;
        self.lidar.put(&msg).await?;
        Ok(())
    }
}
