//! `firefield record --ros2`: the ROS 2 face's outputs (`/firefield/occupancy`,
//! `/firefield/heat_flux`, `/firefield/fires`, `/firefield/plan`, by the names of the
//! `--ros2-config`) taken as a ROS 2 node would take them and written as a rosbag2 MCAP
//! ([`crate::ros2bag::BagWriter`]) by a [`BagRecorder`].
//!
//! The subscriptions are TRANSIENT_LOCAL, as the face publishes them: a recorder started after
//! the edge still gets the current maps, fires and plan first. Each message is written with its
//! receive time as log time and the publisher's source timestamp (rmw_zenoh's attachment) as
//! publish time; without an attachment both are the receive time. A chunk is finished at least
//! every second, so a recorder killed mid-mission leaves a bag readable up to its last second.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use firefield_bus::Bus;
use firefield_bus::ros2::{Received, RosNode, RosSubscriber};
use firefield_ros2::config::Ros2Config;
use firefield_ros2::msg::RosMessage;
use firefield_ros2::msg::nav_msgs::{OccupancyGrid, Path as RosPath};
use firefield_ros2::msg::visualization_msgs::MarkerArray;
use firefield_ros2::rmw::Qos;

use crate::RecordError;
use crate::error::one_line;
use crate::ros2bag::{BagStats, BagTopic, BagWriter};

/// What to record, and as which node.
#[derive(Debug, Clone)]
pub struct BagRecordOptions {
    /// The ROS domain.
    pub domain: u32,
    /// Topic names and namespace.
    pub config: Ros2Config,
    /// The recorder's node name (`ros2 node list` shows it).
    pub node_name: String,
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// One recorded topic: its subscription and its topic in the bag.
struct Recorded<M> {
    name: String,
    subscriber: RosSubscriber<M>,
    topic: BagTopic,
}

/// A TRANSIENT_LOCAL subscription to `name` (the face's profile, [`Qos::map`]) and its topic.
async fn declare<M: RosMessage>(
    node: &RosNode,
    writer: &mut BagWriter,
    name: &str,
) -> Result<Recorded<M>, RecordError> {
    let qos = Qos::map();
    let subscriber =
        node.subscriber::<M>(name, qos, 64)
            .await
            .map_err(|e| RecordError::Subscribe {
                key: name.to_owned(),
                reason: one_line(e),
            })?;
    let topic = writer.topic::<M>(name, &qos)?;
    Ok(Recorded {
        name: name.to_owned(),
        subscriber,
        topic,
    })
}

/// Writes `received` on `recorded`'s topic; returns the topic's name.
fn write<M: RosMessage>(
    writer: &mut BagWriter,
    recorded: &Recorded<M>,
    received: &Received<M>,
) -> Result<String, RecordError> {
    let log_time = now_ns();
    let publish_time = received
        .attachment
        .as_ref()
        .and_then(|a| u64::try_from(a.source_timestamp_ns).ok())
        .unwrap_or(log_time);
    writer.write(recorded.topic, &received.msg, log_time, publish_time)?;
    Ok(recorded.name.clone())
}

/// The per-topic counts so far, shared with the recording task.
type Counts = Arc<Mutex<BTreeMap<String, u64>>>;

/// A running `record --ros2` (see the module documentation): started with
/// [`BagRecorder::start`], finished with [`BagRecorder::stop`].
pub struct BagRecorder {
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<Result<BagStats, RecordError>>,
    counts: Counts,
    path: PathBuf,
}

impl std::fmt::Debug for BagRecorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BagRecorder")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl BagRecorder {
    /// Declares the node and its subscriptions on `bus` and starts writing `path`.
    pub async fn start(
        bus: &Bus,
        path: impl Into<PathBuf>,
        options: BagRecordOptions,
    ) -> Result<Self, RecordError> {
        let path = path.into();
        let mut writer = BagWriter::create(&path)?;
        let node = bus
            .ros2_node(
                options.domain,
                &options.config.namespace,
                &options.node_name,
            )
            .await
            .map_err(|e| RecordError::Subscribe {
                key: format!("ROS 2 node {}", options.node_name),
                reason: one_line(e),
            })?;
        let config = &options.config;
        let topics = &config.topics;
        let name = |t: &str| config.resolve(t);
        let outputs = Outputs {
            occupancy: declare(&node, &mut writer, &name(&topics.occupancy)).await?,
            heat_flux: declare(&node, &mut writer, &name(&topics.heat_flux)).await?,
            fires: declare(&node, &mut writer, &name(&topics.fires)).await?,
            plan: declare(&node, &mut writer, &name(&topics.plan)).await?,
        };
        tracing::info!(file = %path.display(), domain = options.domain, "recording the ROS 2 outputs");
        let counts = Counts::default();
        let (stop, stopped) = tokio::sync::oneshot::channel();
        let task = tokio::spawn(run(node, writer, outputs, counts.clone(), stopped));
        Ok(Self {
            stop: Some(stop),
            task,
            counts,
            path,
        })
    }

    /// Messages written so far, per topic.
    #[must_use]
    pub fn counts(&self) -> BTreeMap<String, u64> {
        self.counts.lock().map(|c| c.clone()).unwrap_or_default()
    }

    /// Stops recording and finishes the bag.
    pub async fn stop(mut self) -> Result<BagStats, RecordError> {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        match (&mut self.task).await {
            Ok(result) => result,
            Err(_) => Err(RecordError::Aborted {
                path: self.path.clone(),
            }),
        }
    }
}

struct Outputs {
    occupancy: Recorded<OccupancyGrid>,
    heat_flux: Recorded<OccupancyGrid>,
    fires: Recorded<MarkerArray>,
    plan: Recorded<RosPath>,
}

async fn run(
    node: RosNode,
    mut writer: BagWriter,
    mut o: Outputs,
    counts: Counts,
    mut stopped: tokio::sync::oneshot::Receiver<()>,
) -> Result<BagStats, RecordError> {
    let mut flush = tokio::time::interval(Duration::from_secs(1));
    flush.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        let written = tokio::select! {
            _ = &mut stopped => break,
            _ = flush.tick() => {
                writer.flush()?;
                None
            }
            Some(m) = o.occupancy.subscriber.recv() => Some(write(&mut writer, &o.occupancy, &m)?),
            Some(m) = o.heat_flux.subscriber.recv() => Some(write(&mut writer, &o.heat_flux, &m)?),
            Some(m) = o.fires.subscriber.recv() => Some(write(&mut writer, &o.fires, &m)?),
            Some(m) = o.plan.subscriber.recv() => Some(write(&mut writer, &o.plan, &m)?),
            else => break,
        };
        if let (Some(topic), Ok(mut counts)) = (written, counts.lock()) {
            *counts.entry(topic).or_default() += 1;
        }
    }
    drop(node);
    let stats = writer.finish()?;
    tracing::info!(file = %stats.path.display(), messages = stats.messages, "bag finished");
    Ok(stats)
}
