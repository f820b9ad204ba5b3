//! How many robots one edge carries (issue 18.3): `robots` robots on one edge ([`run_edge`]: a
//! field and a planner each, and the fleet service), each robot's sensors at 10 frames a second
//! with a LiDAR revolution every fifth frame (2 Hz), on the paper's 200 × 200 map, all on
//! in-process Zenoh (clients of a router on loopback).
//!
//! The robots stand at the start of the `fire-off` scenario, the device 5 m ahead, the goal
//! beyond it. Each frame gives the pose and perception's hot clusters of the frame (computed
//! before the run with the perception node, so that the figure is the edge's: perception runs on
//! the robots). Frames go in cycles of three, the fire lit, then dark twice (as the end-to-end
//! workload, [`crate::latency`]), so two frames in three change every robot's plan. A frame's
//! latency is from the first put of its messages to the arrival of the first path that takes it
//! into account: stamped with its instant or a later frame's (the planner plans on its newest
//! grids, so of frames released together only the last one's stamp may get a path; its
//! periodic resend, stamped just past a frame, does not count). It includes the field's wait
//! for the LiDAR scan stamped at least as late as the clusters (the input order,
//! `firefield_nodes::sequence`): up to one LiDAR period, 500 ms at 2 Hz.
//!
//! The CPU figure is this process's (the edge, the router and the puts of the frames), from
//! `/proc/self/stat`, over the measured frames.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Duration;

use firefield_bus::{Bus, BusConfig, Clock, Publisher, SimClock};
use firefield_nodes::perception::{Perception, PerceptionParams};
use firefield_proto::RobotId;
use firefield_proto::keys::topic;
use firefield_proto::msg::{HotClusters, Path, PointCloud, Pose};
use firefield_sim::{Scenario, Sim};
use tokio::time::Instant;

use crate::{EdgeOptions, Robots, ServiceError, ShutdownHandle, run_edge};

/// The stamp the run starts at (2025-12-06, ns since the Unix epoch).
const START_NS: u64 = 1_765_000_000_000_000_000;

/// How the fleet's load goes.
#[derive(Debug, Clone, Copy)]
pub struct FleetLoadOptions {
    /// Robots on the edge.
    pub robots: usize,
    /// Measured frames (after the warm-up), a multiple of three is best.
    pub frames: usize,
    /// Time between frames.
    pub frame_period: Duration,
    /// A LiDAR revolution every this many frames.
    pub lidar_every: usize,
    /// Most time to wait for every robot's first path.
    pub start_timeout: Duration,
}

impl Default for FleetLoadOptions {
    /// One robot, 90 frames at 10 a second, LiDAR at 2 Hz, up to 60 s to start.
    fn default() -> Self {
        Self {
            robots: 1,
            frames: 90,
            frame_period: Duration::from_millis(100),
            lidar_every: 5,
            start_timeout: Duration::from_secs(60),
        }
    }
}

/// What the run measured.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FleetLoad {
    pub robots: usize,
    /// Frames sent per robot.
    pub frames: usize,
    /// Every robot's frame-to-path latencies, ms, of the frames that gave a path.
    pub path_ms: Vec<f64>,
    /// Frames (all robots) that should have changed the plan (the fire lit or gone out) and
    /// gave no path at their stamp.
    pub missing_paths: usize,
    /// CPU time of the process over the measured frames, s.
    pub cpu_s: f64,
    /// Wall time of the measured frames, s.
    pub wall_s: f64,
}

impl FleetLoad {
    /// The `q`-quantile (0–1) of the latencies (nearest rank), ms.
    #[must_use]
    pub fn path_quantile_ms(&self, q: f64) -> Option<f64> {
        let mut v = self.path_ms.clone();
        v.sort_by(f64::total_cmp);
        if v.is_empty() {
            return None;
        }
        let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
        v.get(rank - 1).copied()
    }

