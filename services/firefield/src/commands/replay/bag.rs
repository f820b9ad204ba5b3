//! `firefield replay BAG.mcap` of a rosbag2 recording (`ros2 bag record -s mcap`, docs/ros2.md,
//! "Bags"): the robot's ROS 2 sensors and TF converted as the robot side converts them
//! (`firefield_ros2::inputs`), perception run on the frames, and field and planner on the
//! result, as `--run-edge` runs them on a firefield recording. Everything is published on the
//! robot's firefield keys (and recorded with `--record`), in the bag's order and timing.

use std::collections::BTreeMap;
use std::time::Duration;

use anyhow::{Context, Result};
use firefield_bus::Bus;
use firefield_core::grid::GridSpec;
use firefield_nodes::perception::{Perception, PerceptionParams};
use firefield_nodes::rerun::{Follow, KeyedPayload, Rerun};
use firefield_proto::RobotId;
use firefield_proto::keys::Topic;
use firefield_proto::msg::{Goal, MAP_FRAME};
use firefield_record::{McapWriter, Recorded};
use firefield_ros2::config::Ros2Config;
use firefield_ros2::convert;
use firefield_ros2::inputs::{InputError, Outputs, RobotInputs};
use firefield_ros2::msg::geometry_msgs::PoseStamped;
use firefield_ros2::msg::sensor_msgs::{CameraInfo, Image, PointCloud2};
use firefield_ros2::msg::tf2_msgs::TFMessage;
use firefield_ros2::msg::{self, RosMessage};
use nalgebra::Point2;

use super::{Raw, ReplayArgs, ReplayStats, progress_bar, rerun};

/// What the bag's topics are to the robot side (by the names of `--ros2-config`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Input {
    Tf { is_static: bool },
    ThermalInfo,
    DepthInfo,
    Thermal,
    Depth,
    Lidar,
    GoalPose,
}

/// The input a bag topic is, if any.
fn input_of(config: &Ros2Config, topic: &str) -> Option<Input> {
    let t = &config.topics;
    [
        (&t.tf, Input::Tf { is_static: false }),
        (&t.tf_static, Input::Tf { is_static: true }),
        (&t.thermal_camera_info, Input::ThermalInfo),
        (&t.depth_camera_info, Input::DepthInfo),
        (&t.thermal_image, Input::Thermal),
        (&t.depth_image, Input::Depth),
        (&t.lidar_points, Input::Lidar),
        (&t.goal_pose, Input::GoalPose),
    ]
    .into_iter()
    .find(|(name, _)| config.resolve(name) == topic)
    .map(|(_, input)| input)
}

/// What a bag replay did on the ROS 2 side (in the summary's `ros2`).
#[derive(Debug, Default, serde::Serialize)]
pub(super) struct BagStats {
    /// `rosbag2`.
    pub format: &'static str,
    /// Bag messages read, per input topic.
    pub inputs: BTreeMap<String, u64>,
    /// Bag messages not taken, per reason: the robot side's (`tf_unknown`, `bad_image`, ...),
    /// `undecodable_cdr`, `perception_refused`, `goal_refused`.
    pub dropped: BTreeMap<String, u64>,
    /// Thermal/depth pairs perception registered (each gives hot clusters).
    pub frames_registered: u64,
    /// Goals sent to the planner (`/goal_pose` in the bag, and `--goal`).
    pub goals: u64,
}

/// The robot side, perception and the edge, fed one bag message at a time.
pub(super) struct BagPipeline {
    robot: RobotId,
    config: Ros2Config,
    inputs: RobotInputs,
    perception: Perception,
    edge: Rerun,
    pub stats: BagStats,
    goal_seq: u64,
}

impl BagPipeline {
    pub fn new(robot: &RobotId, config: Ros2Config, spec: GridSpec) -> Self {
        Self {
            robot: robot.clone(),
            inputs: RobotInputs::new(robot.clone(), config.clone()),
            config,
            perception: Perception::new(robot.clone(), PerceptionParams::default()),
            edge: rerun(robot, spec, Follow::default()),
            stats: BagStats {
                format: "rosbag2",
                ..BagStats::default()
            },
            goal_seq: 0,
        }
    }

    fn drop_for(&mut self, reason: &str) {
        *self.stats.dropped.entry(reason.to_owned()).or_default() += 1;
    }

    fn decoded<M: RosMessage>(&mut self, m: &Recorded) -> Option<M> {
        match msg::decode::<M>(&m.data) {
            Ok(v) => Some(v),
            Err(e) => {
                self.drop_for("undecodable_cdr");
                tracing::warn!(topic = %m.topic, error = %e, "bag message dropped");
                None
            }
        }
    }

    /// Whether `topic` is one the pipeline takes.
    pub fn takes(&self, topic: &str) -> bool {
        input_of(&self.config, topic).is_some()
    }

