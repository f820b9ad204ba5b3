//! The edge services: field and planner.

use std::sync::Arc;

use firefield_bus::{Bus, Clock, Publisher, Subscriber};
use firefield_core::field::FieldParams;
use firefield_core::grid::GridSpec;
use firefield_nodes::edge::{
    FieldMachine, FieldTiming, Out, PlannerMachine, PlannerTiming, Stepped,
};
use firefield_nodes::field::{FieldInput, FieldNode};
use firefield_nodes::planner::{PlannerInput, PlannerNode, PlannerOutput};
use firefield_nodes::wire_grid::SharedGrid;
use firefield_proto::keys::{Service, Topic, topic};
use firefield_proto::msg::{FieldConfig, Fires, Goal, Grid, GridUpdate, Path, Status, Step};

use crate::persist::{Saver, StateDir};
use crate::{ServiceError, Shutdown};

/// A service's machine is stepped at least this often (wall clock), to run its timers: on a
/// simulated clock the wall-clock wait until a deadline is only an estimate.
const MAX_WAIT: std::time::Duration = std::time::Duration::from_millis(50);

/// Waits until the machine's `deadline` (on `clock`), at most [`MAX_WAIT`].
async fn wait_for(clock: &dyn Clock, deadline: Option<u64>) {
    let wait = deadline.map_or(MAX_WAIT, |at| {
        MAX_WAIT.min(std::time::Duration::from_nanos(
            at.saturating_sub(clock.now_ns()),
        ))
    });
    tokio::time::sleep(wait).await;
}

