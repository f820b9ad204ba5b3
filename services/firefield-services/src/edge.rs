//! The edge services: field and planner.

use std::sync::Arc;

use firefield_bus::{Bus, Clock, Subscriber};
use firefield_core::field::FieldParams;
use firefield_core::grid::GridSpec;
use firefield_nodes::field::{FieldInput, FieldNode, FieldOutput};
use firefield_nodes::grids::{GridChange, SharedGrid};
use firefield_nodes::planner::{PlannerInput, PlannerNode, PlannerOutput};
use firefield_nodes::sequence::{Sequenced, Sequencer};
use firefield_proto::keys::{Service, Topic};
use firefield_proto::msg::{
    FieldConfig, Fires, Goal, Grid, GridUpdate, HotClusters, OperatorFire, Path, PointCloud, Pose,
    Status, Stop,
};
use firefield_proto::updates::{Encoded, WindowEncoder};

use crate::persist::{Saver, StateDir};
use crate::{ServiceError, Shutdown};

/// How often the field service publishes its unchanged outputs again: the fires, and each grid
/// in full or, when it is not due in full ([`REPUBLISH_BYTES_PER_S`]), as its heartbeat.
pub const REPUBLISH_PERIOD: std::time::Duration = std::time::Duration::from_secs(2);

/// The periodic republish of an unchanged grid in full sends at most this many bytes a second
/// on average for each grid: a grid is sent again once it is `bytes / REPUBLISH_BYTES_PER_S`
/// old, and never more often than [`REPUBLISH_PERIOD`]. The paper's 200 × 200 grids (40 kB and
/// 160 kB) still go every 2 s; a 2000 × 2000 map's occupancy (4 MB) every 4 s and its heat flux
/// (16 MB) every 16 s: every 2 s, the two would be 10 MB/s of repetition on the edge's links.
/// In between, at every [`REPUBLISH_PERIOD`], a grid large enough for windowed updates sends
/// its heartbeat on its `_update` key ([`WindowEncoder::heartbeat`], one cell): a subscriber
/// holding the grid knows it is current (the planner takes a grid not heard of for its
/// `max_grid_age` as a field gone silent: `GridSubscriber::heard_at`), and one that missed an
/// update knows it is behind and asks for the full grid.
pub const REPUBLISH_BYTES_PER_S: f64 = 1_000_000.0;

/// How long an unchanged grid of `bytes` waits to be republished in full.
fn republish_interval(bytes: usize) -> std::time::Duration {
    REPUBLISH_PERIOD.max(std::time::Duration::from_secs_f64(
        bytes as f64 / REPUBLISH_BYTES_PER_S,
    ))
}

/// The field service's start-up settings (its parameters then change live on `config/field`).
#[derive(Debug, Clone)]
pub struct FieldOptions {
    pub spec: GridSpec,
    pub params: FieldParams,
    /// Where the fire map is kept across restarts (`fire_map.json`), if anywhere.
    pub state_dir: Option<StateDir>,
}

/// The name of the field service's state file.
pub const FIRE_MAP_STATE: &str = "fire_map";
/// The name of the planner's state file.
pub const GOAL_STATE: &str = "goal";

/// The planner service's settings.
#[derive(Debug, Clone)]
pub struct PlannerOptions {
    /// How often the current path is sent again while the robot follows it: the robot's
    /// watchdog stops the robot when no path has come for its `stale_plan_s`.
    pub refresh: std::time::Duration,
    /// The planner does not plan on an occupancy grid the field service last confirmed longer
    /// ago than this (it sends its grid, or the grid's heartbeat, at least every
    /// [`REPUBLISH_PERIOD`]); it reports `link_lost`.
    pub max_grid_age: std::time::Duration,
    /// Where the current goal is kept across restarts (`goal.json`), if anywhere.
    pub state_dir: Option<StateDir>,
}

impl Default for PlannerOptions {
    /// The path every 250 ms; grids at most 5 s old; nothing kept on disk.
    fn default() -> Self {
        Self {
            refresh: std::time::Duration::from_millis(250),
            max_grid_age: std::time::Duration::from_secs(5),
            state_dir: None,
        }
    }
}

