//! The robot-side services: perception, and the simulated Spot standing in for the robot.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use firefield_bus::{Bus, Clock, SimClock};
use firefield_nodes::perception::{Perception, PerceptionParams};
use firefield_proto::keys::{Service, topic};
use firefield_proto::msg::{PlanState, Status, Stop};
use firefield_sim::{Scenario, Sim};

use crate::{ServiceError, Shutdown};

/// The perception service: thermal and depth frames in; hot clusters and the thermal cloud out.
pub async fn run_perception(
    bus: Bus,
    params: PerceptionParams,
    mut shutdown: Shutdown,
) -> Result<(), ServiceError> {
    let _alive = bus.alive(Service::Perception).await?;
    let mut thermal = bus.subscribe(topic::THERMAL, 2).await?;
    let mut depth = bus.subscribe(topic::DEPTH, 2).await?;
    let hot = bus.publisher(topic::HOT_CLUSTERS, true).await?;
    let cloud = bus.publisher(topic::THERMAL_CLOUD, true).await?;
    let mut node = Perception::new(bus.robot_id().clone(), params);
    tracing::info!(robot = %bus.robot_id(), "perception service up");
    loop {
        let result = tokio::select! {
            () = shutdown.wait() => break,
            Some(t) = thermal.recv() => node.on_thermal(t),
            Some(d) = depth.recv() => node.on_depth(d),
        };
        match result {
            Ok(Some(detected)) => {
                // The clusters first: the field waits for them, nobody waits for the cloud.
                hot.put(&detected.hot_clusters).await?;
                let thermal_cloud = node.thermal_cloud(&detected);
                // Its vectors serve the next frame.
                node.recycle(detected);
                match thermal_cloud {
                    Ok(points) => cloud.put(&points).await?,
                    Err(e) => tracing::warn!(error = %e, "thermal cloud dropped"),
                }
            }
            Ok(None) => {}
            Err(e) => tracing::warn!(error = %e, "frame dropped"),
        }
    }
    tracing::info!("perception service stopped");
    Ok(())
}

/// How the simulated robot keeps time.
#[derive(Debug, Clone)]
pub enum Pace {
    /// On the wall clock (separate processes): one tick per tick of real time.
    RealTime,
    /// On a shared simulated clock that this loop advances, `factor` times faster than real
    /// time (the demo and in-process tests).
    Accelerated { clock: SimClock, factor: f64 },
}

/// One sample of the executed trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectorySample {
    /// Clock time of the sample, ns since the Unix epoch.
    pub now_ns: u64,
    /// Time since the simulation started, s.
    pub t_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    /// The simulator's true heat flux at the robot.
    pub true_heat_flux_w_m2: f64,
}

/// The simulated Spot's settings.
#[derive(Debug, Clone)]
pub struct SimOptions {
    pub pace: Pace,
    /// Simulation step.
    pub tick: Duration,
    pub camera_period: Duration,
    pub lidar_period: Duration,
    /// Where to record the executed trajectory, if anywhere.
    pub trajectory: Option<Arc<Mutex<Vec<TrajectorySample>>>>,
    /// The watchdog (`stale_plan_s`): while following, the robot stops and reports `link_lost`
    /// when no path has arrived for this long, measured on its own monotonic clock from the
    /// arrival of the last one (no clock agreement with the edge needed), or at once when the
    /// planner's liveliness token goes away. It walks again on the next path that arrives.
    pub stale_plan: Duration,
    /// Publish the sensors and TF as a Spot's ROS 2 driver does (docs/ros2.md) instead of on
    /// firefield's keys; the robot side of the ROS 2 face takes them from there.
    pub ros2: Option<crate::Ros2Options>,
    /// With [`Pace::Accelerated`]: whether this simulator advances the shared clock each tick
    /// (default true). Of a fleet's simulators sharing one clock, one drives it; the others
    /// step to wherever it is at their own ticks.
    pub drives_clock: bool,
}

impl SimOptions {
    /// Pose at 20 Hz, thermal and depth at 5 Hz, LiDAR at 2 Hz.
    #[must_use]
    pub fn new(pace: Pace) -> Self {
        Self {
            pace,
            tick: Duration::from_millis(50),
            camera_period: Duration::from_millis(200),
            lidar_period: Duration::from_millis(500),
            trajectory: None,
            stale_plan: Duration::from_secs(1),
            ros2: None,
            drives_clock: true,
        }
    }
}

