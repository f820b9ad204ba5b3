//! `firefield replay`: a recorded mission's inputs back onto Zenoh with their original timing,
//! and (`--run-edge`) the field and planner re-run on them, deterministically.

use std::collections::HashMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use firefield_bus::Bus;
use firefield_bus::zenoh;
use firefield_core::field::FieldParams;
use firefield_core::grid::GridSpec;
use firefield_nodes::convert::grid_spec;
use firefield_nodes::field::{FieldInput, FieldNode, FieldOutput};
use firefield_nodes::planner::{PlannerInput, PlannerNode, PlannerOutput};
use firefield_nodes::sequence::{Sequenced, Sequencer};
use firefield_proto::keys::{self, Topic};
use firefield_proto::msg::{FieldConfig, Goal, Grid, Pose, Stop};
use firefield_proto::updates::{Encoded, GridEncoder};
use firefield_proto::{Message, RobotId};
use firefield_record::{McapWriter, Recorded, foxglove};

use super::services::NetArgs;
use crate::output::Outcome;

#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// The recording (an MCAP file written by `firefield record` or `demo --record`).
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
    /// With --run-edge: record the replayed inputs and the edge's outputs to this MCAP file.
    #[arg(long, requires = "run_edge", value_name = "OUT.mcap")]
    record: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

/// The keys replayed: what the edge services take in (the robot's sensors and pose,
/// perception's output, the operator's goals, stops, fires and field config). The edge's own
/// outputs (`field/occupancy`, `field/heat_flux`, `field/obstacles` and their `_update` keys,
/// `field/fires`,
/// `plan/path`, `plan/status`) are not, so that the edge re-run on the inputs publishes its
/// own.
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
    )
}

/// How long replay waits for a subscriber on the robot's pose before starting anyway.
const WAIT_FOR_SUBSCRIBERS: Duration = Duration::from_secs(5);

/// The first robot with a firefield key in `file` (or `robot`), and the geometry of that
/// robot's first occupancy grid (the field's map; `config/field` does not carry it).
fn survey(file: &Path, robot: Option<&RobotId>) -> Result<(Option<RobotId>, Option<GridSpec>)> {
    let mut found: Option<RobotId> = robot.cloned();
    for m in firefield_record::messages(file)? {
        let Ok(m) = m else { break };
        let Some(parsed) = keys::parse(&m.topic) else {
            continue;
        };
        if found.is_none() {
            found = Some(parsed.robot_id.clone());
        }
        if Some(&parsed.robot_id) == found.as_ref() && parsed.topic() == Some(Topic::Occupancy) {
            if let Ok(grid) = firefield_proto::decode::<Grid>(&m.data) {
                if let Ok(spec) = grid_spec(&grid) {
                    return Ok((found, Some(spec)));
                }
            }
        }
    }
    Ok((found, None))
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
}

pub fn run(a: &ReplayArgs) -> Result<Outcome> {
    let speed = if a.max_speed {
        None
    } else {
        Some(a.speed.unwrap_or(1.0))
    };
    // Fails with the reason when the file is missing or not MCAP, before any network.
    let info = firefield_record::info(&a.file)?;
    if info.message_count == 0 {
        if let Some(reason) = &info.truncated {
            bail!("cannot read {}: {reason}", a.file.display());
        }
    }
    let (first, spec) = survey(&a.file, None)?;
    let first = first
        .with_context(|| format!("{} holds no firefield message to replay", a.file.display()))?;
    // `--robot-id` picks another robot of the file.
    let config = a.net.config(first.as_str())?;
    let robot = config.robot_id.clone();
    let spec = if robot == first {
        spec
    } else {
        survey(&a.file, Some(&robot))?.1
    };
    let spec = match spec {
        Some(spec) => spec,
        None => default_spec()?,
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let stats = runtime.block_on(async {
        firefield_bus::init_tracing();
        let bus = Bus::open(&config).await?;
        let result = replay(a, &bus, &robot, spec, speed).await;
        bus.close().await;
        result
    })?;
    Outcome::new(&stats, a.json)
}

/// Raw publishers, one per key, putting the recorded bytes as they were.
struct Raw<'a> {
    session: &'a zenoh::Session,
    publishers: HashMap<String, zenoh::pubsub::Publisher<'static>>,
}

impl Raw<'_> {
    async fn put(&mut self, key: &str, payload: Vec<u8>) -> Result<()> {
        if !self.publishers.contains_key(key) {
            let publisher = self
                .session
                .declare_publisher(key.to_owned())
                .encoding(zenoh::bytes::Encoding::APPLICATION_CBOR)
                // A replay loses nothing: a full link waits instead of dropping the sample.
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .await
                .map_err(|e| anyhow::anyhow!("cannot declare a publisher on {key}: {e}"))?;
            self.publishers.insert(key.to_owned(), publisher);
        }
        if let Some(publisher) = self.publishers.get(key) {
            publisher
                .put(payload)
                .await
                .map_err(|e| anyhow::anyhow!("cannot put on {key}: {e}"))?;
        }
        Ok(())
    }
}