fn ns(d: std::time::Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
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
    /// [`FieldTiming::republish_period_ns`]); it reports `link_lost`.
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

/// The field service: LiDAR, hot clusters, pose, operator fires and live config in; occupancy,
/// heat flux, obstacles and fires out whenever they change. The service is the shell of a
/// [`FieldMachine`]: it hands the machine what arrived and publishes what the machine says,
/// and each step on `field/steps` (see [`firefield_nodes::edge`]).
///
/// A grid whose change fits a window much smaller than the grid goes out as a
/// [`GridUpdate`] on its `_update` key (see [`firefield_proto::updates`]), the full grid then
/// only becoming its key's late-joiner answer, encoded when asked for: the work of an update is
/// its window's, not the map's.
pub async fn run_field(
    bus: Bus,
    clock: Arc<dyn Clock>,
    options: FieldOptions,
    shutdown: Shutdown,
) -> Result<(), ServiceError> {
    run_field_seeded(bus, clock, options, None, shutdown).await
}

/// [`run_field`], its fire map seeded with `seed` (the robot's last `field/fires`, as the edge
/// that served it before published it) when no saved map is restored: an edge taking a robot
/// over (docs/protocol.md, "Several command posts").
pub(crate) async fn run_field_seeded(
    bus: Bus,
    clock: Arc<dyn Clock>,
    options: FieldOptions,
    seed: Option<Fires>,
    mut shutdown: Shutdown,
) -> Result<(), ServiceError> {
    let _alive = bus.alive(Service::Field).await?;
    let mut lidar = bus.subscribe(topic::LIDAR, 8).await?;
    let mut hot = bus.subscribe(topic::HOT_CLUSTERS, 16).await?;
    // Every pose is kept: an input is computed with the pose at its stamp.
    let mut pose = bus.subscribe(topic::POSE, 64).await?;
    let mut operator = bus.subscribe(topic::OPERATOR_FIRES, 32).await?;
    let mut config = bus.subscribe(topic::FIELD_CONFIG, 4).await?;
    // The fleet's fires this robot does not see (from the edge's fleet service, if it runs).
    let mut fleet = bus.subscribe(topic::FLEET_FIRES, 4).await?;
    let to = FieldPublishers {
        occupancy: bus.publisher(topic::OCCUPANCY, true).await?,
        heat_flux: bus.publisher(topic::HEAT_FLUX, true).await?,
        obstacles: bus.publisher(topic::OBSTACLES, true).await?,
        // Updates are not state: a late joiner gets the full grid from its key's queryable.
        occupancy_update: bus.publisher(topic::OCCUPANCY_UPDATE, false).await?,
        heat_flux_update: bus.publisher(topic::HEAT_FLUX_UPDATE, false).await?,
        obstacles_update: bus.publisher(topic::OBSTACLES_UPDATE, false).await?,
        fires: bus.publisher(topic::FIRES, true).await?,
        steps: bus.publisher(topic::FIELD_STEPS, false).await?,
    };
    let node = FieldNode::new(bus.robot_id().clone(), options.spec, options.params);
    let mut machine = FieldMachine::new(node, FieldTiming::default());
    let robot = bus.robot_id().to_string();
    let saver = options
        .state_dir
        .as_ref()
        .map(|state| restore_fire_map(state, &robot, machine.node_mut()));
    if let Some(seed) = seed.filter(|_| machine.node().fire_map().fires().is_empty()) {
        tracing::info!(robot = %robot, fires = seed.fires.len(), "fire map taken over");
        machine.node_mut().seed_fire_map(&seed);
    }
    let mut saved: Option<Fires> = None;
    let mut arrived: Vec<FieldInput> = Vec::new();
    let _start_config =
        take_config(&bus, clock.as_ref(), &mut config, &mut arrived, &options).await?;
    tracing::info!(robot = %bus.robot_id(), cells = options.spec.len(), "field service up");
    let mut stopping = false;
    loop {
        if arrived.is_empty() {
            tokio::select! {
                () = shutdown.wait() => stopping = true,
                () = wait_for(clock.as_ref(), machine.deadline()) => {}
                Some(m) = lidar.recv() => arrived.push(FieldInput::Lidar(m)),
                Some(m) = hot.recv() => arrived.push(FieldInput::HotClusters(m)),
                Some(m) = pose.recv() => arrived.push(FieldInput::Pose(m)),
                Some(m) = operator.recv() => arrived.push(FieldInput::OperatorFire(m)),
                Some(m) = config.recv() => arrived.push(FieldInput::Config(m)),
                Some(m) = fleet.recv() => arrived.push(FieldInput::FleetFires(m)),
            }
        }
        // Everything else waiting goes in the same step.
        arrived.extend(std::iter::from_fn(|| pose.try_recv()).map(FieldInput::Pose));
        arrived.extend(std::iter::from_fn(|| lidar.try_recv()).map(FieldInput::Lidar));
        arrived.extend(std::iter::from_fn(|| hot.try_recv()).map(FieldInput::HotClusters));
        let stepped = machine.step(clock.now_ns(), std::mem::take(&mut arrived), stopping);
        if stepped.merged > 0 {
            tracing::warn!(
                inputs = stepped.merged,
                "field service behind: folding the inputs due into one update"
            );
        }
        let fires_changed = to.publish(stepped, &mut saved).await?;
        if let (true, Some(saver)) = (fires_changed, &saver) {
            saver.save(&robot, Some(machine.node().fire_map()));
        }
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
struct FieldPublishers {
    occupancy: Publisher<Grid>,
    heat_flux: Publisher<Grid>,
    obstacles: Publisher<Grid>,
    occupancy_update: Publisher<GridUpdate>,
    heat_flux_update: Publisher<GridUpdate>,
    obstacles_update: Publisher<GridUpdate>,
    fires: Publisher<Fires>,
    steps: Publisher<Step>,
}

impl FieldPublishers {
    fn grid(&self, topic: Topic) -> Option<&Publisher<Grid>> {
        match topic {
            Topic::Occupancy => Some(&self.occupancy),
            Topic::HeatFlux => Some(&self.heat_flux),
            Topic::Obstacles => Some(&self.obstacles),
            _ => None,
        }
    }

    fn update(&self, topic: Topic) -> Option<&Publisher<GridUpdate>> {
        match topic {
            Topic::OccupancyUpdate => Some(&self.occupancy_update),
            Topic::HeatFluxUpdate => Some(&self.heat_flux_update),
            Topic::ObstaclesUpdate => Some(&self.obstacles_update),
            _ => None,
        }
    }

    /// Publishes a step's outputs, then the step; logs what the machine refused. Whether the
    /// fires differ from the last ones `saved` (and so are to be saved).
    async fn publish(
        &self,
        stepped: Stepped,
        saved: &mut Option<Fires>,
    ) -> Result<bool, ServiceError> {
        let Stepped {
            outputs,
            step,
            refused,
            ..
        } = stepped;
        for (what, e) in refused {
            tracing::warn!(error = %e, "{what}");
        }
        let mut fires_changed = false;
        for out in outputs {
            match out {
                Out::Grid { topic, grid } => {
                    if let Some(full) = self.grid(topic) {
                        put_full(full, &grid).await?;
                    }
                }
                Out::Update {
                    topic,
                    update,
                    latest,
                } => {
                    // The grid the update gives is the full key's answer before the update
                    // goes, so that whoever sees the update and asks gets that grid or a
                    // later one. (A late joiner that asks while the node patches the next
                    // state gets that state, and then refuses its update, whose base it
                    // skipped: it holds the grid that update gives.)
                    if let (Some(grid), Some(full)) =
                        (latest, topic.updated_grid().and_then(|t| self.grid(t)))
                    {
                        full.set_latest_lazy(move || Some(grid.snapshot()));
                    }
                    if let Some(updates) = self.update(topic) {
                        updates.put(&update).await?;
                    }
                }
                Out::Fires(f) => {
                    if saved.as_ref() != Some(&f) {
                        fires_changed = true;
                        *saved = Some(f.clone());
                    }
                    self.fires.put(&f).await?;
                }
                Out::Path(_) | Out::Status(_) => {}
            }
        }
        if let Some(step) = step {
            self.steps.put(&step).await?;
        }
        Ok(fires_changed)
    }
}

/// Puts `grid` in full on `full`; its late-joiner answer is then encoded from the shared grid
/// when asked, not kept encoded (at 2000 × 2000 the heat flux's payload alone is 16 MB).
async fn put_full(full: &Publisher<Grid>, grid: &SharedGrid) -> Result<(), ServiceError> {
    // Encoded under the read lock, which is let go before the put: no 16 MB copy of the grid.
    let payload = full.encode(&grid.read())?;
    full.put_payload(payload).await?;
    let grid = grid.clone();
    full.set_latest_lazy(move || Some(grid.snapshot()));
    Ok(())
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
    arrived: &mut Vec<FieldInput>,
    options: &FieldOptions,
) -> Result<Option<Publisher<FieldConfig>>, ServiceError> {
    let mut configured = false;
    while let Some(m) = config.try_recv() {
        configured = true;
        arrived.push(FieldInput::Config(m));
    }
    Ok(if configured {
        None
    } else {
        let publisher = bus.publisher(topic::FIELD_CONFIG, true).await?;
        let start = start_config_message(bus.robot_id(), clock.now_ns(), &options.params);
        publisher.put(&start).await?;
        arrived.push(FieldInput::Config(start));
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

/// Publishes what the planner machine produced, then its step.
async fn publish(
    stepped: Stepped,
    paths: &Publisher<Path>,
    statuses: &Publisher<Status>,
    steps: Option<&Publisher<Step>>,
) -> Result<(), ServiceError> {
    for (what, e) in stepped.refused {
        tracing::warn!(error = %e, "{what}");
    }
    for out in stepped.outputs {
        match out {
            Out::Path(p) => paths.put(&p).await?,
            Out::Status(s) => {
                tracing::info!(goal = %s.goal_id, state = s.state.as_str(), message = %s.message, "plan status");
                statuses.put(&s).await?;
            }
            Out::Grid { .. } | Out::Update { .. } | Out::Fires(_) => {}
        }
    }
    if let (Some(step), Some(steps)) = (stepped.step, steps) {
        steps.put(&step).await?;
    }
    Ok(())
}

/// A planner output as a step's outputs.
fn as_stepped(out: PlannerOutput) -> Stepped {
    let mut stepped = Stepped::default();
    stepped.outputs.extend(out.path.map(Out::Path));
    stepped.outputs.extend(out.status.map(Out::Status));
    stepped
}

/// The planner service: goals, occupancy, heat flux, obstacles, pose, stop and config in; path
/// and status out. The service is the shell of a [`PlannerMachine`], its steps on `plan/steps`.
pub async fn run_planner(
    bus: Bus,
    clock: Arc<dyn Clock>,
    options: PlannerOptions,
    mut shutdown: Shutdown,
) -> Result<(), ServiceError> {
    let _alive = bus.alive(Service::Planner).await?;
    let mut goals = bus.subscribe(topic::GOAL, 8).await?;
    // Full grids and their windowed updates, assembled; an update that does not apply is
    // dropped (and counted), the last grid kept until the next full one.
    let mut occupancy = bus.subscribe_grid(topic::OCCUPANCY, 1).await?;
    let mut heat_flux = bus.subscribe_grid(topic::HEAT_FLUX, 1).await?;
    let mut obstacles = bus.subscribe_grid(topic::OBSTACLES, 1).await?;
    // Every pose is kept: a grid is planned from the pose at its stamp.
    let mut pose = bus.subscribe(topic::POSE, 64).await?;
    let mut stop = bus.subscribe(topic::STOP, 8).await?;
    let mut config = bus.subscribe(topic::FIELD_CONFIG, 4).await?;
    let paths = bus.publisher(topic::PATH, true).await?;
    let statuses = bus.publisher(topic::STATUS, true).await?;
    let steps = bus.publisher(topic::PLAN_STEPS, false).await?;
    let timing = PlannerTiming {
        refresh_ns: ns(options.refresh),
        max_grid_age_ns: ns(options.max_grid_age),
        ..PlannerTiming::default()
    };
    let mut machine = PlannerMachine::new(PlannerNode::new(bus.robot_id().clone()), timing);
    let robot = bus.robot_id().to_string();
    let saver = match &options.state_dir {
        Some(state) => {
            match state.load::<Goal>(GOAL_STATE, &robot) {
                Ok(Some(goal)) => {
                    tracing::info!(goal = %goal.goal_id, "goal restored");
                    let out = machine.node_mut().on_goal(clock.now_ns(), goal);
                    publish(as_stepped(out), &paths, &statuses, None).await?;
                }
                Ok(None) => {}
                Err(e) => tracing::warn!(error = %e, "saved goal not used"),
            }
            Some(Saver::spawn(state, GOAL_STATE))
        }
        None => None,
    };
    let mut saved_goal = machine.node().goal().map(|g| g.goal_id.clone());
    // When the occupancy was last heard of, as the subscriber saw it and on the clock.
    let mut heard: Option<std::time::Instant> = None;
    let mut heard_ns: Option<u64> = None;
    let mut arrived: Vec<PlannerInput> = Vec::new();
    tracing::info!(robot = %bus.robot_id(), "planner service up");
    let mut stopping = false;
    loop {
        tokio::select! {
            () = shutdown.wait() => stopping = true,
            () = wait_for(clock.as_ref(), machine.deadline()) => {}
            Some(g) = goals.recv() => arrived.push(PlannerInput::Goal(g)),
            Some(grid) = occupancy.recv() => arrived.push(PlannerInput::Occupancy(grid)),
            Some(h) = heat_flux.recv() => arrived.push(PlannerInput::HeatFlux(h)),
            Some(o) = obstacles.recv() => arrived.push(PlannerInput::Obstacles(o)),
            Some(p) = pose.recv() => arrived.push(PlannerInput::Pose(p)),
            Some(s) = stop.recv() => arrived.push(PlannerInput::Stop(s)),
            Some(c) = config.recv() => arrived.push(PlannerInput::Config(c)),
        }
        arrived.extend(std::iter::from_fn(|| pose.try_recv()).map(PlannerInput::Pose));
        let now = clock.now_ns();
        // The occupancy's last full grid, update or heartbeat (the field's republish).
        let last = occupancy.heard_at(&robot);
        if last.is_some() && last != heard {
            heard = last;
            heard_ns = Some(now);
        }
        let stepped = machine.step(now, std::mem::take(&mut arrived), heard_ns, stopping);
        publish(stepped, &paths, &statuses, Some(&steps)).await?;
        let goal = machine.node().goal();
        if goal.map(|g| &g.goal_id) != saved_goal.as_ref() {
            saved_goal = goal.map(|g| g.goal_id.clone());
            if let Some(saver) = &saver {
                saver.save(&robot, goal);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_planner_options_default_to_the_machines_timing() {
        let planner = PlannerOptions::default();
        assert_eq!(ns(planner.refresh), PlannerTiming::default().refresh_ns);
        assert_eq!(
            ns(planner.max_grid_age),
            PlannerTiming::default().max_grid_age_ns
        );
    }
}
