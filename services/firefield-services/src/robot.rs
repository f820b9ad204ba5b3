//! The robot-side services: perception, and the simulated Spot standing in for the robot.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use firefield_bus::{Bus, Clock, SimClock};
use firefield_nodes::perception::{Perception, PerceptionParams};
use firefield_proto::keys::{Service, Topic};
use firefield_proto::msg::{
    DepthImage, HotClusters, Path, PlanState, PointCloud, Pose, Status, Stop, ThermalImage,
};
use firefield_sim::{Scenario, Sim};

use crate::{ServiceError, Shutdown};

/// The perception service: thermal and depth frames in; hot clusters and the thermal cloud out.
pub async fn run_perception(
    bus: Bus,
    params: PerceptionParams,
    mut shutdown: Shutdown,
) -> Result<(), ServiceError> {
    let _alive = bus.alive(Service::Perception).await?;
    let mut thermal = bus.subscribe::<ThermalImage>(Topic::Thermal, 2).await?;
    let mut depth = bus.subscribe::<DepthImage>(Topic::Depth, 2).await?;
    let hot = bus
        .publisher::<HotClusters>(Topic::HotClusters, true)
        .await?;
    let cloud = bus
        .publisher::<PointCloud>(Topic::ThermalCloud, true)
        .await?;
    let mut node = Perception::new(bus.robot_id().clone(), params);
    tracing::info!(robot = %bus.robot_id(), "perception service up");
    loop {
        let result = tokio::select! {
            () = shutdown.wait() => break,
            Some(t) = thermal.recv() => node.on_thermal(t),
            Some(d) = depth.recv() => node.on_depth(d),
        };
        match result {
            Ok(Some(out)) => {
                hot.put(&out.hot_clusters).await?;
                cloud.put(&out.thermal_cloud).await?;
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
    let mut paths = bus.subscribe::<Path>(Topic::Path, 2).await?;
    let mut statuses = bus.subscribe::<Status>(Topic::Status, 8).await?;
    let mut stops = bus.subscribe::<Stop>(Topic::Stop, 8).await?;
    let pose = bus.publisher::<Pose>(Topic::Pose, true).await?;
    let thermal = bus.publisher::<ThermalImage>(Topic::Thermal, false).await?;
    let depth = bus.publisher::<DepthImage>(Topic::Depth, false).await?;
    let lidar = bus.publisher::<PointCloud>(Topic::Lidar, false).await?;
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
            Some(p) = paths.recv() => { sim.follow(&p); continue; }
            Some(s) = statuses.recv() => {
                if matches!(s.state, PlanState::NoPath | PlanState::GoalInHazard | PlanState::Cancelled | PlanState::Stopped | PlanState::LinkLost | PlanState::Reached) {
                    sim.hold();
                }
                continue;
            }
            // A cancel holds the robot through the planner's `cancelled` status, so that a
            // cancel of an older goal does not stop the current one.
            Some(s) = stops.recv() => { if s.is_stop() { sim.hold(); } continue; }
            _ = interval.tick() => {}
        }
        if let Pace::Accelerated { clock, .. } = &options.pace {
            clock.advance_ns(tick);
        }
        let now = clock.now_ns();
        sim.step(now);
        pose.put(&sim.pose(now)).await?;
        if let Some(trajectory) = &options.trajectory {
            let (x, y) = sim.xy();
            if let Ok(mut t) = trajectory.lock() {
                t.push(TrajectorySample {
                    now_ns: now,
                    t_s: sim.elapsed_s(now),
                    x_m: x,
                    y_m: y,
                    true_heat_flux_w_m2: sim.true_heat_flux_w_m2(x, y, now),
                });
            }
        }
        if now >= next_camera {
            next_camera = now + camera;
            thermal.put(&sim.thermal(now)).await?;
            depth.put(&sim.depth(now)).await?;
        }
        if now >= next_scan {
            next_scan = now + scan;
            lidar.put(&sim.lidar(now)).await?;
        }
    }
    tracing::info!("simulated Spot stopped");
    Ok(())
}
