//! The ROS 2 face of the edge (docs/ros2.md): a ROS 2 node on the bus's session that publishes
//! the edge's maps, fires and plan as ROS messages (RViz2 and Nav2 take them), and takes RViz2's
//! "2D Goal Pose" as a goal, checked as the gateway checks goals. The firefield key space works
//! unchanged beside it.

use std::sync::Arc;

use firefield_bus::ros2::{Received, RosNode, RosPublisher, RosSubscriber};
use firefield_bus::{Bus, Clock, Publisher, Subscriber};
use firefield_nodes::goal::{GoalRefused, check_goal};
use firefield_proto::keys::topic;
use firefield_proto::msg::{Fires, Goal, Grid, Header, PlanState, Status};
use firefield_ros2::config::Ros2Config;
use firefield_ros2::convert;
use firefield_ros2::msg::RosMessage;
use firefield_ros2::msg::geometry_msgs::PoseStamped;
use firefield_ros2::msg::nav_msgs::{OccupancyGrid, Path};
use firefield_ros2::msg::visualization_msgs::MarkerArray;
use firefield_ros2::rmw::Qos;

use crate::{ServiceError, Shutdown};

/// What the ROS 2 face needs: its settings and domain, the node's name and which parts of
/// the edge it speaks for.
#[derive(Debug, Clone)]
pub struct Ros2Options {
    /// `--ros2-config` (or the defaults).
    pub config: Ros2Config,
    /// The domain in force (`--ros2-domain`, the file, `ROS_DOMAIN_ID`, 0).
    pub domain: u32,
    /// The ROS node name.
    pub node_name: String,
    /// The field's outputs: `/firefield/occupancy`, `/firefield/heat_flux`,
    /// `/firefield/fires`.
    pub maps: bool,
    /// The planner's side: `/firefield/plan` out, `/goal_pose` in.
    pub plan: bool,
}

impl Ros2Options {
    /// The whole edge (node `firefield_edge`) in `domain`, with the default settings.
    #[must_use]
    pub fn new(domain: u32) -> Self {
        Self {
            config: Ros2Config::default(),
            domain,
            node_name: "firefield_edge".into(),
            maps: true,
            plan: true,
        }
    }
}

/// What the face counts (for its log line and tests).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Ros2Counts {
    pub occupancy: u64,
    pub heat_flux: u64,
    pub fires: u64,
    pub paths: u64,
    pub goals_sent: u64,
    pub goals_refused: u64,
    /// Edge messages that could not be converted (e.g. a stamp past 2038).
    pub unconvertible: u64,
}

/// The field's side: its outputs as ROS messages.
struct MapsOut {
    occupancy: RosPublisher<OccupancyGrid>,
    heat_flux: RosPublisher<OccupancyGrid>,
    fires: RosPublisher<MarkerArray>,
}

/// The planner's side: the plan out; goals and refusals onto the bus.
struct PlanOut {
    plan: RosPublisher<Path>,
    goals: Publisher<Goal>,
    statuses: Publisher<Status>,
}

impl MapsOut {
    async fn declare(node: &RosNode, config: &Ros2Config) -> Result<Self, ServiceError> {
        let topics = &config.topics;
        // The maps and the fires are state: a late RViz2 shows them at once.
        Ok(Self {
            occupancy: node
                .publisher(&config.resolve(&topics.occupancy), Qos::map())
                .await?,
            heat_flux: node
                .publisher(&config.resolve(&topics.heat_flux), Qos::map())
                .await?,
            fires: node
                .publisher(&config.resolve(&topics.fires), Qos::map())
                .await?,
        })
    }
}

impl PlanOut {
    async fn declare(bus: &Bus, node: &RosNode, config: &Ros2Config) -> Result<Self, ServiceError> {
        Ok(Self {
            plan: node
                .publisher(&config.resolve(&config.topics.plan), Qos::map())
                .await?,
            goals: bus.publisher(topic::GOAL, false).await?,
            statuses: bus.publisher(topic::STATUS, false).await?,
        })
    }
}

