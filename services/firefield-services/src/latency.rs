//! End-to-end latency of the pipeline (issue 6: "sensor frame in → new path out, in-process
//! Zenoh, 200 × 200"): perception, the field and the planner as the services they are, each on
//! its own Zenoh session, clients of a router on loopback, all in this process.
//!
//! The robot stands at the start of the `fire-off` scenario (the paper's 20 m × 20 m map at
//! 0.1 m, the device 5 m ahead, the goal beyond it) and its sensors send frames at a steady
//! rate: the pose, one LiDAR revolution, a depth and a thermal image, all stamped with the
//! frame's instant, as a rig that triggers its sensors together. The frames go in cycles of
//! three: the fire lit (perception finds it, the field adds it, the planner bends the path
//! around it), then dark twice (the second dark frame clears it, `clear_after_cold_frames`,
//! and the path goes straight again). A frame's latency is from the first put of its sensor
//! messages to the arrival of the last path stamped with its instant (the field updates after
//! the scan and again after the clusters; both give a path at the frame's stamp).
//!
//! Not in this figure: the wait the field's input order adds when the sensors are not
//! triggered together (a camera frame waits for the next LiDAR scan stamped at least as late,
//! at most one scan period; see `firefield_nodes::sequence`).

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Duration;

use firefield_bus::{Bus, BusConfig, Clock, SimClock};
use firefield_nodes::perception::PerceptionParams;
use firefield_proto::keys::topic;
use firefield_proto::msg::{DepthImage, PointCloud, Pose, ThermalImage};
use firefield_sim::{Scenario, Sim};
use tokio::time::Instant;

use crate::{
    FieldOptions, PlannerOptions, ServiceError, ShutdownHandle, run_field, run_perception,
    run_planner,
};

/// The stamp the run starts at (2025-12-06, ns since the Unix epoch).
const START_NS: u64 = 1_765_000_000_000_000_000;

/// How the end-to-end run goes.
#[derive(Debug, Clone, Copy)]
pub struct EndToEndOptions {
    /// Measured cycles of three frames (lit, dark, dark): two paths each.
    pub cycles: u32,
    /// Time between frames (the sensors' rate).
    pub frame_period: Duration,
    /// Most time to wait for the services to come up and plan a first path.
    pub start_timeout: Duration,
}

impl Default for EndToEndOptions {
    /// 10 cycles at 10 frames a second, up to 30 s to start.
    fn default() -> Self {
        Self {
            cycles: 10,
            frame_period: Duration::from_millis(100),
            start_timeout: Duration::from_secs(30),
        }
    }
}

/// One frame's outputs, ms after its first sensor message was put.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameLatency {
    /// Whether the fire was lit in this frame.
    pub lit: bool,
    /// Perception's hot clusters of the frame.
    pub hot_clusters_ms: Option<f64>,
    /// Whether they held a fire.
    pub fire_seen: Option<bool>,
    /// The last changed occupancy grid at the frame's stamp.
    pub occupancy_ms: Option<f64>,
    /// The last path at the frame's stamp (none when the frame did not change the plan).
    pub path_ms: Option<f64>,
    /// Whether that path goes around the device (leaves the straight line by more than 0.3 m).
    pub path_detours: Option<bool>,
}

/// The measured frames.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EndToEnd {
    pub frames: Vec<FrameLatency>,
}

impl EndToEnd {
    /// The median of the frames' `stage` latencies that have one, ms.
    #[must_use]
    pub fn median_ms(&self, stage: impl Fn(&FrameLatency) -> Option<f64>) -> Option<f64> {
        let mut values: Vec<f64> = self.frames.iter().filter_map(stage).collect();
        values.sort_by(f64::total_cmp);
        values.get(values.len() / 2).copied()
    }

    /// The median frame-to-path latency, ms.
    #[must_use]
    pub fn path_p50_ms(&self) -> Option<f64> {
        self.median_ms(|f| f.path_ms)
    }

    /// Frames that gave a new path.
    #[must_use]
    pub fn paths(&self) -> usize {
        self.frames.iter().filter(|f| f.path_ms.is_some()).count()
    }
}

/// What the observer saw at one stamp.
#[derive(Debug, Default)]
struct Seen {
    hot: Option<(Instant, bool)>,
    occupancy: Option<Instant>,
    path: Option<(Instant, bool)>,
}

/// The scenario with its device lit from the start, or never.
fn scenario(lit: bool) -> Result<Scenario, ServiceError> {
    let mut scenario = Scenario::builtin("fire-off")
        .ok_or_else(|| ServiceError::Setup("the built-in scenario fire-off is missing".into()))?;
    for device in &mut scenario.devices {
        device.lit_from_s = lit.then_some(0.0);
    }
    Ok(scenario)
}