/// An input the sequencer has held for this long (wall clock) is released anyway: a stream
/// whose inputs are on their way must not stop the service (see [`Sequencer`]).
pub const MAX_HOLD: std::time::Duration = std::time::Duration::from_secs(2);

/// When more inputs than this that change the field are due at once, the field service is
/// behind (keeping up, one LiDAR scan and one frame's clusters come due together): it folds
/// them all in and updates once, instead of once per input, and so catches up.
const MERGE_ABOVE: usize = 4;

/// Inputs in the order of their stamps, each with the instant it arrived.
type Ordered<T> = Sequencer<(tokio::time::Instant, T)>;

/// Pushes `input` into `seq` on its stream at its stamp, noting when it arrived.
fn hold<T: Sequenced>(seq: &mut Ordered<T>, input: T) {
    seq.push(
        input.stream(),
        input.stamp_ns(),
        (tokio::time::Instant::now(), input),
    );
}

/// When the input next in order has been held for [`MAX_HOLD`].
fn overdue<T>(seq: &Ordered<T>) -> Option<tokio::time::Instant> {
    seq.peek().map(|(at, _)| *at + MAX_HOLD)
}

/// Waits until `at`, or for ever.
async fn sleep_until(at: Option<tokio::time::Instant>) {
    match at {
        Some(at) => tokio::time::sleep_until(at).await,
        None => std::future::pending().await,
    }
}