    /// One bag message: the firefield inputs it gives (converted sensors and pose, perception's
    /// hot clusters and thermal cloud, goals), to publish and record, and what the edge
    /// publishes on them.
    pub fn on_message(
        &mut self,
        m: &Recorded,
    ) -> Result<(Vec<KeyedPayload>, Vec<KeyedPayload>), firefield_proto::ProtoError> {
        let Some(input) = input_of(&self.config, &m.topic) else {
            return Ok((Vec::new(), Vec::new()));
        };
        *self.stats.inputs.entry(m.topic.clone()).or_default() += 1;
        let converted: Result<Outputs, InputError> = match input {
            Input::Tf { is_static } => match self.decoded::<TFMessage>(m) {
                Some(tf) => self.inputs.on_tf(&tf, is_static).map(|poses| Outputs {
                    poses,
                    ..Outputs::default()
                }),
                None => return Ok((Vec::new(), Vec::new())),
            },
            Input::ThermalInfo | Input::DepthInfo => {
                let Some(info) = self.decoded::<CameraInfo>(m) else {
                    return Ok((Vec::new(), Vec::new()));
                };
                let result = if input == Input::ThermalInfo {
                    self.inputs.on_thermal_info(&info)
                } else {
                    self.inputs.on_depth_info(&info)
                };
                result.map(|()| Outputs::default())
            }
            Input::Thermal | Input::Depth => {
                let Some(image) = self.decoded::<Image>(m) else {
                    return Ok((Vec::new(), Vec::new()));
                };
                if input == Input::Thermal {
                    self.inputs.on_thermal(&image)
                } else {
                    self.inputs.on_depth(&image)
                }
            }
            Input::Lidar => match self.decoded::<PointCloud2>(m) {
                Some(cloud) => self.inputs.on_cloud(&cloud),
                None => return Ok((Vec::new(), Vec::new())),
            },
            Input::GoalPose => {
                let Some(pose) = self.decoded::<PoseStamped>(m) else {
                    return Ok((Vec::new(), Vec::new()));
                };
                match convert::goal_position(&pose, &self.config.map_frame) {
                    Ok(goal_m) => return self.goal(goal_m, m.log_time_ns),
                    Err(e) => {
                        self.drop_for("goal_refused");
                        tracing::warn!(topic = %m.topic, "goal dropped: {e}");
                        return Ok((Vec::new(), Vec::new()));
                    }
                }
            }
        };
        let out = match converted {
            Ok(out) => out,
            Err(e) => {
                // Counted by the robot side, per reason.
                tracing::debug!(topic = %m.topic, reason = e.reason(), "bag message dropped: {e}");
                return Ok((Vec::new(), Vec::new()));
            }
        };
        let mut inputs: Vec<KeyedPayload> = Vec::new();
        for pose in &out.poses {
            inputs.push((Topic::Pose, firefield_proto::encode(pose)?));
        }
        if let Some(l) = &out.lidar {
            inputs.push((Topic::Lidar, firefield_proto::encode(l)?));
        }
        let detected = match (out.thermal, out.depth) {
            (Some(t), _) => {
                inputs.push((Topic::Thermal, firefield_proto::encode(&t)?));
                self.perception.on_thermal(t)
            }
            (None, Some(d)) => {
                inputs.push((Topic::Depth, firefield_proto::encode(&d)?));
                self.perception.on_depth(d)
            }
            (None, None) => Ok(None),
        };
        match detected {
            Ok(Some(detected)) => {
                self.stats.frames_registered += 1;
                let hot = &detected.hot_clusters;
                inputs.push((Topic::HotClusters, firefield_proto::encode(hot)?));
                let thermal_cloud = self.perception.thermal_cloud(&detected);
                self.perception.recycle(detected);
                match thermal_cloud {
                    Ok(cloud) => {
                        inputs.push((Topic::ThermalCloud, firefield_proto::encode(&cloud)?));
                    }
                    Err(e) => tracing::warn!(error = %e, "thermal cloud dropped"),
                }
            }
            Ok(None) => {}
            Err(e) => {
                self.drop_for("perception_refused");
                tracing::warn!(topic = %m.topic, error = %e, "frame dropped by perception");
            }
        }
        let outputs = self.feed(&inputs, m.log_time_ns);
        Ok((inputs, outputs))
    }

