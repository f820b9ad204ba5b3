//! `firefield replay`: a recorded mission's inputs back onto Zenoh with their original timing,
//! and (`--run-edge`) the field and planner re-run on them, deterministically. A rosbag2
//! recording of a robot's ROS 2 sensors ([`bag`]) runs through the robot side, perception,
//! field and planner.

mod bag;

use std::collections::HashMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use firefield_bus::{Bus, RawPublisher};
use firefield_core::field::FieldParams;
use firefield_core::grid::GridSpec;
use firefield_nodes::convert::grid_spec;
use firefield_nodes::edge::{FieldMachine, FieldTiming, PlannerMachine, PlannerTiming};
use firefield_nodes::field::FieldNode;
use firefield_nodes::planner::PlannerNode;
use firefield_nodes::rerun::{Follow, KeyedPayload, Rerun, RerunStats};
use firefield_proto::RobotId;
use firefield_proto::keys::{self, Topic, topic};
use firefield_proto::msg::Grid;
use firefield_record::{McapWriter, Recorded, foxglove};
use nalgebra::Point2;

use super::services::NetArgs;
use crate::output::Outcome;

#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// The recording: an MCAP file written by `firefield record` or `demo --record`, or a
    /// rosbag2 recording in MCAP storage (the .mcap file, or the bag's directory).
    file: PathBuf,
    /// Times faster than recorded (default 1: the original timing).
    #[arg(long, value_parser = crate::args::positive, conflicts_with = "max_speed")]
    speed: Option<f64>,
    /// As fast as possible, every message in recorded order.
    #[arg(long)]
    max_speed: bool,
    #[command(flatten)]
    net: NetArgs,
    /// Run field and planner in this process on the recorded inputs and publish what they
    /// produce (deterministic: see the README's MCAP section).
    #[arg(long)]
    run_edge: bool,
    /// With --run-edge (or a rosbag2 bag): record the replayed inputs and the edge's outputs
    /// to this MCAP file.
    #[arg(long, value_name = "OUT.mcap")]
    record: Option<PathBuf>,
    /// A rosbag2 bag: its topic names, frames and thermal scaling (docs/ros2.md); the
    /// defaults otherwise.
    #[arg(long, value_name = "FILE.toml")]
    ros2_config: Option<PathBuf>,
    /// A rosbag2 bag: a goal X,Y (map frame) for the planner from the bag's start (beside any
    /// `/goal_pose` in it).
    #[arg(long, value_name = "X,Y", value_parser = crate::args::xy, allow_hyphen_values = true)]
    goal: Option<Point2<f64>>,
    /// A rosbag2 bag: the side of the square map, m (a firefield recording carries its map).
    #[arg(long, default_value_t = 20.0, value_parser = crate::args::positive)]
    size_m: f64,
    /// A rosbag2 bag: the cell size, m.
    #[arg(long, default_value_t = 0.1, value_parser = crate::args::positive)]
    resolution_m: f64,
    /// A rosbag2 bag: map coordinates X,Y of the outer corner of cell (0, 0); by default the
    /// map is centred on the origin of the map frame.
    #[arg(long, value_name = "X,Y", value_parser = crate::args::xy, allow_hyphen_values = true)]
    origin: Option<Point2<f64>>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

/// The keys replayed: what the edge services take in (the robot's sensors and pose,
/// perception's output, the operator's goals, stops, fires and field config). The edge's own
/// outputs (`field/occupancy`, `field/heat_flux`, `field/obstacles` and their `_update` keys,
/// `field/fires`,
/// `plan/path`, `plan/status`, and the services' `field/steps`, `plan/steps`) are not, so that
/// the edge re-run on the inputs publishes its own.
#[must_use]
pub fn is_input(topic: Topic) -> bool {
    !matches!(
        topic,
        Topic::Occupancy
            | Topic::HeatFlux
            | Topic::OccupancyUpdate
            | Topic::HeatFluxUpdate
            | Topic::Obstacles
            | Topic::ObstaclesUpdate
            | Topic::Fires
            | Topic::Path
            | Topic::Status
            | Topic::FieldSteps
            | Topic::PlanSteps
    )
}

/// How long replay waits for a subscriber on the robot's pose before starting anyway.
const WAIT_FOR_SUBSCRIBERS: Duration = Duration::from_secs(5);

/// What replay needs to know of a recording before it starts.
#[derive(Debug, Default)]
struct Survey {
    /// The first robot with a firefield key in the file (or the one asked for).
    robot: Option<RobotId>,
    /// The geometry of that robot's first occupancy grid (the field's map; `config/field` does
    /// not carry it).
    spec: Option<GridSpec>,
    /// Whose steps the file holds for that robot (`field/steps`, `plan/steps`).
    follow: Follow,
}