/// The field service: LiDAR, hot clusters, pose, operator fires and live config in; occupancy,
/// heat flux and fires out whenever they change.
///
/// A grid whose change fits a window much smaller than the grid goes out as a
/// [`GridUpdate`] on its `_update` key (see [`firefield_proto::updates`]), the full grid then
/// only becoming its key's late-joiner answer; every other grid, and the periodic republish,
/// go in full.
///
/// Inputs are taken one at a time in the order of their stamps (a [`Sequencer`]), each at its
/// own stamp, and the field is updated after each one that changes it; outputs carry the stamp
/// of the input they were computed on.
pub async fn run_field(
    bus: Bus,
    clock: Arc<dyn Clock>,
    options: FieldOptions,
    mut shutdown: Shutdown,
) -> Result<(), ServiceError> {
    let _alive = bus.alive(Service::Field).await?;
    let mut lidar = bus.subscribe::<PointCloud>(Topic::Lidar, 8).await?;
    let mut hot = bus.subscribe::<HotClusters>(Topic::HotClusters, 16).await?;
    // Every pose is kept: an input is computed with the pose at its stamp.
    let mut pose = bus.subscribe::<Pose>(Topic::Pose, 64).await?;
    let mut operator = bus
        .subscribe::<OperatorFire>(Topic::OperatorFires, 32)
        .await?;
    let mut config = bus.subscribe::<FieldConfig>(Topic::FieldConfig, 4).await?;
    let occupancy = bus.publisher::<Grid>(Topic::Occupancy, true).await?;
    let heat_flux = bus.publisher::<Grid>(Topic::HeatFlux, true).await?;
    // Updates are not state: a late joiner gets the full grid from its key's queryable.
    let occupancy_update = bus
        .publisher::<GridUpdate>(Topic::OccupancyUpdate, false)
        .await?;
    let heat_flux_update = bus
        .publisher::<GridUpdate>(Topic::HeatFluxUpdate, false)
        .await?;
    let obstacles = bus.publisher::<Grid>(Topic::Obstacles, true).await?;
    let obstacles_update = bus
        .publisher::<GridUpdate>(Topic::ObstaclesUpdate, false)
        .await?;
    let fires = bus.publisher::<Fires>(Topic::Fires, true).await?;
    let mut node = FieldNode::new(bus.robot_id().clone(), options.spec, options.params);
    let robot = bus.robot_id().to_string();
    let saver = options
        .state_dir
        .as_ref()
        .map(|state| restore_fire_map(state, &robot, &mut node));
    let mut seq: Ordered<FieldInput> = FieldInput::sequencer();
    let _start_config = take_config(&bus, clock.as_ref(), &mut config, &mut seq, &options).await?;
    tracing::info!(robot = %bus.robot_id(), cells = options.spec.len(), "field service up");
    let outputs = FieldPublishers {
        occupancy: &occupancy,
        heat_flux: &heat_flux,
        occupancy_update: &occupancy_update,
        heat_flux_update: &heat_flux_update,
        obstacles: &obstacles,
        obstacles_update: &obstacles_update,
        fires: &fires,
        saver: saver.as_ref(),
        robot: &robot,
    };
    // The last outputs, published again every REPUBLISH_PERIOD (a large grid in full within
    // its byte budget, else as its heartbeat): a subscriber that missed both the change and the
    // late-joiner answer (a link coming up, a slow reply) still gets the map.
    let mut last = LastOutputs::default();
    let mut republish = tokio::time::interval(REPUBLISH_PERIOD);
    republish.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut due: Vec<FieldInput> = Vec::new();
    let mut stopping = false;
    loop {
        tokio::select! {
            () = shutdown.wait() => stopping = true,
            _ = republish.tick() => {
                last.republish(&outputs).await?;
                continue;
            }
            () = sleep_until(overdue(&seq)) => {
                if let Some((_, input)) = seq.flush() { due.push(input); }
            }
            Some(m) = lidar.recv() => hold(&mut seq, FieldInput::Lidar(m)),
            Some(m) = hot.recv() => hold(&mut seq, FieldInput::HotClusters(m)),
            Some(m) = pose.recv() => hold(&mut seq, FieldInput::Pose(m)),
            Some(m) = operator.recv() => hold(&mut seq, FieldInput::OperatorFire(m)),
            Some(m) = config.recv() => hold(&mut seq, FieldInput::Config(m)),
        }
        // Everything else waiting, then whatever is due, in order.
        while let Some(m) = pose.try_recv() {
            hold(&mut seq, FieldInput::Pose(m));
        }
        while let Some(m) = lidar.try_recv() {
            hold(&mut seq, FieldInput::Lidar(m));
        }
        while let Some(m) = hot.try_recv() {
            hold(&mut seq, FieldInput::HotClusters(m));
        }
        due.extend(std::iter::from_fn(|| seq.pop()).map(|(_, input)| input));
        if stopping {
            // What is still held waits for nothing more: it is computed and published.
            due.extend(std::iter::from_fn(|| seq.flush()).map(|(_, input)| input));
        }
        last.run(&mut node, &mut due, &outputs).await?;
        if stopping {
            break;
        }
        // Zenoh's channels and puts do not count against tokio's budget: without this, a
        // service with inputs always waiting would keep its worker thread from the others.
        tokio::task::yield_now().await;
    }
    if let Some(saver) = saver {
        saver.close().await;
    }
    tracing::info!("field service stopped");
    Ok(())
}

/// Where the field service's outputs go.
struct FieldPublishers<'a> {
    occupancy: &'a firefield_bus::Publisher<Grid>,
    heat_flux: &'a firefield_bus::Publisher<Grid>,
    occupancy_update: &'a firefield_bus::Publisher<GridUpdate>,
    heat_flux_update: &'a firefield_bus::Publisher<GridUpdate>,
    obstacles: &'a firefield_bus::Publisher<Grid>,
    obstacles_update: &'a firefield_bus::Publisher<GridUpdate>,
    fires: &'a firefield_bus::Publisher<Fires>,
    saver: Option<&'a Saver>,
    robot: &'a str,
}

/// The field service's last outputs (the grids' with how the next one goes).
#[derive(Default)]
struct LastOutputs {
    occupancy: LastGrid,
    heat_flux: LastGrid,
    obstacles: LastGrid,
    fires: Option<Fires>,
}

/// One grid's last output: the node's grid (patched in place by its next update) and how the
/// next one goes.
#[derive(Default)]
struct LastGrid {
    encoder: WindowEncoder,
    grid: Option<SharedGrid>,
    /// When the grid last went in full (a change or a republish).
    sent_full_at: Option<tokio::time::Instant>,
}