    /// A goal for the planner at `now_ns` (from the bag's `/goal_pose`, or `--goal`).
    pub fn goal(
        &mut self,
        goal_m: Point2<f64>,
        now_ns: u64,
    ) -> Result<(Vec<KeyedPayload>, Vec<KeyedPayload>), firefield_proto::ProtoError> {
        self.goal_seq += 1;
        let goal = Goal {
            stamp_ns: now_ns,
            frame_id: MAP_FRAME.to_owned(),
            robot_id: self.robot.to_string(),
            goal_id: format!("bag-{}", self.goal_seq),
            x_m: goal_m.x,
            y_m: goal_m.y,
        };
        self.stats.goals += 1;
        let inputs = vec![(Topic::Goal, firefield_proto::encode(&goal)?)];
        let outputs = self.feed(&inputs, now_ns);
        Ok((inputs, outputs))
    }

    /// The edge's outputs on `inputs` (those it takes: pose, LiDAR, hot clusters, goals).
    fn feed(&mut self, inputs: &[KeyedPayload], now_ns: u64) -> Vec<KeyedPayload> {
        let mut outputs = Vec::new();
        for (topic, payload) in inputs {
            match self.edge.on_recorded(*topic, payload, now_ns) {
                Ok(out) => outputs.extend(out),
                Err(e) => {
                    self.drop_for("edge_refused");
                    tracing::warn!(key = %topic.key(&self.robot), error = %e, "input refused");
                }
            }
        }
        outputs
    }

    /// The end of the bag: what the edge still held.
    pub fn finish(&mut self) -> Result<Vec<KeyedPayload>> {
        let outputs = self.edge.finish()?;
        for (reason, n) in self.inputs.dropped() {
            *self.stats.dropped.entry((*reason).to_owned()).or_default() += n;
        }
        Ok(outputs)
    }
}

/// Replays the bag `a.file` (a rosbag2 MCAP) through the pipeline on `bus`.
pub(super) async fn replay_bag(
    a: &ReplayArgs,
    bus: &Bus,
    robot: &RobotId,
    config: Ros2Config,
    spec: GridSpec,
    speed: Option<f64>,
) -> Result<ReplayStats> {
    let mut raw = Raw::new(bus);
    let mut writer = match &a.record {
        Some(path) => Some(McapWriter::create(path)?),
        None => None,
    };
    let mut pipeline = BagPipeline::new(robot, config, spec);
    let mut messages = firefield_record::messages(&a.file)?;
    let bar = progress_bar(messages.total_bytes(), "replaying");
    let mut stats = ReplayStats {
        file: a.file.clone(),
        robot_id: robot.to_string(),
        record: a.record.clone(),
        ..ReplayStats::default()
    };
    let started = tokio::time::Instant::now();
    let mut first_ns: Option<u64> = None;
    let mut last_ns = 0;
    let mut last_flush = std::time::Instant::now();
    while let Some(m) = messages.next() {
        bar.set_position(messages.bytes_read());
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                stats.stopped_at = Some(e.to_string());
                break;
            }
        };
        if m.message_encoding != "cdr" || !pipeline.takes(&m.topic) {
            stats.skipped += 1;
            continue;
        }
        let t0 = *first_ns.get_or_insert(m.log_time_ns);
        last_ns = last_ns.max(m.log_time_ns);
        let offset_ns = m.log_time_ns.saturating_sub(t0);
        stats.duration_s = offset_ns as f64 * 1e-9;
        if let Some(speed) = speed {
            let due = started + Duration::from_secs_f64(offset_ns as f64 * 1e-9 / speed);
            tokio::time::sleep_until(due).await;
        }
        let mut batches = Vec::new();
        if stats.published == 0 {
            if let Some(goal_m) = a.goal {
                batches.push(pipeline.goal(goal_m, m.log_time_ns)?);
            }
        }
        batches.push(
            pipeline
                .on_message(&m)
                .with_context(|| format!("encoding what {} gave", m.topic))?,
        );
        for (inputs, outputs) in batches {
            for (topic, payload) in inputs.into_iter().chain(outputs.iter().cloned()) {
                let key = topic.key(robot);
                if let Some(writer) = &mut writer {
                    writer.write(&key, &payload, m.log_time_ns)?;
                }
                raw.put(&key, payload).await?;
            }
            stats.edge_published += outputs.len() as u64;
        }
        stats.published = pipeline.stats.inputs.values().sum();
        if let Some(writer) = &mut writer {
            if last_flush.elapsed() >= Duration::from_secs(1) {
                writer.flush()?;
                last_flush = std::time::Instant::now();
            }
        }
    }
    for (topic, payload) in pipeline.finish()? {
        let key = topic.key(robot);
        if let Some(writer) = &mut writer {
            writer.write(&key, &payload, last_ns)?;
        }
        raw.put(&key, payload).await?;
        stats.edge_published += 1;
    }
    bar.set_position(messages.bytes_read());
    bar.finish_and_clear();
    if let Some(writer) = writer {
        stats.recorded_messages = Some(writer.finish()?.messages);
    }
    stats.ros2 = Some(std::mem::take(&mut pipeline.stats));
    Ok(stats)
}