/// The next message of an optional subscriber (pending forever without one).
async fn next<T: firefield_proto::Message>(s: Option<&mut Subscriber<T>>) -> Option<T> {
    match s {
        Some(s) => s.recv().await,
        None => std::future::pending().await,
    }
}

async fn next_ros<M: RosMessage>(s: Option<&mut RosSubscriber<M>>) -> Option<Received<M>> {
    match s {
        Some(s) => s.recv().await,
        None => std::future::pending().await,
    }
}

/// Runs the edge's ROS 2 face until `shutdown`: `field/occupancy`, `field/heat_flux`,
/// `field/fires` and `plan/path` out as ROS messages, `/goal_pose` in as `plan/goal` (the parts
/// [`Ros2Options`] selects).
pub async fn run_ros2_edge(
    bus: Bus,
    clock: Arc<dyn Clock>,
    options: Ros2Options,
    mut shutdown: Shutdown,
) -> Result<(), ServiceError> {
    let config = &options.config;
    let node = bus
        .ros2_node(options.domain, &config.namespace, &options.node_name)
        .await?;
    // The maps and fires come in for either side: the goal check needs them.
    let (mut occupancy, mut heat_flux, mut fires) = (
        bus.subscribe_grid(topic::OCCUPANCY, 1).await?,
        bus.subscribe_grid(topic::HEAT_FLUX, 1).await?,
        bus.subscribe(topic::FIRES, 4).await?,
    );
    let mut paths = None;
    let mut goal_poses = None;
    let mut face = Face {
        maps: None,
        plan: None,
        map_frame: config.map_frame.clone(),
        clock,
        robot: bus.robot_id().clone(),
        grid: None,
        heat: None,
        fires: None,
        counts: Ros2Counts::default(),
    };
    if options.maps {
        face.maps = Some(MapsOut::declare(&node, config).await?);
    }
    if options.plan {
        face.plan = Some(PlanOut::declare(&bus, &node, config).await?);
        paths = Some(bus.subscribe(topic::PATH, 4).await?);
        let topic = config.resolve(&config.topics.goal_pose);
        goal_poses = Some(
            node.subscriber::<PoseStamped>(&topic, Qos::default_profile(), 8)
                .await?,
        );
    }
    tracing::info!(domain = options.domain, node = %node.token(), "ROS 2 face up");
    loop {
        tokio::select! {
            () = shutdown.wait() => break,
            Some(grid) = occupancy.recv() => face.on_occupancy(grid).await?,
            Some(grid) = heat_flux.recv() => face.on_heat_flux(grid).await?,
            Some(f) = fires.recv() => face.on_fires(f).await?,
            Some(p) = next(paths.as_mut()) => face.on_path(&p).await?,
            Some(g) = next_ros(goal_poses.as_mut()) => face.on_goal_pose(&g).await?,
        }
    }
    tracing::info!(counts = ?face.counts, "ROS 2 face stopped");
    Ok(())
}

/// The face's state: the publishers of its parts and the last maps, for the goal check.
struct Face {
    maps: Option<MapsOut>,
    plan: Option<PlanOut>,
    map_frame: String,
    clock: Arc<dyn Clock>,
    robot: firefield_proto::RobotId,
    grid: Option<Grid>,
    heat: Option<Grid>,
    fires: Option<Fires>,
    counts: Ros2Counts,
}

impl Face {
    async fn on_occupancy(&mut self, grid: Grid) -> Result<(), ServiceError> {
        if let Some(maps) = &self.maps {
            match convert::occupancy_grid(&grid, &self.map_frame) {
                Ok(msg) => {
                    maps.occupancy.put(&msg).await?;
                    self.counts.occupancy += 1;
                }
                Err(e) => self.unconvertible("field/occupancy", &e),
            }
        }
        self.grid = Some(grid);
        Ok(())
    }

    async fn on_heat_flux(&mut self, grid: Grid) -> Result<(), ServiceError> {
        if let Some(maps) = &self.maps {
            let (_, q_danger) = danger(self.fires.as_ref());
            match convert::heat_flux_grid(&grid, q_danger, &self.map_frame) {
                Ok(msg) => {
                    maps.heat_flux.put(&msg).await?;
                    self.counts.heat_flux += 1;
                }
                Err(e) => self.unconvertible("field/heat_flux", &e),
            }
        }
        self.heat = Some(grid);
        Ok(())
    }