    /// The process's CPU over the measured frames, percent of one core.
    #[must_use]
    pub fn cpu_percent(&self) -> f64 {
        if self.wall_s > 0.0 {
            100.0 * self.cpu_s / self.wall_s
        } else {
            0.0
        }
    }

    /// [`FleetLoad::cpu_percent`] per robot.
    #[must_use]
    pub fn cpu_percent_per_robot(&self) -> f64 {
        self.cpu_percent() / self.robots.max(1) as f64
    }
}

/// This process's CPU time (user + system), s, from `/proc/self/stat` (Linux; ticks of 1/100 s,
/// the kernel's `USER_HZ`); `None` elsewhere.
fn process_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The fields after the command's closing parenthesis: state is the 3rd field, utime the
    // 14th and stime the 15th.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// One frame's messages, for any robot (its id set when put).
struct Frame {
    stamp_ns: u64,
    /// Whether the fire is lit, or the frame is the second dark one (it clears the fire): the
    /// frames that change every plan.
    changes: bool,
    pose: Pose,
    lidar: Option<PointCloud>,
    hot: HotClusters,
}

/// The frames of the run, warm-up first: stamps on a schedule, the fire lit or dark, the hot
/// clusters as perception gives them.
fn frames(
    scenario: &Scenario,
    n: usize,
    options: &FleetLoadOptions,
) -> Result<Vec<Frame>, ServiceError> {
    let setup = |e: firefield_sim::ScenarioError| ServiceError::Setup(e.to_string());
    let mut dark_scenario = scenario.clone();
    for device in &mut dark_scenario.devices {
        device.lit_from_s = None;
    }
    let lit = Sim::new(scenario, START_NS).map_err(setup)?;
    let dark = Sim::new(&dark_scenario, START_NS).map_err(setup)?;
    let robot = scenario.robot().map_err(setup)?;
    let mut perception = Perception::new(robot, PerceptionParams::default());
    let period = u64::try_from(options.frame_period.as_nanos()).unwrap_or(u64::MAX);
    let pattern = [true, false, false];
    (0..n)
        .map(|i| {
            let stamp_ns = START_NS + (i as u64 + 1) * period;
            let is_lit = pattern[i % 3];
            let sim = if is_lit { &lit } else { &dark };
            let hot = perception
                .detect(&sim.thermal(stamp_ns), &sim.depth(stamp_ns))
                .map_err(|e| ServiceError::Setup(format!("perception of frame {i}: {e}")))?
                .hot_clusters;
            Ok(Frame {
                stamp_ns,
                changes: i % 3 != 1,
                pose: sim.pose(stamp_ns),
                lidar: (i % options.lidar_every.max(1) == 0).then(|| sim.lidar(stamp_ns)),
                hot,
            })
        })
        .collect()
}

/// One robot's publishers and its paths.
struct Member {
    id: RobotId,
    pose: Publisher<Pose>,
    lidar: Publisher<PointCloud>,
    hot: Publisher<HotClusters>,
    paths: Option<firefield_bus::Subscriber<Path>>,
}

impl Member {
    async fn put(&self, frame: &Frame) -> Result<(), ServiceError> {
        let id = self.id.as_str();
        let mut pose = frame.pose.clone();
        pose.robot_id = id.to_owned();
        self.pose.put(&pose).await?;
        if let Some(lidar) = &frame.lidar {
            let mut lidar = lidar.clone();
            lidar.robot_id = id.to_owned();
            self.lidar.put(&lidar).await?;
        }
        let mut hot = frame.hot.clone();
        hot.robot_id = id.to_owned();
        self.hot.put(&hot).await?;
        Ok(())
    }
}

