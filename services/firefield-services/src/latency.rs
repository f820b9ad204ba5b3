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
//! the scan and again after the clusters; both give a path at the frame's stamp). With
//! [`EndToEndOptions::closed_loop`] each frame goes once the last one's outputs came instead of
//! on the schedule: what a test on a loaded machine needs, as every frame then has its own.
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
    /// Time between frames (the sensors' rate): the spacing of their stamps, and of their puts
    /// unless `closed_loop`.
    pub frame_period: Duration,
    /// Most time to wait for the services to come up and plan a first path around the fire.
    pub start_timeout: Duration,
    /// Send each frame once the last one's outputs came (its clusters, and the path it should
    /// give; at most 10 s), not on the schedule: every frame then has outputs of its own however slow the
    /// machine, which is what a test asserts; the latencies are then those of a pipeline with
    /// nothing queued.
    pub closed_loop: bool,
}

impl Default for EndToEndOptions {
    /// 10 cycles at 10 frames a second, up to 30 s to start.
    fn default() -> Self {
        Self {
            cycles: 10,
            frame_period: Duration::from_millis(100),
            start_timeout: Duration::from_secs(30),
            closed_loop: false,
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

    /// Frames that should have changed the plan (a fire lit or gone out) and gave no path. On a
    /// loaded machine a frame sent on a schedule can lose its path: a live put drops a message
    /// when its queue is full (docs/protocol.md), and a service behind folds inputs due at once
    /// into one update, stamped with the last of them.
    #[must_use]
    pub fn missing_paths(&self) -> usize {
        self.frames
            .iter()
            .enumerate()
            .filter(|(k, f)| expected_path(*k).is_some() && f.path_ms.is_none())
            .count()
    }
}

/// Whether measured frame `k` should give a path, and one around the fire: none for the first
/// dark frame of a cycle (the fire is kept), a straight one for the second (it is cleared), one
/// around the fire for the lit frame.
fn expected_path(k: usize) -> Option<bool> {
    [None, Some(false), Some(true)][k % 3]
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
    let mut stamps = Stamps {
        clock: clock.clone(),
        frame_ns: start_ns,
        period_ns: u64::try_from(options.frame_period.as_nanos()).unwrap_or(u64::MAX),
    };
    let lit = Sim::new(lit_scenario, start_ns).map_err(setup)?;
    let dark = Sim::new(&scenario(false)?, start_ns).map_err(setup)?;
    let mut hot = hub.subscribe(topic::HOT_CLUSTERS, 64).await?;
    let occupancy = hub.subscribe_grid(topic::OCCUPANCY, 64).await?;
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

    // Until the first path around the fire: every service is up, has the config and the goal,
    // and the field holds the fire the first dark frames then put out. In a closed loop each
    // frame goes once its clusters came, so no backlog of frames is left to fold into the
    // measured ones.
    let started = Instant::now();
    let mut warmed = false;
    while !warmed {
        if started.elapsed() > options.start_timeout {
            return Err(ServiceError::Setup(
                "no path around the fire from the pipeline in time".into(),
            ));
        }
        let stamp = stamps.next();
        sensors.put(&frame(&lit, stamp)).await?;
        let wait = if options.closed_loop {
            FRAME_TIMEOUT
        } else {
            options.frame_period
        };
        let until = Instant::now() + wait;
        let mut clock_steps = tokio::time::interval_at(Instant::now() + CLOCK_STEP, CLOCK_STEP);
        loop {
            tokio::select! {
                () = tokio::time::sleep_until(until) => break,
                _ = clock_steps.tick(), if options.closed_loop => stamps.pass(CLOCK_STEP),
                Some(path) = paths.recv() => {
                    warmed |= detours(&path);
                    if warmed && !options.closed_loop {
                        break;
                    }
                }
                Some(clusters) = hot.recv(), if options.closed_loop => {
                    if clusters.stamp_ns == stamp {
                        break;
                    }
                }
            }
        }
    }

    let rig = Rig {
        hot,
        occupancy,
        paths,
        sensors,
        lit,
        dark,
    };
    Box::pin(measure(rig, &mut stamps, options)).await
}

/// The sensors' publishers, the outputs' subscribers and the two worlds of [`drive`].
struct Rig {
    hot: firefield_bus::Subscriber<firefield_proto::msg::HotClusters>,
    occupancy: firefield_bus::GridSubscriber,
    paths: firefield_bus::Subscriber<firefield_proto::msg::Path>,
    sensors: Sensors,
    lit: Sim,
    dark: Sim,
}

/// Whether a path goes around the device: leaves the straight line by more than 0.3 m.
fn detours(path: &firefield_proto::msg::Path) -> bool {
    path.poses.iter().any(|[_, y]| y.abs() > 0.3)
}

/// In a closed loop, the longest wait for one frame's outputs before the next frame goes.
const FRAME_TIMEOUT: Duration = Duration::from_secs(10);

/// The frames' stamps and the services' clock.
#[derive(Debug)]
struct Stamps {
    clock: SimClock,
    frame_ns: u64,
    period_ns: u64,
}

impl Stamps {
    /// The stamp of the next frame, a period after the last one and after anything the clock
    /// has stamped since; the services' clock then stands just past it, so that the planner's
    /// periodic resend of its path never carries a frame's stamp.
    fn next(&mut self) -> u64 {
        self.frame_ns = self
            .frame_ns
            .saturating_add(self.period_ns)
            .max(self.clock.now_ns().saturating_add(1));
        self.clock.set(self.frame_ns.saturating_add(1));
        self.frame_ns
    }

    /// While a closed loop waits for a frame's outputs, time passes for the services as it
    /// would on the wall clock: what they hold for a while is released as it is live.
    fn pass(&self, wait: Duration) {
        self.clock.advance(wait);
    }
}

/// How often a closed loop moves the services' clock on while it waits.
const CLOCK_STEP: Duration = Duration::from_millis(100);

/// The measured frames of [`drive`].
async fn measure(
    mut rig: Rig,
    stamps: &mut Stamps,
    options: EndToEndOptions,
) -> Result<EndToEnd, ServiceError> {
    let mut put_at: Vec<(u64, bool, Instant)> = Vec::new();
    let mut seen: BTreeMap<u64, Seen> = BTreeMap::new();
    let mut last_grid: Option<Vec<u8>> = None;
    let mut ticks = tokio::time::interval(options.frame_period);
    ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut clock_steps = tokio::time::interval(CLOCK_STEP);
    clock_steps.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // The lit frames start the cycles: the fire the warm-up found goes out first.
    let pattern = [false, false, true];
    let frames = 3 * options.cycles as usize;
    let mut next = 0;
    // After the last frame, one more period for its outputs (open loop).
    let mut draining = false;
    // Closed loop: the frame whose outputs are awaited, and until when.
    let mut awaited: Option<(u64, Option<bool>)> = None;
    let mut deadline = Instant::now();
    let done = |seen: &BTreeMap<u64, Seen>, awaited: Option<(u64, Option<bool>)>| {
        awaited.is_none_or(|(stamp, path)| {
            seen.get(&stamp).is_some_and(|s| {
                s.hot.is_some() && (path.is_none() || s.path.map(|(_, d)| d) == path)
            })
        })
    };
    loop {
        tokio::select! {
            _ = ticks.tick(), if !options.closed_loop => {
                if next == frames {
                    if draining { break; }
                    draining = true;
                    continue;
                }
                let (now_ns, is_lit) = (stamps.next(), pattern[next % 3]);
                let at = rig.sensors.put(&frame(if is_lit { &rig.lit } else { &rig.dark }, now_ns)).await?;
                put_at.push((now_ns, is_lit, at));
                next += 1;
            }
            () = tokio::time::sleep_until(deadline), if options.closed_loop => {
                // The awaited frame's outputs came (or it timed out: the next frame goes, and
                // the missing output shows in the figures).
                if next == frames {
                    break;
                }
                let (now_ns, is_lit) = (stamps.next(), pattern[next % 3]);
                let at = rig.sensors.put(&frame(if is_lit { &rig.lit } else { &rig.dark }, now_ns)).await?;
                put_at.push((now_ns, is_lit, at));
                awaited = Some((now_ns, expected_path(next)));
                deadline = Instant::now() + FRAME_TIMEOUT;
                next += 1;
            }
            _ = clock_steps.tick(), if options.closed_loop => stamps.pass(CLOCK_STEP),
            Some(m) = rig.hot.recv() => {
                seen.entry(m.stamp_ns).or_default().hot = Some((Instant::now(), m.fire.is_some()));
            }
            Some(g) = rig.occupancy.recv() => {
                // The field's periodic republish (the same cells again) is no output of a frame.
                if last_grid.as_ref() != Some(&g.data) {
                    seen.entry(g.stamp_ns).or_default().occupancy = Some(Instant::now());
                    last_grid = Some(g.data);
                }
            }
            Some(p) = rig.paths.recv() => {
                seen.entry(p.stamp_ns).or_default().path = Some((Instant::now(), detours(&p)));
            }
        }
        if options.closed_loop && awaited.is_some() && done(&seen, awaited) {
            awaited = None;
            deadline = Instant::now();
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_paths_counts_the_frames_that_should_have_changed_the_plan() {
        let frame = |path: bool| FrameLatency {
            path_ms: path.then_some(5.0),
            ..FrameLatency::default()
        };
        // Two cycles: dark (no path due), dark (straight), lit (around the fire).
        let measured = EndToEnd {
            frames: vec![
                frame(false),
                frame(true),
                frame(true),
                frame(true),
                frame(true),
                frame(false),
            ],
        };
        assert_eq!(measured.paths(), 4);
        // The lit frame of the second cycle; the first dark frame's path was not due.
        assert_eq!(measured.missing_paths(), 1);
    }
}