/// Sends the node's new grid as the encoder says from its changed window: in full on `full`,
/// or as the update of that window on `updates`, the grid then becoming `full`'s late-joiner
/// answer (set before the update goes, so that whoever sees the update and asks gets the grid
/// it gives, or a later one). That answer is encoded only when asked for: the work of an
/// update is its window's, not the map's. (A late joiner that asks while the node patches the
/// next state gets that state, and then refuses its update, whose base it skipped: it holds
/// the grid that update gives.)
async fn send_grid(
    last: &mut LastGrid,
    change: GridChange,
    full: &firefield_bus::Publisher<Grid>,
    updates: &firefield_bus::Publisher<GridUpdate>,
) -> Result<(), ServiceError> {
    let encoded = last.encoder.encode(&change.grid.read(), change.changed);
    last.grid = Some(change.grid.clone());
    match encoded {
        Encoded::Full => {
            put_full(full, &change.grid).await?;
            last.sent_full_at = Some(tokio::time::Instant::now());
        }
        Encoded::Update(update) => {
            let grid = change.grid;
            full.set_latest_lazy(move || Some(grid.snapshot()));
            updates.put(&update).await?;
        }
    }
    Ok(())
}

/// Puts `grid` in full on `full`; its late-joiner answer is then encoded from the shared grid
/// when asked, not kept encoded (at 2000 × 2000 the heat flux's payload alone is 16 MB).
async fn put_full(
    full: &firefield_bus::Publisher<Grid>,
    grid: &SharedGrid,
) -> Result<(), ServiceError> {
    // Encoded under the read lock, which is let go before the put: no 16 MB copy of the grid.
    let payload = full.encode(&grid.read())?;
    full.put_payload(payload).await?;
    let grid = grid.clone();
    full.set_latest_lazy(move || Some(grid.snapshot()));
    Ok(())
}

impl LastOutputs {
    /// Hands the inputs that are due to the node one at a time, updating the field after each
    /// that changes it (or once after all of them when the service is behind), and publishes
    /// what changed.
    async fn run(
        &mut self,
        node: &mut FieldNode,
        due: &mut Vec<FieldInput>,
        to: &FieldPublishers<'_>,
    ) -> Result<(), ServiceError> {
        let changing = due
            .iter()
            .filter(|i| !matches!(i, FieldInput::Pose(_)))
            .count();
        let merge = changing > MERGE_ABOVE;
        if merge {
            tracing::warn!(
                inputs = changing,
                "field service behind: folding the inputs due into one update"
            );
        }
        let mut stamp = None;
        for input in due.drain(..) {
            let what = match &input {
                FieldInput::Config(_) => "field config refused",
                FieldInput::OperatorFire(_) => "operator fire refused",
                FieldInput::Pose(_) => "pose dropped",
                FieldInput::Lidar(_) => "lidar dropped",
                FieldInput::HotClusters(_) => "hot clusters dropped",
            };
            if let Err(e) = node.apply(&input) {
                tracing::warn!(error = %e, "{what}");
            }
            stamp = Some(input.stamp_ns());
            if !merge && node.is_dirty() {
                self.update(node, input.stamp_ns(), to).await?;
            }
        }
        if let (true, Some(stamp)) = (merge && node.is_dirty(), stamp) {
            self.update(node, stamp, to).await?;
        }
        Ok(())
    }

    /// Updates the field at `stamp_ns` and publishes what changed.
    async fn update(
        &mut self,
        node: &mut FieldNode,
        stamp_ns: u64,
        to: &FieldPublishers<'_>,
    ) -> Result<(), ServiceError> {
        let FieldOutput {
            occupancy,
            heat_flux,
            obstacles,
            fires,
        } = match node.update(stamp_ns) {
            Ok(out) => out,
            Err(e) => {
                tracing::warn!(error = %e, "field update failed");
                return Ok(());
            }
        };
        // Heat flux first: the planner takes it for the exposure of the plan the grid triggers.
        if let Some(h) = heat_flux {
            send_grid(&mut self.heat_flux, h, to.heat_flux, to.heat_flux_update).await?;
        }
        // The obstacles before the occupancy too: an escape planned on the grid needs them.
        if let Some(o) = obstacles {
            send_grid(&mut self.obstacles, o, to.obstacles, to.obstacles_update).await?;
        }
        if let Some(f) = fires {
            if let Some(saver) = to.saver {
                saver.save(to.robot, Some(node.fire_map()));
            }
            to.fires.put(&f).await?;
            self.fires = Some(f);
        }
        if let Some(o) = occupancy {
            send_grid(&mut self.occupancy, o, to.occupancy, to.occupancy_update).await?;
        }
        Ok(())
    }