fn ns(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

/// The simulated Spot: follows `plan/path` (holds on a stop or a failed plan), publishes pose,
/// thermal, depth and LiDAR.
pub async fn run_sim(
    bus: Bus,
    clock: Arc<dyn Clock>,
    scenario: Scenario,
    options: SimOptions,
    mut shutdown: Shutdown,
) -> Result<(), ServiceError> {
    let mut sim =
        Sim::new(&scenario, clock.now_ns()).map_err(|e| ServiceError::Setup(e.to_string()))?;
    let _alive = bus.alive(Service::Sim).await?;
    let mut paths = bus.subscribe(topic::PATH, 2).await?;
    let mut statuses = bus.subscribe(topic::STATUS, 8).await?;
    let mut stops = bus.subscribe(topic::STOP, 8).await?;
    let planner_alive = liveliness(&bus, Service::Planner).await?;
    let report = Reports::declare(&bus).await?;
    let mut watchdog = Watchdog::new(options.stale_plan);
    let mut sensors = SensorsOut::declare(&bus, options.ros2.as_ref()).await?;

    let (tick, camera, scan) = (
        ns(options.tick),
        ns(options.camera_period),
        ns(options.lidar_period),
    );
    let mut next_camera = clock.now_ns();
    let mut next_scan = clock.now_ns();
    let real_tick = match &options.pace {
        Pace::RealTime => options.tick,
        Pace::Accelerated { factor, .. } => options.tick.div_f64(factor.max(1e-3)),
    };
    let mut interval = tokio::time::interval(real_tick);
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tracing::info!(robot = %bus.robot_id(), scenario = %scenario.name, "simulated Spot up");
    loop {
        tokio::select! {
            () = shutdown.wait() => break,
            Some(p) = paths.recv() => {
                let verdict = watchdog.on_path(&p.goal_id);
                if verdict != OnPath::Ignore {
                    sim.follow(&p);
                }
                if verdict == OnPath::Resume {
                    let message = "a fresh plan arrived: following it again".to_owned();
                    tracing::info!(goal = %p.goal_id, "{message}");
                    report.put(&robot_status(&bus, clock.now_ns(), &p.goal_id, PlanState::Following, message)).await?;
                }
                continue;
            }
            Some(s) = statuses.recv() => {
                if watchdog.on_status(&s) {
                    sim.hold();
                }
                continue;
            }
            Some(s) = stops.recv() => { if watchdog.on_stop(&s) { sim.hold(); } continue; }
            Ok(sample) = planner_alive.recv_async() => {
                watchdog.on_planner_alive(sample.kind() == zenoh::sample::SampleKind::Put);
                continue;
            }
            _ = interval.tick() => {}
        }
        if let Some((goal_id, message)) = watchdog.check() {
            sim.hold();
            tracing::warn!(goal = %goal_id, "{message}");
            report
                .put(&robot_status(
                    &bus,
                    clock.now_ns(),
                    &goal_id,
                    PlanState::LinkLost,
                    message,
                ))
                .await?;
        }
        if let (Pace::Accelerated { clock, .. }, true) = (&options.pace, options.drives_clock) {
            clock.advance_ns(tick);
        }
        let now = clock.now_ns();
        sim.step(now);
        sensors.pose(&sim, now).await?;
        if let Some(trajectory) = &options.trajectory {
            let p = sim.xy();
            if let Ok(mut t) = trajectory.lock() {
                t.push(TrajectorySample {
                    now_ns: now,
                    t_s: sim.elapsed_s(now),
                    x_m: p.x,
                    y_m: p.y,
                    true_heat_flux_w_m2: sim.true_heat_flux_w_m2(p.x, p.y, now),
                });
            }
        }
        if now >= next_camera && scenario.thermal_camera {
            next_camera = now + camera;
            sensors.cameras(&sim, now).await?;
        }
        if now >= next_scan {
            next_scan = now + scan;
            sensors.lidar(&sim, now).await?;
        }
    }
    tracing::info!("simulated Spot stopped");
    Ok(())
}

/// Where the simulated Spot's sensors go: firefield's keys, or ROS 2 topics as a driver's.
enum SensorsOut {
    Firefield {
        pose: firefield_bus::Publisher<firefield_proto::msg::Pose>,
        thermal: firefield_bus::Publisher<firefield_proto::msg::ThermalImage>,
        depth: firefield_bus::Publisher<firefield_proto::msg::DepthImage>,
        lidar: firefield_bus::Publisher<firefield_proto::msg::PointCloud>,
    },
    Ros2(Box<crate::ros2_robot::RosDriver>),
}

impl SensorsOut {
    async fn declare(bus: &Bus, ros2: Option<&crate::Ros2Options>) -> Result<Self, ServiceError> {
        Ok(match ros2 {
            Some(ros2) => Self::Ros2(Box::new(
                crate::ros2_robot::RosDriver::declare(bus, ros2).await?,
            )),
            None => Self::Firefield {
                pose: bus.publisher(topic::POSE, true).await?,
                thermal: bus.publisher(topic::THERMAL, false).await?,
                depth: bus.publisher(topic::DEPTH, false).await?,
                lidar: bus.publisher(topic::LIDAR, false).await?,
            },
        })
    }

    async fn pose(&mut self, sim: &Sim, now: u64) -> Result<(), ServiceError> {
        match self {
            Self::Firefield { pose, .. } => pose.put(&sim.pose(now)).await?,
            Self::Ros2(driver) => driver.pose(sim, now).await?,
        }
        Ok(())
    }

    async fn cameras(&mut self, sim: &Sim, now: u64) -> Result<(), ServiceError> {
        match self {
            Self::Firefield { thermal, depth, .. } => {
                thermal.put(&sim.thermal(now)).await?;
                depth.put(&sim.depth(now)).await?;
            }
            Self::Ros2(driver) => driver.cameras(sim, now).await?,
        }
        Ok(())
    }

    async fn lidar(&mut self, sim: &Sim, now: u64) -> Result<(), ServiceError> {
        match self {
            Self::Firefield { lidar, .. } => lidar.put(&sim.lidar(now)).await?,
            Self::Ros2(driver) => driver.lidar(sim, now).await?,
        }
        Ok(())
    }
}

/// The liveliness of `service` (its token's appearance and disappearance), current one first.
async fn liveliness(
    bus: &Bus,
    service: Service,
) -> Result<
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    ServiceError,
> {
    let key = firefield_proto::keys::alive(bus.robot_id(), service);
    bus.session()
        .liveliness()
        .declare_subscriber(key.clone())
        .history(true)
        .await
        .map_err(|e| ServiceError::Setup(format!("liveliness of {key}: {e}")))
}

/// Where the robot's own status reports go.
struct Reports {
    plan: firefield_bus::Publisher<Status>,
    state: firefield_bus::Publisher<Status>,
}

impl Reports {
    /// On plan/status, where operators follow the goal, and on state/status, which the edge's
    /// access control lets a robot publish (plan/status is the planner's there), kept for late
    /// joiners.
    async fn declare(bus: &Bus) -> Result<Self, ServiceError> {
        Ok(Self {
            plan: bus.publisher(topic::STATUS, false).await?,
            state: bus.publisher(topic::ROBOT_STATUS, true).await?,
        })
    }

    async fn put(&self, status: &Status) -> Result<(), ServiceError> {
        self.state.put(status).await?;
        self.plan.put(status).await?;
        Ok(())
    }
}

fn robot_status(
    bus: &Bus,
    now_ns: u64,
    goal_id: &str,
    state: PlanState,
    message: String,
) -> Status {
    let h = firefield_proto::msg::Header::map(now_ns, bus.robot_id());
    Status {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        goal_id: goal_id.to_owned(),
        state,
        message,
    }
}

/// What the robot does with a path that arrives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum OnPath {
    /// It belongs to a goal the operator stopped: still in flight when the stop came.
    Ignore,
    Follow,
    /// Follow it: it ends a link loss.
    Resume,
}