/// The sensor messages of one frame at `now_ns`.
struct Frame {
    pose: Pose,
    lidar: PointCloud,
    depth: DepthImage,
    thermal: ThermalImage,
}

fn frame(sim: &Sim, now_ns: u64) -> Frame {
    Frame {
        pose: sim.pose(now_ns),
        lidar: sim.lidar(now_ns),
        depth: sim.depth(now_ns),
        thermal: sim.thermal(now_ns),
    }
}

/// The sensors' publishers.
struct Sensors {
    pose: firefield_bus::Publisher<Pose>,
    lidar: firefield_bus::Publisher<PointCloud>,
    depth: firefield_bus::Publisher<DepthImage>,
    thermal: firefield_bus::Publisher<ThermalImage>,
}

impl Sensors {
    async fn declare(bus: &Bus) -> Result<Self, ServiceError> {
        Ok(Self {
            pose: bus.publisher(topic::POSE, true).await?,
            lidar: bus.publisher(topic::LIDAR, false).await?,
            depth: bus.publisher(topic::DEPTH, false).await?,
            thermal: bus.publisher(topic::THERMAL, false).await?,
        })
    }

    /// Puts the frame, the camera's images first (they start the longest chain: perception,
    /// then the field, then the planner); returns when its first message went.
    async fn put(&self, frame: &Frame) -> Result<Instant, ServiceError> {
        let start = Instant::now();
        self.thermal.put(&frame.thermal).await?;
        self.depth.put(&frame.depth).await?;
        self.pose.put(&frame.pose).await?;
        self.lidar.put(&frame.lidar).await?;
        Ok(start)
    }

    /// Waits until the services subscribe to every sensor.
    async fn wait_for_services(&self, timeout: Duration) -> Result<(), ServiceError> {
        let all = async {
            self.pose.wait_for_subscribers().await?;
            self.lidar.wait_for_subscribers().await?;
            self.depth.wait_for_subscribers().await?;
            self.thermal.wait_for_subscribers().await
        };
        tokio::time::timeout(timeout, all)
            .await
            .map_err(|_| ServiceError::Setup("the services did not subscribe in time".into()))?
            .map_err(ServiceError::from)
    }
}

/// Runs the pipeline and measures it (see the module's doc).
pub async fn end_to_end(options: EndToEndOptions) -> Result<EndToEnd, ServiceError> {
    let lit_sim_scenario = scenario(true)?;
    let robot = lit_sim_scenario
        .robot()
        .map_err(|e| ServiceError::Setup(e.to_string()))?;
    let hub = Bus::open(&BusConfig {
        mode: Some("router".to_owned()),
        ..BusConfig::loopback_test(robot.clone())
    })
    .await?;
    let service_config = BusConfig {
        connect: hub.locators().await,
        mode: Some("client".to_owned()),
        ..BusConfig::new(robot)
    };
    // Frames are stamped on a schedule, not by the wall clock: the simulator's noise follows the
    // stamps, so every run sees the same images.
    let clock = SimClock::new(START_NS);
    let shared: Arc<dyn Clock> = Arc::new(clock.clone());
    let stop = ShutdownHandle::new();
    let mut tasks = tokio::task::JoinSet::new();
    let setup = |e: firefield_sim::ScenarioError| ServiceError::Setup(e.to_string());
    tasks.spawn(run_perception(
        Bus::open(&service_config).await?,
        PerceptionParams::default(),
        stop.subscribe(),
    ));
    tasks.spawn(run_field(
        Bus::open(&service_config).await?,
        shared.clone(),
        FieldOptions {
            spec: lit_sim_scenario.map.spec().map_err(setup)?,
            params: lit_sim_scenario.field.params().map_err(setup)?,
            state_dir: None,
        },
        stop.subscribe(),
    ));
    tasks.spawn(run_planner(
        Bus::open(&service_config).await?,
        shared,
        PlannerOptions::default(),
        stop.subscribe(),
    ));
    let measured = drive(&hub, &clock, &lit_sim_scenario, options).await;
    stop.stop();
    while let Some(joined) = tasks.join_next().await {
        match joined {
            Ok(Ok(())) => {}
            Ok(Err(e)) => tracing::warn!(error = %e, "a service stopped with an error"),
            Err(e) => tracing::warn!(error = %e, "a service task failed"),
        }
    }
    hub.close().await;
    measured
}