/// Runs the fleet's load and measures it (see the module's doc).
pub async fn fleet_load(options: FleetLoadOptions) -> Result<FleetLoad, ServiceError> {
    let setup = |e: firefield_sim::ScenarioError| ServiceError::Setup(e.to_string());
    let mut scenario = Scenario::builtin("fire-off")
        .ok_or_else(|| ServiceError::Setup("the built-in scenario fire-off is missing".into()))?;
    for device in &mut scenario.devices {
        device.lit_from_s = Some(0.0);
    }
    let ids = (1..=options.robots.max(1))
        .map(|i| RobotId::new(&format!("spot{i}")))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| ServiceError::Setup(e.to_string()))?;
    // Warm-up frames until every robot has a path, then the measured ones.
    let warm_up = (options.start_timeout.as_millis() / options.frame_period.as_millis().max(1))
        .clamp(3, 300) as usize;
    // (And up to a LiDAR period after them, to release the last ones.)
    let all = frames(
        &scenario,
        warm_up + options.frames + options.lidar_every.max(1),
        &options,
    )?;

    let hub = Bus::open(&BusConfig {
        mode: Some("router".to_owned()),
        ..BusConfig::loopback_test(ids[0].clone())
    })
    .await?;
    let service_config = BusConfig {
        connect: hub.locators().await,
        mode: Some("client".to_owned()),
        ..BusConfig::new(ids[0].clone())
    };
    let clock = SimClock::new(START_NS);
    let stop = ShutdownHandle::new();
    let edge = tokio::spawn(run_edge(
        Bus::open(&service_config).await?,
        Arc::new(clock.clone()) as Arc<dyn Clock>,
        Robots::Only(ids.clone()),
        EdgeOptions::for_scenario(&scenario, None, None)?,
        stop.subscribe(),
    ));
    let mut members = Vec::with_capacity(ids.len());
    let mut kept = Vec::new();
    for id in &ids {
        let bus = hub.with_robot(id.clone());
        let config = bus.publisher(topic::FIELD_CONFIG, true).await?;
        let mut mission = scenario.clone();
        mission.robot_id = id.to_string();
        config
            .put(&mission.field_config(START_NS).map_err(setup)?)
            .await?;
        let goals = bus.publisher(topic::GOAL, true).await?;
        if let Some(goal) = mission.goal_message(START_NS).map_err(setup)? {
            goals.put(&goal).await?;
        }
        kept.push((config, goals));
        members.push(Member {
            id: id.clone(),
            pose: bus.publisher(topic::POSE, true).await?,
            lidar: bus.publisher(topic::LIDAR, false).await?,
            hot: bus.publisher(topic::HOT_CLUSTERS, true).await?,
            paths: Some(bus.subscribe(topic::PATH, 256).await?),
        });
    }
    let measured = drive(&mut members, &all, warm_up, &clock, &options).await;
    stop.stop();
    match edge.await {
        Ok(Ok(())) => {}
        Ok(Err(e)) => tracing::warn!(error = %e, "the edge stopped with an error"),
        Err(e) => tracing::warn!(error = %e, "the edge task failed"),
    }
    drop(kept);
    hub.close().await;
    measured
}

/// When each robot's paths arrived, by (robot, stamp): the first one of each stamp.
type Arrivals = Arc<std::sync::Mutex<BTreeMap<(usize, u64), Instant>>>;

/// Takes every robot's paths as they come, on tasks of their own (the time of arrival is the
/// figure), until `stop`.
fn watch_paths(
    members: &mut [Member],
    stop: &ShutdownHandle,
) -> (Arrivals, tokio::task::JoinSet<()>) {
    let arrivals: Arrivals = Arc::default();
    let mut tasks = tokio::task::JoinSet::new();
    for (k, m) in members.iter_mut().enumerate() {
        let Some(mut paths) = m.paths.take() else {
            continue;
        };
        let (arrivals, mut stop) = (arrivals.clone(), stop.subscribe());
        tasks.spawn(async move {
            loop {
                tokio::select! {
                    () = stop.wait() => break,
                    p = paths.recv() => match p {
                        Some(p) => {
                            if let Ok(mut a) = arrivals.lock() {
                                a.entry((k, p.stamp_ns)).or_insert_with(Instant::now);
                            }
                        }
                        None => break,
                    },
                }
            }
        });
    }
    (arrivals, tasks)
}