/// The robot's side of link safety: which goal it follows, when its last path came, and which
/// goal an operator stopped (whose late paths must not move the robot again).
#[derive(Debug)]
struct Watchdog {
    stale_plan: Duration,
    /// The goal being followed and when its last path arrived.
    following: Option<(String, tokio::time::Instant)>,
    /// Stopped or cancelled: its paths still in flight are ignored.
    halted: Option<String>,
    /// The goal whose link was lost (the robot holds until a path comes).
    lost: Option<String>,
    planner_gone: bool,
}

impl Watchdog {
    fn new(stale_plan: Duration) -> Self {
        Self {
            stale_plan,
            following: None,
            halted: None,
            lost: None,
            planner_gone: false,
        }
    }

    /// A path arrived: what to do with it.
    fn on_path(&mut self, goal_id: &str) -> OnPath {
        if self.halted.as_deref() == Some(goal_id) {
            return OnPath::Ignore;
        }
        self.halted = None;
        self.planner_gone = false;
        self.following = Some((goal_id.to_owned(), tokio::time::Instant::now()));
        if self.lost.take().is_some() {
            OnPath::Resume
        } else {
            OnPath::Follow
        }
    }

    /// A status: whether the robot must hold.
    fn on_status(&mut self, s: &Status) -> bool {
        match s.state {
            PlanState::Cancelled | PlanState::Stopped => {
                self.halted = Some(s.goal_id.clone());
                self.following = None;
                true
            }
            PlanState::NoPath
            | PlanState::GoalInHazard
            | PlanState::LinkLost
            | PlanState::Reached => {
                self.following = None;
                true
            }
            PlanState::Planning | PlanState::Following | PlanState::StartInHazard => false,
        }
    }