async fn replay(
    a: &ReplayArgs,
    bus: &Bus,
    robot: &RobotId,
    spec: GridSpec,
    speed: Option<f64>,
) -> Result<ReplayStats> {
    let mut raw = Raw {
        session: bus.session(),
        publishers: HashMap::new(),
    };
    if !a.run_edge {
        // Give the remote edge services a moment to subscribe, so that the first messages are
        // not lost to a subscription still on its way.
        let probe = bus.publisher::<Pose>(Topic::Pose, false).await?;
        if tokio::time::timeout(WAIT_FOR_SUBSCRIBERS, probe.wait_for_subscribers())
            .await
            .is_err()
        {
            tracing::warn!(
                "nobody subscribes to {}: replaying anyway",
                Topic::Pose.key(robot)
            );
        }
    }
    let mut writer = match &a.record {
        Some(path) => Some(McapWriter::create(path)?),
        None => None,
    };
    let mut edge = a.run_edge.then(|| Edge::new(robot.clone(), spec));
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
        let Some(topic) = replayed_topic(&m, robot) else {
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
        if let Some(writer) = &mut writer {
            writer.write(&m.topic, &m.data, m.log_time_ns)?;
        }
        let now_ns = m.log_time_ns;
        let outputs = match &mut edge {
            Some(edge) => match edge.on_input(topic, &m.data) {
                Ok(outputs) => outputs,
                Err(e) => {
                    stats.refused += 1;
                    tracing::warn!(key = %m.topic, error = %e, "recorded input refused");
                    Vec::new()
                }
            },
            None => Vec::new(),
        };
        raw.put(&m.topic, m.data).await?;
        stats.published += 1;
        publish_edge(outputs, now_ns, &mut raw, writer.as_mut(), &mut stats).await?;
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
        publish_edge(outputs, now_ns, &mut raw, writer.as_mut(), &mut stats).await?;
    }
    bar.set_position(messages.bytes_read());
    bar.finish_and_clear();
    if let Some(writer) = writer {
        let recorded = writer.finish()?;
        stats.recorded_messages = Some(recorded.messages);
    }
    Ok(stats)
}

/// Publishes what the re-run edge produced (and records it, with `--record`).
async fn publish_edge(
    outputs: Outputs,
    now_ns: u64,
    raw: &mut Raw<'_>,
    mut writer: Option<&mut McapWriter>,
    stats: &mut ReplayStats,
) -> Result<()> {
    for (key, payload) in outputs {
        if let Some(writer) = writer.as_deref_mut() {
            writer.write(&key, &payload, now_ns)?;
        }
        raw.put(&key, payload).await?;
        stats.edge_published += 1;
    }
    Ok(())
}

/// The topic of `m` when it is an input of `robot` to replay.
fn replayed_topic(m: &Recorded, robot: &RobotId) -> Option<Topic> {
    if foxglove::is_foxglove_topic(&m.topic) || m.message_encoding != "cbor" {
        return None;
    }
    let parsed = keys::parse(&m.topic)?;
    let topic = parsed.topic()?;
    (parsed.robot_id == *robot && is_input(topic)).then_some(topic)
}

/// Field and planner as pure nodes, fed the recorded inputs through the sequencers the live
/// services use ([`FieldInput`], [`PlannerInput`]), each input at its own stamp: the same
/// inputs give the same outputs, bit for bit, at any speed, and the same as the live services
/// gave (see the README's MCAP section for when that holds).
struct Edge {
    field: FieldNode,
    planner: PlannerNode,
    field_inputs: Sequencer<FieldInput>,
    planner_inputs: Sequencer<PlannerInput>,
    /// The grids sent, full or as windowed updates, as the live field service sends them.
    occupancy: GridEncoder,
    heat_flux: GridEncoder,
    obstacles: GridEncoder,
    robot: RobotId,
}

type Outputs = Vec<(String, Vec<u8>)>;

impl Edge {
    fn new(robot: RobotId, spec: GridSpec) -> Self {
        Self {
            field: FieldNode::new(robot.clone(), spec, FieldParams::default()),
            planner: PlannerNode::new(robot.clone()),
            field_inputs: FieldInput::sequencer(),
            planner_inputs: PlannerInput::sequencer(),
            occupancy: GridEncoder::default(),
            heat_flux: GridEncoder::default(),
            obstacles: GridEncoder::default(),
            robot,
        }
    }