/// Sends the frames to every robot and times the paths that come back.
async fn drive(
    members: &mut [Member],
    frames: &[Frame],
    warm_up: usize,
    clock: &SimClock,
    options: &FleetLoadOptions,
) -> Result<FleetLoad, ServiceError> {
    let stop = ShutdownHandle::new();
    let (arrivals, mut watching) = watch_paths(members, &stop);
    let has_path = |k: usize| {
        arrivals
            .lock()
            .is_ok_and(|a| a.range((k, 0)..=(k, u64::MAX)).next().is_some())
    };
    let mut ticks = tokio::time::interval(options.frame_period);
    ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let begin = Instant::now();
    let mut next = 0;
    // Warm-up: until every robot has a path, then to the start of a cycle (the fire lit).
    while (0..members.len()).any(|k| !has_path(k)) || next % 3 != 0 {
        if next >= warm_up || begin.elapsed() > options.start_timeout {
            stop.stop();
            let waiting = (0..members.len()).filter(|&k| !has_path(k)).count();
            return Err(ServiceError::Setup(format!(
                "{waiting} of {} robots had no path in time",
                members.len()
            )));
        }
        ticks.tick().await;
        clock.set(frames[next].stamp_ns + 1);
        for m in members.iter() {
            m.put(&frames[next]).await?;
        }
        next += 1;
    }
    let first = next;
    let last = (first + options.frames).min(frames.len());
    let mut put_at: Vec<Vec<Instant>> = vec![Vec::new(); members.len()];
    let cpu_start = process_cpu_s();
    let wall_start = Instant::now();
    while next < last {
        ticks.tick().await;
        clock.set(frames[next].stamp_ns + 1);
        for (k, m) in members.iter().enumerate() {
            put_at[k].push(Instant::now());
            m.put(&frames[next]).await?;
        }
        next += 1;
    }
    // Frames on, unmeasured, to the next LiDAR scan (which releases the last frames held for
    // it), then a LiDAR period for their paths.
    let lidar_every = options.lidar_every.max(1);
    while next < frames.len() && (next % lidar_every != 1 || next == last) {
        ticks.tick().await;
        clock.set(frames[next].stamp_ns + 1);
        for m in members.iter() {
            m.put(&frames[next]).await?;
        }
        next += 1;
    }
    let sent = next;
    for _ in 0..lidar_every {
        ticks.tick().await;
    }
    let wall_s = wall_start.elapsed().as_secs_f64();
    let cpu_s = match (cpu_start, process_cpu_s()) {
        (Some(a), Some(b)) => b - a,
        _ => 0.0,
    };
    stop.stop();
    while watching.join_next().await.is_some() {}
    let arrived = arrivals.lock().map(|a| a.clone()).unwrap_or_default();
    let mut load = FleetLoad {
        robots: members.len(),
        frames: last - first,
        cpu_s,
        wall_s,
        ..FleetLoad::default()
    };
    for (k, puts) in put_at.iter().enumerate() {
        // Latest frame first: the earliest path stamped at or after each frame, so far (from
        // the unmeasured frames sent after them on).
        let mut earliest: Option<Instant> = frames[last..sent]
            .iter()
            .filter_map(|f| arrived.get(&(k, f.stamp_ns)).copied())
            .min();
        let mut latencies = Vec::new();
        for (frame, at) in frames[first..last].iter().zip(puts).rev() {
            if let Some(&t) = arrived.get(&(k, frame.stamp_ns)) {
                earliest = Some(earliest.map_or(t, |e| e.min(t)));
            }
            if !frame.changes {
                continue;
            }
            match earliest {
                Some(t) if t >= *at => {
                    latencies.push(t.saturating_duration_since(*at).as_secs_f64() * 1e3);
                }
                _ => load.missing_paths += 1,
            }
        }
        load.path_ms.extend(latencies);
    }
    Ok(load)
}