    /// A stop holds at once; a cancel holds when it names the goal being followed.
    /// The goal is the one followed or, while the link is lost, the one whose link was lost: a
    /// stop or cancel then still halts it, and its paths that come when the link is back are
    /// ignored instead of resuming the robot.
    fn on_stop(&mut self, s: &Stop) -> bool {
        let current = self
            .following
            .as_ref()
            .map(|(g, _)| g.clone())
            .or_else(|| self.lost.clone());
        if s.is_stop() || current.as_deref() == Some(s.goal_id.as_str()) {
            self.halted = if s.is_stop() {
                current
            } else {
                Some(s.goal_id.clone())
            };
            self.following = None;
            self.lost = None;
            return true;
        }
        false
    }

    fn on_planner_alive(&mut self, alive: bool) {
        self.planner_gone = !alive;
    }

    /// The link is lost now: the goal and why (once per loss).
    fn check(&mut self) -> Option<(String, String)> {
        let (goal, at) = self.following.as_ref()?;
        let age = at.elapsed();
        let message = if self.planner_gone {
            "the planner's liveliness token is gone: holding position".to_owned()
        } else if age > self.stale_plan {
            format!(
                "no fresh plan for {:.1} s (limit {:.1} s): holding position",
                age.as_secs_f64(),
                self.stale_plan.as_secs_f64()
            )
        } else {
            return None;
        };
        let goal = goal.clone();
        self.following = None;
        self.lost = Some(goal.clone());
        Some((goal, message))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stop(goal_id: &str) -> Stop {
        Stop {
            stamp_ns: 1,
            frame_id: "map".to_owned(),
            robot_id: "spot1".to_owned(),
            reason: String::new(),
            goal_id: goal_id.to_owned(),
        }
    }

    /// Waits past a 1 ms `stale_plan` (a sleep that only lets time pass; nothing is asserted
    /// about how long it took).
    fn past_stale_plan() {
        std::thread::sleep(Duration::from_millis(5));
    }

    #[test]
    fn a_stop_while_the_link_is_lost_is_not_undone_by_the_goal_s_next_path() {
        for (what, msg) in [("stop", stop("")), ("cancel", stop("g1"))] {
            let mut dog = Watchdog::new(Duration::from_millis(1));
            assert_eq!(dog.on_path("g1"), OnPath::Follow);
            past_stale_plan();
            assert_eq!(dog.check().map(|(g, _)| g).as_deref(), Some("g1"), "{what}");
            // The operator stops (or cancels the goal) while the link is lost.
            assert!(dog.on_stop(&msg), "{what}");
            // The link comes back with a path for the halted goal: it must not move the robot.
            assert_eq!(dog.on_path("g1"), OnPath::Ignore, "{what}");
            // A new goal does.
            assert_eq!(dog.on_path("g2"), OnPath::Follow, "{what}");
        }
        // Without a stop the lost goal resumes when its path comes.
        let mut dog = Watchdog::new(Duration::from_millis(1));
        dog.on_path("g1");
        past_stale_plan();
        assert!(dog.check().is_some());
        assert_eq!(dog.on_path("g1"), OnPath::Resume);
    }
}