    /// The last outputs again: this resynchronises a subscriber that missed an update. Each
    /// grid goes in full once it has not for its [`republish_interval`], and as its heartbeat
    /// otherwise.
    async fn republish(&mut self, to: &FieldPublishers<'_>) -> Result<(), ServiceError> {
        self.heat_flux
            .republish(to.heat_flux, to.heat_flux_update)
            .await?;
        self.obstacles
            .republish(to.obstacles, to.obstacles_update)
            .await?;
        if let Some(f) = &self.fires {
            to.fires.put(f).await?;
        }
        self.occupancy
            .republish(to.occupancy, to.occupancy_update)
            .await
    }
}

impl LastGrid {
    /// The grid again: in full on `full` when due, else its heartbeat on `updates` (in full
    /// when it has none: a small grid, or a stamp that may name another state).
    async fn republish(
        &mut self,
        full: &firefield_bus::Publisher<Grid>,
        updates: &firefield_bus::Publisher<GridUpdate>,
    ) -> Result<(), ServiceError> {
        let Some(grid) = &self.grid else {
            return Ok(());
        };
        let interval = republish_interval(grid.read().data.len());
        // A tick early by a scheduling hiccup does not wait a whole period more.
        let slack = std::time::Duration::from_millis(100);
        let due = self
            .sent_full_at
            .is_none_or(|at| at.elapsed() + slack >= interval);
        let heartbeat = if due {
            None
        } else {
            self.encoder.heartbeat(&grid.read())
        };
        if let Some(beat) = heartbeat {
            updates.put(&beat).await?;
        } else {
            put_full(full, grid).await?;
            self.sent_full_at = Some(tokio::time::Instant::now());
        }
        Ok(())
    }
}

/// A config already on the key (an operator's, the mission's) wins over the start-up
/// parameters. Without one, the start-up parameters are published and kept for late joiners,
/// so an operator tool knows them (and changes them on the same key): the publisher returned
/// must live as long as the service. Either way the config goes in order with the other inputs,
/// as a re-run of a recording takes it.
async fn take_config(
    bus: &Bus,
    clock: &dyn Clock,
    config: &mut Subscriber<FieldConfig>,
    seq: &mut Ordered<FieldInput>,
    options: &FieldOptions,
) -> Result<Option<firefield_bus::Publisher<FieldConfig>>, ServiceError> {
    let mut configured = false;
    while let Some(m) = config.try_recv() {
        configured = true;
        hold(seq, FieldInput::Config(m));
    }
    Ok(if configured {
        None
    } else {
        let publisher = bus
            .publisher::<FieldConfig>(Topic::FieldConfig, true)
            .await?;
        let start = start_config_message(bus.robot_id(), clock.now_ns(), &options.params);
        publisher.put(&start).await?;
        hold(seq, FieldInput::Config(start));
        Some(publisher)
    })
}

/// Loads the saved fire map into `node`; returns the writer of the next ones.
fn restore_fire_map(state: &StateDir, robot: &str, node: &mut FieldNode) -> Saver {
    match state.load::<firefield_core::firemap::FireMap>(FIRE_MAP_STATE, robot) {
        Ok(Some(map)) => {
            tracing::info!(fires = map.fires().len(), "fire map restored");
            node.restore_fire_map(map);
        }
        Ok(None) => {}
        Err(e) => tracing::warn!(error = %e, "saved fire map not used"),
    }
    Saver::spawn(state, FIRE_MAP_STATE)
}