/// Surveys `file` for `robot` (the first robot in it when `None`).
fn survey(file: &Path, robot: Option<&RobotId>) -> Result<Survey> {
    let mut found = Survey {
        robot: robot.cloned(),
        ..Survey::default()
    };
    for m in firefield_record::messages(file)? {
        let Ok(m) = m else { break };
        let Some(parsed) = keys::parse(&m.topic) else {
            continue;
        };
        if found.robot.is_none() {
            found.robot = Some(parsed.robot_id.clone());
        }
        if Some(&parsed.robot_id) != found.robot.as_ref() {
            continue;
        }
        match parsed.topic() {
            Some(Topic::Occupancy) if found.spec.is_none() => {
                if let Ok(grid) = firefield_proto::decode::<Grid>(&m.data) {
                    found.spec = grid_spec(&grid).ok();
                }
            }
            Some(Topic::FieldSteps) => found.follow.field = true,
            Some(Topic::PlanSteps) => found.follow.planner = true,
            _ => {}
        }
        // Each service publishes a step as it starts.
        if found.spec.is_some() && found.follow.field && found.follow.planner {
            break;
        }
    }
    Ok(found)
}

/// The default map when the recording has no grid: `firefield field`'s (20 m at 0.1 m,
/// centred on the origin).
fn default_spec() -> Result<GridSpec> {
    Ok(GridSpec::new(200, 200, 0.1, -10.0, -10.0)?)
}

fn progress_bar(total_bytes: u64, what: &str) -> indicatif::ProgressBar {
    if !std::io::stdout().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(total_bytes);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{msg} [{bar:40}] {binary_bytes}/{binary_total_bytes} ({eta})",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(what.to_owned());
    bar
}

/// A progress bar for `firefield mcap recover` (hidden when stdout is not a terminal).
pub fn recover_progress(total_bytes: u64) -> indicatif::ProgressBar {
    progress_bar(total_bytes, "recovering")
}

/// What a replay did.
#[derive(Debug, Default, serde::Serialize)]
struct ReplayStats {
    file: PathBuf,
    robot_id: String,
    /// Recorded inputs published.
    published: u64,
    /// Messages skipped: the edge's outputs, other robots', Foxglove channels, unknown keys.
    skipped: u64,
    /// Recorded inputs the edge refused (invalid payloads), with --run-edge.
    refused: u64,
    /// Messages the edge published, with --run-edge.
    edge_published: u64,
    /// Recorded time covered, s.
    duration_s: f64,
    /// Why reading stopped before the file's end (a truncated file), if it did.
    stopped_at: Option<String>,
    record: Option<PathBuf>,
    recorded_messages: Option<u64>,
    /// With --run-edge: which services' recorded steps the re-run followed.
    #[serde(skip_serializing_if = "Option::is_none")]
    followed: Option<Followed>,
    /// With --run-edge: recorded inputs the nodes refused (as the live services did).
    #[serde(skip_serializing_if = "Option::is_none")]
    node_refused: Option<u64>,
    /// A rosbag2 bag: what the robot side, perception and the goals made of it.
    #[serde(skip_serializing_if = "Option::is_none")]
    ros2: Option<bag::BagStats>,
}

impl Followed {
    fn new(follow: Follow, rerun: RerunStats) -> Self {
        Self {
            field: follow.field,
            planner: follow.planner,
            steps: rerun.steps_followed,
            steps_lost: rerun.steps_lost,
            missing_inputs: rerun.missing_inputs,
        }
    }
}

/// How the re-run followed the recorded steps.
#[derive(Debug, Default, serde::Serialize)]
struct Followed {
    /// The field service's steps were in the recording and followed.
    field: bool,
    /// The planner's too.
    planner: bool,
    /// Recorded steps run.
    steps: u64,
    /// Steps missing from the recording (gaps in their numbers; the re-run differs from the
    /// first on).
    steps_lost: u64,
    /// Inputs a step named that the recording lacks (the re-run may then differ from there).
    missing_inputs: u64,
}

/// The MCAP file of `path`: the path itself, or the single `.mcap` file of a bag directory.
fn bag_file(path: &Path) -> Result<PathBuf> {
    if !path.is_dir() {
        return Ok(path.to_path_buf());
    }
    let mut found = Vec::new();
    for entry in
        std::fs::read_dir(path).with_context(|| format!("cannot read {}", path.display()))?
    {
        let p = entry?.path();
        if p.extension().is_some_and(|e| e == "mcap") {
            found.push(p);
        }
    }
    match found.as_slice() {
        [one] => Ok(one.clone()),
        [] => bail!("{} holds no .mcap file to replay", path.display()),
        _ => bail!(
            "{} holds {} .mcap files: give the one to replay",
            path.display(),
            found.len()
        ),
    }
}