/// Sends the frames from `hub` and times what comes back.
async fn drive(
    hub: &Bus,
    clock: &SimClock,
    lit_scenario: &Scenario,
    options: EndToEndOptions,
) -> Result<EndToEnd, ServiceError> {
    let setup = |e: firefield_sim::ScenarioError| ServiceError::Setup(e.to_string());
    let start_ns = clock.now_ns();
    let period_ns = u64::try_from(options.frame_period.as_nanos()).unwrap_or(u64::MAX);
    let mut frame_ns = start_ns;
    // The stamp of the next frame; the services' clock stands just past it, so that the
    // planner's periodic resend of its path never carries a frame's stamp.
    let mut next_stamp = || {
        frame_ns = frame_ns.saturating_add(period_ns);
        clock.set(frame_ns + 1);
        frame_ns
    };
    let lit = Sim::new(lit_scenario, start_ns).map_err(setup)?;
    let dark = Sim::new(&scenario(false)?, start_ns).map_err(setup)?;
    let mut hot = hub.subscribe(topic::HOT_CLUSTERS, 64).await?;
    let mut occupancy = hub.subscribe_grid(topic::OCCUPANCY, 64).await?;
    let mut paths = hub.subscribe(topic::PATH, 64).await?;
    let sensors = Sensors::declare(hub).await?;
    let config = hub.publisher(topic::FIELD_CONFIG, true).await?;
    config
        .put(&lit_scenario.field_config(start_ns).map_err(setup)?)
        .await?;
    let goals = hub.publisher(topic::GOAL, true).await?;
    if let Some(goal) = lit_scenario.goal_message(start_ns).map_err(setup)? {
        goals.put(&goal).await?;
    }
    sensors.wait_for_services(options.start_timeout).await?;

    // Until the first path: every service is up and has the config and the goal.
    let started = Instant::now();
    loop {
        if started.elapsed() > options.start_timeout {
            return Err(ServiceError::Setup(
                "no path from the pipeline in time".into(),
            ));
        }
        sensors.put(&frame(&lit, next_stamp())).await?;
        if let Ok(Some(_)) = tokio::time::timeout(options.frame_period, paths.recv()).await {
            break;
        }
    }

    let mut put_at: Vec<(u64, bool, Instant)> = Vec::new();
    let mut seen: BTreeMap<u64, Seen> = BTreeMap::new();
    let mut last_grid: Option<Vec<u8>> = None;
    let mut ticks = tokio::time::interval(options.frame_period);
    ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // The lit frames start the cycles: the fire the warm-up found goes out first.
    let pattern = [false, false, true];
    let frames = 3 * options.cycles as usize;
    let mut next = 0;
    // After the last frame, one more period for its outputs.
    let mut draining = false;
    loop {
        tokio::select! {
            _ = ticks.tick() => {
                if next == frames {
                    if draining { break; }
                    draining = true;
                    continue;
                }
                let is_lit = pattern[next % 3];
                let now_ns = next_stamp();
                let sim = if is_lit { &lit } else { &dark };
                let messages = frame(sim, now_ns);
                put_at.push((now_ns, is_lit, sensors.put(&messages).await?));
                next += 1;
            }
            Some(m) = hot.recv() => {
                seen.entry(m.stamp_ns).or_default().hot = Some((Instant::now(), m.fire.is_some()));
            }
            Some(g) = occupancy.recv() => {
                // The field's periodic republish (the same cells again) is no output of a frame.
                if last_grid.as_ref() != Some(&g.data) {
                    seen.entry(g.stamp_ns).or_default().occupancy = Some(Instant::now());
                    last_grid = Some(g.data);
                }
            }
            Some(p) = paths.recv() => {
                let detours = p.poses.iter().any(|[_, y]| y.abs() > 0.3);
                seen.entry(p.stamp_ns).or_default().path = Some((Instant::now(), detours));
            }
        }
    }
    let ms = |from: Instant, at: Option<Instant>| {
        at.map(|at| at.saturating_duration_since(from).as_secs_f64() * 1e3)
    };
    let frames = put_at
        .into_iter()
        .map(|(stamp, lit, from)| {
            let s = seen.remove(&stamp).unwrap_or_default();
            FrameLatency {
                lit,
                hot_clusters_ms: ms(from, s.hot.map(|(at, _)| at)),
                fire_seen: s.hot.map(|(_, fire)| fire),
                occupancy_ms: ms(from, s.occupancy),
                path_ms: ms(from, s.path.map(|(at, _)| at)),
                path_detours: s.path.map(|(_, d)| d),
            }
        })
        .collect();
    Ok(EndToEnd { frames })
}