/// `config/field` for the field service's start-up parameters (β: the planner's default).
fn start_config_message(
    robot: &firefield_proto::RobotId,
    now_ns: u64,
    params: &FieldParams,
) -> FieldConfig {
    let header = firefield_proto::msg::Header::map(now_ns, robot);
    FieldConfig {
        stamp_ns: header.stamp_ns,
        frame_id: header.frame_id,
        robot_id: header.robot_id,
        caution: params.caution().value(),
        beta: firefield_core::plan::DEFAULT_BETA,
        h_robot_m: params.h_robot_m(),
        robot_radius_m: params.robot_radius_m(),
    }
}

/// The planner's timer: the current path again, or `link_lost` when the grids have stopped.
fn on_tick(
    node: &mut PlannerNode,
    now: u64,
    last_grid_at: Option<tokio::time::Instant>,
    options: &PlannerOptions,
) -> PlannerOutput {
    match last_grid_at.map(|at| at.elapsed()) {
        Some(age) if age > options.max_grid_age => node.on_inputs_stale(
            now,
            &format!(
                "no occupancy grid from the field service for {:.1} s (limit {:.1} s)",
                age.as_secs_f64(),
                options.max_grid_age.as_secs_f64()
            ),
        ),
        _ => PlannerOutput {
            path: node.refresh(now),
            status: None,
        },
    }
}

/// Publishes what the planner produced.
async fn publish(
    out: PlannerOutput,
    paths: &firefield_bus::Publisher<Path>,
    statuses: &firefield_bus::Publisher<Status>,
) -> Result<(), ServiceError> {
    if let Some(p) = out.path {
        paths.put(&p).await?;
    }
    if let Some(s) = out.status {
        tracing::info!(goal = %s.goal_id, state = s.state.as_str(), message = %s.message, "plan status");
        statuses.put(&s).await?;
    }
    Ok(())
}