pub fn run(a: &ReplayArgs) -> Result<Outcome> {
    let speed = if a.max_speed {
        None
    } else {
        Some(a.speed.unwrap_or(1.0))
    };
    let file = bag_file(&a.file)?;
    let a = &ReplayArgs { file, ..a.clone() };
    // Fails with the reason when the file is missing or not MCAP, before any network.
    let info = firefield_record::info(&a.file)?;
    if info.message_count == 0 {
        if let Some(reason) = &info.truncated {
            bail!("cannot read {}: {reason}", a.file.display());
        }
    }
    if firefield_record::ros2bag::is_rosbag2(&info) {
        return run_bag(a, speed);
    }
    if a.record.is_some() && !a.run_edge {
        bail!(
            "--record needs --run-edge on a firefield recording (the edge's outputs are what it records)"
        );
    }
    let first = survey(&a.file, None)?;
    let first_robot = first
        .robot
        .clone()
        .with_context(|| format!("{} holds no firefield message to replay", a.file.display()))?;
    // `--robot-id` picks another robot of the file.
    let config = a.net.config(first_robot.as_str())?;
    let robot = config.robot_id.clone();
    let surveyed = if robot == first_robot {
        first
    } else {
        survey(&a.file, Some(&robot))?
    };
    let spec = match surveyed.spec {
        Some(spec) => spec,
        None => default_spec()?,
    };
    let follow = surveyed.follow;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let stats = runtime.block_on(async {
        firefield_bus::init_tracing();
        let bus = Bus::open(&config).await?;
        let result = replay(a, &bus, &robot, spec, follow, speed).await;
        bus.close().await;
        result
    })?;
    Outcome::new(&stats, a.json)
}

/// A rosbag2 bag: the robot side, perception, field and planner on its ROS 2 inputs.
fn run_bag(a: &ReplayArgs, speed: Option<f64>) -> Result<Outcome> {
    let config = match &a.ros2_config {
        Some(path) => firefield_ros2::config::Ros2Config::load(path)?,
        None => firefield_ros2::config::Ros2Config::default(),
    };
    let origin = a
        .origin
        .unwrap_or(Point2::new(-0.5 * a.size_m, -0.5 * a.size_m));
    let cells = (a.size_m / a.resolution_m).round();
    if !(1.0..=20_000.0).contains(&cells) {
        bail!(
            "a {} m map at {} m is {cells} cells a side: give from 1 to 20000",
            a.size_m,
            a.resolution_m
        );
    }
    let spec = GridSpec::new(
        cells as usize,
        cells as usize,
        a.resolution_m,
        origin.x,
        origin.y,
    )?;
    let bus_config = a.net.config("spot1")?;
    let robot = bus_config.robot_id.clone();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let stats = runtime.block_on(async {
        firefield_bus::init_tracing();
        let bus = Bus::open(&bus_config).await?;
        let result = bag::replay_bag(a, &bus, &robot, config, spec, speed).await;
        bus.close().await;
        result
    })?;
    Outcome::new(&stats, a.json)
}

/// Raw publishers, one per key, putting the recorded bytes as they were.
struct Raw<'a> {
    bus: &'a Bus,
    publishers: HashMap<String, RawPublisher>,
}

impl<'a> Raw<'a> {
    fn new(bus: &'a Bus) -> Self {
        Self {
            bus,
            publishers: HashMap::new(),
        }
    }

    async fn put(&mut self, key: &str, payload: Vec<u8>) -> Result<()> {
        if !self.publishers.contains_key(key) {
            let publisher = self.bus.raw_publisher(key).await?;
            self.publishers.insert(key.to_owned(), publisher);
        }
        if let Some(publisher) = self.publishers.get(key) {
            publisher.put(payload).await?;
        }
        Ok(())
    }
}

/// What the re-run edge publishes on the recorded message `m` (of `topic`); a payload it cannot
/// read is refused and counted.
fn rerun_on(
    edge: &mut Rerun,
    topic: Topic,
    m: &Recorded,
    stats: &mut ReplayStats,
) -> Vec<KeyedPayload> {
    edge.on_recorded(topic, &m.data, m.log_time_ns)
        .unwrap_or_else(|e| {
            stats.refused += 1;
            tracing::warn!(key = %m.topic, error = %e, "recorded input refused");
            Vec::new()
        })
}

/// Gives the remote edge services a moment to subscribe, so that the first messages are not
/// lost to a subscription still on its way.
async fn wait_for_the_edge(bus: &Bus, robot: &RobotId) -> Result<()> {
    let probe = bus.publisher(topic::POSE, false).await?;
    if tokio::time::timeout(WAIT_FOR_SUBSCRIBERS, probe.wait_for_subscribers())
        .await
        .is_err()
    {
        tracing::warn!(
            "nobody subscribes to {}: replaying anyway",
            Topic::Pose.key(robot)
        );
    }
    Ok(())
}