    /// Hands one recorded input to the sequencers of the nodes that take it, runs the nodes
    /// on what is due, and returns what they publish.
    fn on_input(&mut self, topic: Topic, payload: &[u8]) -> Result<Outputs> {
        match topic {
            Topic::Pose => {
                let pose: Pose = decoded(payload)?;
                FieldInput::Pose(pose.clone()).push_into(&mut self.field_inputs);
                PlannerInput::Pose(pose).push_into(&mut self.planner_inputs);
            }
            Topic::Lidar => FieldInput::Lidar(decoded(payload)?).push_into(&mut self.field_inputs),
            Topic::HotClusters => {
                FieldInput::HotClusters(decoded(payload)?).push_into(&mut self.field_inputs);
            }
            Topic::OperatorFires => {
                FieldInput::OperatorFire(decoded(payload)?).push_into(&mut self.field_inputs);
            }
            Topic::FieldConfig => {
                let config: FieldConfig = decoded(payload)?;
                FieldInput::Config(config.clone()).push_into(&mut self.field_inputs);
                PlannerInput::Config(config).push_into(&mut self.planner_inputs);
            }
            Topic::Goal => {
                PlannerInput::Goal(decoded::<Goal>(payload)?).push_into(&mut self.planner_inputs);
            }
            Topic::Stop => {
                PlannerInput::Stop(decoded::<Stop>(payload)?).push_into(&mut self.planner_inputs);
            }
            _ => {}
        }
        self.run(false)
    }

    /// The end of the recording: everything still held, in order.
    fn finish(&mut self) -> Result<Outputs> {
        self.run(true)
    }

    /// Runs the nodes on their inputs that are due (all of them when `flush`), in the order
    /// the services publish: heat flux, fires, occupancy, then the plan.
    fn run(&mut self, flush: bool) -> Result<Outputs> {
        let mut out = Outputs::new();
        let mut refused = None;
        loop {
            let next = if flush {
                self.field_inputs.flush()
            } else {
                self.field_inputs.pop()
            };
            let Some(input) = next else { break };
            match self.field.step(&input) {
                Ok(field) => self.field_outputs(field, &mut out)?,
                Err(e) => refused = Some(e),
            }
        }
        loop {
            let next = if flush {
                self.planner_inputs.flush()
            } else {
                self.planner_inputs.pop()
            };
            let Some(input) = next else { break };
            match self.planner.step(input) {
                Ok(planned) => self.plan_outputs(planned, &mut out)?,
                Err(e) => refused = Some(e),
            }
        }
        match refused {
            // The outputs of the other inputs are published all the same.
            Some(e) if out.is_empty() => Err(e.into()),
            Some(e) => {
                tracing::warn!(error = %e, "recorded input refused");
                Ok(out)
            }
            None => Ok(out),
        }
    }

    /// The field's outputs, published; its grids go on to the planner as the live planner
    /// receives them.
    fn field_outputs(&mut self, field: FieldOutput, out: &mut Outputs) -> Result<()> {
        let FieldOutput {
            occupancy,
            heat_flux,
            obstacles,
            fires,
        } = field;
        if let Some(h) = heat_flux.map(|h| h.snapshot()) {
            out.push(encoded_grid(
                &mut self.heat_flux,
                Topic::HeatFlux,
                &self.robot,
                h.clone(),
            )?);
            PlannerInput::HeatFlux(h).push_into(&mut self.planner_inputs);
        }
        if let Some(o) = obstacles.map(|o| o.snapshot()) {
            out.push(encoded_grid(
                &mut self.obstacles,
                Topic::Obstacles,
                &self.robot,
                o.clone(),
            )?);
            PlannerInput::Obstacles(o).push_into(&mut self.planner_inputs);
        }
        if let Some(f) = fires {
            out.push(encoded(Topic::Fires, &self.robot, &f)?);
        }
        if let Some(o) = occupancy.map(|o| o.snapshot()) {
            out.push(encoded_grid(
                &mut self.occupancy,
                Topic::Occupancy,
                &self.robot,
                o.clone(),
            )?);
            PlannerInput::Occupancy(o).push_into(&mut self.planner_inputs);
        }
        Ok(())
    }

    fn plan_outputs(&self, planned: PlannerOutput, out: &mut Outputs) -> Result<()> {
        if let Some(p) = planned.path {
            out.push(encoded(Topic::Path, &self.robot, &p)?);
        }
        if let Some(s) = planned.status {
            out.push(encoded(Topic::Status, &self.robot, &s)?);
        }
        Ok(())
    }
}

fn decoded<T: serde::de::DeserializeOwned + firefield_proto::Validate>(
    payload: &[u8],
) -> Result<T> {
    Ok(firefield_proto::decode(payload)?)
}

/// A grid as the live field service sends it: in full on its key, or as the update of its
/// changed window on the `_update` key (the planner takes the grid either way, as the live
/// planner assembles it).
fn encoded_grid(
    encoder: &mut GridEncoder,
    topic: Topic,
    robot: &RobotId,
    grid: Grid,
) -> Result<(String, Vec<u8>)> {
    match (encoder.encode(grid), encoder.last()) {
        (Encoded::Update(update), _) => {
            let topic = topic.update_topic().unwrap_or(topic);
            encoded(topic, robot, &update)
        }
        (Encoded::Full, Some(grid)) => encoded(topic, robot, grid),
        (Encoded::Full, None) => bail!("no grid to send on {topic}"),
    }
}

fn encoded<T: Message + serde::Serialize>(
    topic: Topic,
    robot: &RobotId,
    msg: &T,
) -> Result<(String, Vec<u8>)> {
    Ok((topic.key(robot), firefield_proto::encode(msg)?))
}