    async fn on_fires(&mut self, fires: Fires) -> Result<(), ServiceError> {
        if let Some(maps) = &self.maps {
            match convert::fire_markers(&fires, &self.map_frame) {
                Ok(msg) => {
                    maps.fires.put(&msg).await?;
                    self.counts.fires += 1;
                }
                Err(e) => self.unconvertible("field/fires", &e),
            }
        }
        self.fires = Some(fires);
        Ok(())
    }

    async fn on_path(&mut self, path: &firefield_proto::msg::Path) -> Result<(), ServiceError> {
        let Some(plan) = &self.plan else {
            return Ok(());
        };
        match convert::path(path, &self.map_frame) {
            Ok(msg) => {
                plan.plan.put(&msg).await?;
                self.counts.paths += 1;
            }
            Err(e) => self.unconvertible("plan/path", &e),
        }
        Ok(())
    }

    /// RViz2's "2D Goal Pose": checked as the gateway checks goals, then sent as `plan/goal`;
    /// refused, it is said so in the log and in `plan/status`.
    async fn on_goal_pose(&mut self, received: &Received<PoseStamped>) -> Result<(), ServiceError> {
        let Some(plan) = &self.plan else {
            return Ok(());
        };
        let n = self.counts.goals_sent + self.counts.goals_refused + 1;
        let goal_id = format!("ros2-{n}");
        let (caution, q_danger) = danger(self.fires.as_ref());
        let checked = convert::goal_position(&received.msg, &self.map_frame)
            .map_err(|e| Refusal::Frame(e.to_string()))
            .and_then(|p| {
                check_goal(
                    self.grid.as_ref(),
                    self.heat.as_ref(),
                    caution,
                    q_danger,
                    p.x,
                    p.y,
                )
                .map(|()| p)
                .map_err(Refusal::Map)
            });
        let header = Header::map(self.clock.now_ns(), &self.robot);
        match checked {
            Ok(goal_m) => {
                let goal = Goal {
                    stamp_ns: header.stamp_ns,
                    frame_id: header.frame_id,
                    robot_id: header.robot_id,
                    goal_id: goal_id.clone(),
                    x_m: goal_m.x,
                    y_m: goal_m.y,
                };
                plan.goals.put(&goal).await?;
                self.counts.goals_sent += 1;
                tracing::info!(goal = %goal_id, x_m = goal.x_m, y_m = goal.y_m, "goal from {}", received.key);
            }
            Err(refusal) => {
                self.counts.goals_refused += 1;
                let message = format!("refused {}: {refusal}", received.key);
                tracing::warn!(goal = %goal_id, "{message}");
                let state = match refusal {
                    Refusal::Map(GoalRefused::InHazard { .. } | GoalRefused::InObstacle { .. }) => {
                        PlanState::GoalInHazard
                    }
                    _ => PlanState::NoPath,
                };
                let status = Status {
                    stamp_ns: header.stamp_ns,
                    frame_id: header.frame_id,
                    robot_id: header.robot_id,
                    goal_id,
                    state,
                    message,
                };
                plan.statuses.put(&status).await?;
            }
        }
        Ok(())
    }

    fn unconvertible(&mut self, key: &str, e: &convert::ConvertError) {
        self.counts.unconvertible += 1;
        tracing::warn!(key, "not published on ROS 2: {e}");
    }
}

/// Why a `/goal_pose` was not sent on.
enum Refusal {
    Frame(String),
    Map(GoalRefused),
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Frame(why) => f.write_str(why),
            Self::Map(refused) => refused.fmt(f),
        }
    }
}

/// The caution and `q_danger` in force: the field's, else the defaults (caution 1).
fn danger(fires: Option<&Fires>) -> (f64, f64) {
    fires.map_or((1.0, firefield_core::fire::q_danger_w_m2(1.0)), |f| {
        (f.caution, f.q_danger_w_m2)
    })
}