async fn replay(
    a: &ReplayArgs,
    bus: &Bus,
    robot: &RobotId,
    spec: GridSpec,
    follow: Follow,
    speed: Option<f64>,
) -> Result<ReplayStats> {
    let mut raw = Raw::new(bus);
    if !a.run_edge {
        wait_for_the_edge(bus, robot).await?;
    }
    let mut writer = match &a.record {
        Some(path) => Some(McapWriter::create(path)?),
        None => None,
    };
    let mut edge = a.run_edge.then(|| rerun(robot, spec, follow));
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
        let Some(topic) = replayed_topic(&m, robot, edge.is_some()) else {
            stats.skipped += 1;
            continue;
        };
        let t0 = *first_ns.get_or_insert(m.log_time_ns);
        let offset_ns = m.log_time_ns.saturating_sub(t0);
        stats.duration_s = offset_ns as f64 * 1e-9;
        if let Some(speed) = speed {
            let due = started + Duration::from_secs_f64(offset_ns as f64 * 1e-9 / speed);
            tokio::time::sleep_until(due).await;
        }
        // The recorded steps are the live edge's: the re-run records its own.
        if let (true, Some(writer)) = (is_input(topic), &mut writer) {
            writer.write(&m.topic, &m.data, m.log_time_ns)?;
        }
        let now_ns = m.log_time_ns;
        let outputs = match &mut edge {
            Some(edge) => rerun_on(edge, topic, &m, &mut stats),
            None => Vec::new(),
        };
        if is_input(topic) {
            raw.put(&m.topic, m.data).await?;
            stats.published += 1;
        }
        publish_edge(
            outputs,
            robot,
            now_ns,
            &mut raw,
            writer.as_mut(),
            &mut stats,
        )
        .await?;
        if let Some(writer) = &mut writer {
            // Readable up to the last second, as the recorder's files are.
            if last_flush.elapsed() >= Duration::from_secs(1) {
                writer.flush()?;
                last_flush = std::time::Instant::now();
            }
        }
    }
    if let Some(edge) = &mut edge {
        // What the sequencers still held at the end of the recording.
        let now_ns = first_ns.map_or(0, |t0| t0 + (stats.duration_s * 1e9) as u64);
        let outputs = edge.finish()?;
        publish_edge(
            outputs,
            robot,
            now_ns,
            &mut raw,
            writer.as_mut(),
            &mut stats,
        )
        .await?;
        let rerun = edge.stats();
        stats.followed = Some(Followed::new(follow, rerun));
        stats.node_refused = Some(rerun.node_refused);
    }
    bar.set_position(messages.bytes_read());
    bar.finish_and_clear();
    if let Some(writer) = writer {
        let recorded = writer.finish()?;
        stats.recorded_messages = Some(recorded.messages);
    }
    Ok(stats)
}

/// The edge re-run: the live services' machines with their default timing, following the
/// recorded steps of the services in `follow`.
fn rerun(robot: &RobotId, spec: GridSpec, follow: Follow) -> Rerun {
    let field = FieldMachine::new(
        FieldNode::new(robot.clone(), spec, FieldParams::default()),
        FieldTiming::default(),
    );
    let planner = PlannerMachine::new(PlannerNode::new(robot.clone()), PlannerTiming::default());
    Rerun::new(field, planner, follow)
}

/// Publishes what the re-run edge produced (and records it, with `--record`).
async fn publish_edge(
    outputs: Vec<KeyedPayload>,
    robot: &RobotId,
    now_ns: u64,
    raw: &mut Raw<'_>,
    mut writer: Option<&mut McapWriter>,
    stats: &mut ReplayStats,
) -> Result<()> {
    for (topic, payload) in outputs {
        let key = topic.key(robot);
        if let Some(writer) = writer.as_deref_mut() {
            writer.write(&key, &payload, now_ns)?;
        }
        raw.put(&key, payload).await?;
        stats.edge_published += 1;
    }
    Ok(())
}

/// The topic of `m` when it is an input of `robot` to replay, or (with `steps`) one of its
/// services' steps, which the re-run follows.
fn replayed_topic(m: &Recorded, robot: &RobotId, steps: bool) -> Option<Topic> {
    if foxglove::is_foxglove_topic(&m.topic) || m.message_encoding != "cbor" {
        return None;
    }
    let parsed = keys::parse(&m.topic)?;
    let topic = parsed.topic()?;
    let step = steps && matches!(topic, Topic::FieldSteps | Topic::PlanSteps);
    (parsed.robot_id == *robot && (is_input(topic) || step)).then_some(topic)
}
