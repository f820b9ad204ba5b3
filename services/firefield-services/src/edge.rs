//! The edge services: field and planner.

use std::sync::Arc;

use firefield_bus::{Bus, Clock, Subscriber};
use firefield_core::field::FieldParams;
use firefield_core::grid::GridSpec;
use firefield_nodes::field::{FieldNode, FieldOutput};
use firefield_nodes::planner::{PlannerNode, PlannerOutput};
use firefield_proto::keys::{Service, Topic};
use firefield_proto::msg::{
    FieldConfig, Fires, Goal, Grid, HotClusters, OperatorFire, Path, PointCloud, Pose, Status, Stop,
};

use crate::persist::{Saver, StateDir};
use crate::{ServiceError, Shutdown};

/// How often the field service publishes its unchanged outputs again.
pub const REPUBLISH_PERIOD: std::time::Duration = std::time::Duration::from_secs(2);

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
    /// The planner does not plan on an occupancy grid received longer ago than this (the field
    /// service sends its grid at least every [`REPUBLISH_PERIOD`]); it reports `link_lost`.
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

/// Takes every sample waiting on `sub` (without waiting), newest last.
fn drain<T: firefield_proto::Message>(sub: &mut Subscriber<T>) -> Vec<T> {
    std::iter::from_fn(|| sub.try_recv()).collect()
}

/// The field service: LiDAR, hot clusters, pose, operator fires and live config in; occupancy,
/// heat flux and fires out whenever they change.
pub async fn run_field(
    bus: Bus,
    clock: Arc<dyn Clock>,
    options: FieldOptions,
    mut shutdown: Shutdown,
) -> Result<(), ServiceError> {
    let _alive = bus.alive(Service::Field).await?;
    let mut lidar = bus.subscribe::<PointCloud>(Topic::Lidar, 4).await?;
    let mut hot = bus.subscribe::<HotClusters>(Topic::HotClusters, 8).await?;
    let mut pose = bus.subscribe::<Pose>(Topic::Pose, 1).await?;
    let mut operator = bus
        .subscribe::<OperatorFire>(Topic::OperatorFires, 32)
        .await?;
    let mut config = bus.subscribe::<FieldConfig>(Topic::FieldConfig, 4).await?;
    let occupancy = bus.publisher::<Grid>(Topic::Occupancy, true).await?;
    let heat_flux = bus.publisher::<Grid>(Topic::HeatFlux, true).await?;
    let fires = bus.publisher::<Fires>(Topic::Fires, true).await?;
    let mut node = FieldNode::new(bus.robot_id().clone(), options.spec, options.params);
    let robot = bus.robot_id().to_string();
    let saver = options
        .state_dir
        .as_ref()
        .map(|state| restore_fire_map(state, &robot, &mut node));
    let _start_config = take_config(&bus, clock.as_ref(), &mut config, &mut node, &options).await?;
    tracing::info!(robot = %bus.robot_id(), cells = options.spec.len(), "field service up");
    // The last outputs, published again every REPUBLISH_PERIOD: a subscriber that missed both
    // the change and the late-joiner answer (a link coming up, a slow reply) still gets the map.
    let mut last: (Option<Grid>, Option<Grid>, Option<Fires>) = (None, None, None);
    let mut republish = tokio::time::interval(REPUBLISH_PERIOD);
    republish.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        // Wait for any input, then take everything else that is waiting, then update once.
        tokio::select! {
            () = shutdown.wait() => break,
            _ = republish.tick() => {
                if let Some(h) = &last.1 { heat_flux.put(h).await?; }
                if let Some(f) = &last.2 { fires.put(f).await?; }
                if let Some(o) = &last.0 { occupancy.put(o).await?; }
                continue;
            }
            Some(m) = lidar.recv() => { let _ = node.on_lidar(&m).map_err(|e| tracing::warn!(error = %e, "lidar dropped")); }
            Some(m) = hot.recv() => { let _ = node.on_hot_clusters(clock.now_ns(), &m).map_err(|e| tracing::warn!(error = %e, "hot clusters dropped")); }
            Some(m) = pose.recv() => node.on_pose(&m),
            Some(m) = operator.recv() => { let _ = node.on_operator_fire(clock.now_ns(), &m).map_err(|e| tracing::warn!(error = %e, "operator fire refused")); }
            Some(m) = config.recv() => {
                let before = node.params();
                let _ = node.on_config(&m).map_err(|e| tracing::warn!(error = %e, "field config refused"));
                // The same parameters again (its own start-up config coming back): nothing to do.
                if node.params() == before { continue; }
            }
        }
        for m in drain(&mut pose) {
            node.on_pose(&m);
        }
        for m in drain(&mut lidar) {
            let _ = node
                .on_lidar(&m)
                .map_err(|e| tracing::warn!(error = %e, "lidar dropped"));
        }
        for m in drain(&mut hot) {
            let _ = node
                .on_hot_clusters(clock.now_ns(), &m)
                .map_err(|e| tracing::warn!(error = %e, "hot clusters dropped"));
        }
        let out = match node.update(clock.now_ns()) {
            Ok(out) => out,
            Err(e) => {
                tracing::warn!(error = %e, "field update failed");
                continue;
            }
        };
        let FieldOutput {
            occupancy: o,
            heat_flux: h,
            fires: f,
        } = out;
        // Heat flux first: the planner reads it for the exposure of the plan the grid triggers.
        if let Some(h) = h {
            heat_flux.put(&h).await?;
            last.1 = Some(h);
        }
        if let Some(f) = f {
            if let Some(saver) = &saver {
                saver.save(&robot, Some(node.fire_map()));
            }
            fires.put(&f).await?;
            last.2 = Some(f);
        }
        if let Some(o) = o {
            occupancy.put(&o).await?;
            last.0 = Some(o);
        }
    }
    if let Some(saver) = saver {
        saver.close().await;
    }
    tracing::info!("field service stopped");
    Ok(())
}