/// The planner service: goals, occupancy, heat flux, obstacles, pose, stop and config in; path and status
/// out.
pub async fn run_planner(
    bus: Bus,
    clock: Arc<dyn Clock>,
    options: PlannerOptions,
    mut shutdown: Shutdown,
) -> Result<(), ServiceError> {
    let _alive = bus.alive(Service::Planner).await?;
    let mut goals = bus.subscribe::<Goal>(Topic::Goal, 8).await?;
    // Full grids and their windowed updates, assembled; an update that does not apply is
    // dropped (and counted), the last grid kept until the next full one.
    let mut occupancy = bus.subscribe_grid(Topic::Occupancy, 1).await?;
    let mut heat_flux = bus.subscribe_grid(Topic::HeatFlux, 1).await?;
    let mut obstacles = bus.subscribe_grid(Topic::Obstacles, 1).await?;
    // Every pose is kept: a grid is planned from the pose at its stamp.
    let mut pose = bus.subscribe::<Pose>(Topic::Pose, 64).await?;
    let mut stop = bus.subscribe::<Stop>(Topic::Stop, 8).await?;
    let mut config = bus.subscribe::<FieldConfig>(Topic::FieldConfig, 4).await?;
    let paths = bus.publisher::<Path>(Topic::Path, true).await?;
    let statuses = bus.publisher::<Status>(Topic::Status, true).await?;
    let mut node = PlannerNode::new(bus.robot_id().clone());
    let robot = bus.robot_id().to_string();
    let saver = match &options.state_dir {
        Some(state) => {
            match state.load::<Goal>(GOAL_STATE, &robot) {
                Ok(Some(goal)) => {
                    tracing::info!(goal = %goal.goal_id, "goal restored");
                    let out = node.on_goal(clock.now_ns(), goal);
                    publish(out, &paths, &statuses).await?;
                }
                Ok(None) => {}
                Err(e) => tracing::warn!(error = %e, "saved goal not used"),
            }
            Some(Saver::spawn(state, GOAL_STATE))
        }
        None => None,
    };
    let mut saved_goal = node.goal().map(|g| g.goal_id.clone());
    let mut refresh = tokio::time::interval(options.refresh);
    refresh.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut seq: Ordered<PlannerInput> = PlannerInput::sequencer();
    let mut due: Vec<PlannerInput> = Vec::new();
    tracing::info!(robot = %bus.robot_id(), "planner service up");
    let mut stopping = false;
    loop {
        // Each event is an output of the planner's own timer, or an input to put in order.
        let (now_out, input) = tokio::select! {
            () = shutdown.wait() => {
                stopping = true;
                (None, None)
            }
            _ = refresh.tick() => {
                // The occupancy's last full grid, update or heartbeat (the field's republish).
                let heard = occupancy.heard_at(&robot).map(tokio::time::Instant::from_std);
                (Some(on_tick(&mut node, clock.now_ns(), heard, &options)), None)
            }
            () = sleep_until(overdue(&seq)) => {
                if let Some((_, input)) = seq.flush() { due.push(input); }
                (None, None)
            }
            Some(g) = goals.recv() => (None, Some(PlannerInput::Goal(g))),
            Some(grid) = occupancy.recv() => {
                // The field's periodic republish of the grid planned on: nothing new.
                (None, (!node.is_current_grid(&grid)).then_some(PlannerInput::Occupancy(grid)))
            }
            Some(h) = heat_flux.recv() => (None, Some(PlannerInput::HeatFlux(h))),
            Some(o) = obstacles.recv() => (None, Some(PlannerInput::Obstacles(o))),
            Some(p) = pose.recv() => (None, Some(PlannerInput::Pose(p))),
            Some(s) = stop.recv() => (None, Some(PlannerInput::Stop(s))),
            Some(c) = config.recv() => (None, Some(PlannerInput::Config(c))),
        };
        if let Some(out) = now_out {
            publish(out, &paths, &statuses).await?;
        }
        for input in input.into_iter().chain(std::iter::from_fn(|| {
            pose.try_recv().map(PlannerInput::Pose)
        })) {
            hold(&mut seq, input);
        }
        due.extend(std::iter::from_fn(|| seq.pop()).map(|(_, input)| input));
        if stopping {
            // What is still held waits for nothing more: it is planned and published.
            due.extend(std::iter::from_fn(|| seq.flush()).map(|(_, input)| input));
        }
        for input in due.drain(..) {
            let what = dropped(&input);
            match node.step(input) {
                Ok(out) => publish(out, &paths, &statuses).await?,
                Err(e) => tracing::warn!(error = %e, "{what}"),
            }
            let goal = node.goal();
            if goal.map(|g| &g.goal_id) != saved_goal.as_ref() {
                saved_goal = goal.map(|g| g.goal_id.clone());
                if let Some(saver) = &saver {
                    saver.save(&robot, goal);
                }
            }
        }
        if stopping {
            break;
        }
        // As the field service does: let the worker thread's other tasks run.
        tokio::task::yield_now().await;
    }
    if let Some(saver) = saver {
        saver.close().await;
    }
    tracing::info!("planner service stopped");
    Ok(())
}

/// What the planner's log says of an input it refused.
fn dropped(input: &PlannerInput) -> &'static str {
    match input {
        PlannerInput::Occupancy(_) => "occupancy dropped",
        PlannerInput::HeatFlux(_) => "heat flux dropped",
        PlannerInput::Obstacles(_) => "obstacles dropped",
        _ => "planner input dropped",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn a_large_grid_is_republished_in_full_within_the_byte_budget() {
        // The paper's 200 × 200 grids: every period.
        assert_eq!(republish_interval(160_000), REPUBLISH_PERIOD);
        assert_eq!(republish_interval(40_000), REPUBLISH_PERIOD);
        assert_eq!(republish_interval(0), REPUBLISH_PERIOD);
        // 2000 × 2000 at 1 MB/s: the heat flux's 16 MB, the occupancy's 4 MB.
        assert_eq!(republish_interval(16_000_000), Duration::from_secs(16));
        assert_eq!(republish_interval(4_000_000), Duration::from_secs(4));
        // The average rate of repetition never exceeds the budget (nor one grid a period).
        for bytes in [1_000, 2_000_000, 2_000_001, 7_777_777, 100_000_000] {
            let interval = republish_interval(bytes).as_secs_f64();
            assert!(bytes as f64 / interval <= REPUBLISH_BYTES_PER_S * (1.0 + 1e-12));
            assert!(interval >= REPUBLISH_PERIOD.as_secs_f64());
        }
    }
}