/// A config already on the key (an operator's, the mission's) wins over the start-up
/// parameters. Without one, the start-up parameters are published and kept for late joiners,
/// so an operator tool knows them (and changes them on the same key): the publisher returned
/// must live as long as the service.
async fn take_config(
    bus: &Bus,
    clock: &dyn Clock,
    config: &mut Subscriber<FieldConfig>,
    node: &mut FieldNode,
    options: &FieldOptions,
) -> Result<Option<firefield_bus::Publisher<FieldConfig>>, ServiceError> {
    let mut configured = false;
    while let Some(m) = config.try_recv() {
        configured = true;
        let _ = node
            .on_config(&m)
            .map_err(|e| tracing::warn!(error = %e, "field config refused"));
    }
    Ok(if configured {
        None
    } else {
        let publisher = bus
            .publisher::<FieldConfig>(Topic::FieldConfig, true)
            .await?;
        publisher
            .put(&start_config_message(
                bus.robot_id(),
                clock.now_ns(),
                &options.params,
            ))
            .await?;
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

/// The planner service: goals, occupancy, heat flux, pose, stop and config in; path and status
/// out.
pub async fn run_planner(
    bus: Bus,
    clock: Arc<dyn Clock>,
    options: PlannerOptions,
    mut shutdown: Shutdown,
) -> Result<(), ServiceError> {
    let _alive = bus.alive(Service::Planner).await?;
    let mut goals = bus.subscribe::<Goal>(Topic::Goal, 8).await?;
    let mut occupancy = bus.subscribe::<Grid>(Topic::Occupancy, 1).await?;
    let mut heat_flux = bus.subscribe::<Grid>(Topic::HeatFlux, 1).await?;
    let mut pose = bus.subscribe::<Pose>(Topic::Pose, 1).await?;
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
    let mut last_grid_at: Option<tokio::time::Instant> = None;
    let mut refresh = tokio::time::interval(options.refresh);
    refresh.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tracing::info!(robot = %bus.robot_id(), "planner service up");
    loop {
        let out = tokio::select! {
            () = shutdown.wait() => break,
            _ = refresh.tick() => {
                let now = clock.now_ns();
                match last_grid_at.map(|at| at.elapsed()) {
                    Some(age) if age > options.max_grid_age => node.on_inputs_stale(
                        now,
                        &format!(
                            "no occupancy grid from the field service for {:.1} s (limit {:.1} s)",
                            age.as_secs_f64(),
                            options.max_grid_age.as_secs_f64()
                        ),
                    ),
                    _ => PlannerOutput { path: node.refresh(now), status: None },
                }
            }
            Some(g) = goals.recv() => node.on_goal(clock.now_ns(), g),
            Some(grid) = occupancy.recv() => {
                last_grid_at = Some(tokio::time::Instant::now());
                for h in drain(&mut heat_flux) {
                    let _ = node.on_heat_flux(&h).map_err(|e| tracing::warn!(error = %e, "heat flux dropped"));
                }
                match node.on_occupancy(clock.now_ns(), &grid) {
                    Ok(out) => out,
                    Err(e) => { tracing::warn!(error = %e, "occupancy dropped"); PlannerOutput::default() }
                }
            }
            Some(h) = heat_flux.recv() => {
                let _ = node.on_heat_flux(&h).map_err(|e| tracing::warn!(error = %e, "heat flux dropped"));
                PlannerOutput::default()
            }
            Some(p) = pose.recv() => node.on_pose(clock.now_ns(), &p),
            Some(s) = stop.recv() => node.on_stop(clock.now_ns(), &s),
            Some(c) = config.recv() => node.on_config(clock.now_ns(), &c),
        };
        publish(out, &paths, &statuses).await?;
        let goal = node.goal();
        if goal.map(|g| &g.goal_id) != saved_goal.as_ref() {
            saved_goal = goal.map(|g| g.goal_id.clone());
            if let Some(saver) = &saver {
                saver.save(&robot, goal);
            }
        }
    }
    if let Some(saver) = saver {
        saver.close().await;
    }
    tracing::info!("planner service stopped");
    Ok(())
}
