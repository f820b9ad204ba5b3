//! The demo: sim, perception, field and planner in one process, each on its own Zenoh session
//! (connected over loopback TCP), on a shared simulated clock running faster than real time. It
//! drives the robot to the scenario's goal and summarises the mission.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use firefield_bus::{Bus, BusConfig, Clock, GridSubscriber, SimClock, Subscriber};
use firefield_core::grid::GridSpec;
use firefield_nodes::convert::grid_spec;
use firefield_nodes::perception::PerceptionParams;
use firefield_proto::keys::topic;
use firefield_proto::msg::{Fires, Path, PlanState, Status};
use firefield_sim::Scenario;
use nalgebra::Point2;
use serde::Serialize;

use crate::robot::{Pace, SimOptions, TrajectorySample, run_perception, run_sim};
use crate::{FieldOptions, PlannerOptions, ServiceError, ShutdownHandle, run_field, run_planner};

/// How the demo runs.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// Simulated seconds per real second.
    pub speedup: f64,
    /// Give up after this much real time.
    pub timeout: Duration,
    /// Start of the simulated clock, ns since the Unix epoch.
    pub start_ns: u64,
    /// Record every sample of the mission to this MCAP file.
    pub record: Option<std::path::PathBuf>,
    /// Run the loop through the ROS 2 face (docs/ros2.md): the simulated Spot publishes ROS 2
    /// sensors and TF, the robot side takes them, the edge's face publishes the maps, fires
    /// and plan, and takes `/goal_pose`.
    pub ros2: Option<crate::Ros2Options>,
    /// Where the demo's router listens besides its own loopback port (e.g. `tcp/127.0.0.1:7447`
    /// for RViz2 on rmw_zenoh).
    pub listen: Vec<String>,
    /// Serve the mission to the Foxglove app on this address (docs/foxglove.md).
    pub foxglove: Option<std::net::SocketAddr>,
}

/// The operator console of an interactive demo: the gateway, serving on `listener`.
pub struct Console {
    /// Where the gateway serves HTTP (bound by the caller, so it can report the port).
    pub listener: tokio::net::TcpListener,
    pub options: firefield_gateway::GatewayOptions,
}

impl std::fmt::Debug for Console {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Console")
            .field("listener", &self.listener.local_addr().ok())
            .field("options", &self.options)
            .finish()
    }
}

impl Default for DemoOptions {
    fn default() -> Self {
        Self {
            speedup: 10.0,
            timeout: Duration::from_secs(120),
            start_ns: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)),
            record: None,
            ros2: None,
            listen: Vec::new(),
            foxglove: None,
        }
    }
}

/// An estimated fire at the end of the mission.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FireSummary {
    pub x_m: f64,
    pub y_m: f64,
    pub radius_m: f64,
    pub power_w: f64,
    pub safe_distance_m: f64,
}

/// What the demo prints.
#[derive(Debug, Clone, Serialize)]
pub struct DemoSummary {
    pub scenario: String,
    pub reached_goal: bool,
    /// The last plan status.
    pub final_state: Option<String>,
    pub sim_time_s: f64,
    /// Length of the trajectory the robot walked, m.
    pub path_length_m: f64,
    /// Closest approach to a fire device (lit or not), m.
    pub min_fire_distance_m: Option<f64>,
    /// Peak of the estimated heat-flux field along the executed trajectory, W/m².
    pub max_heat_flux_w_m2: f64,
    /// Peak of the simulator's true heat flux received along it, W/m².
    pub max_true_heat_flux_w_m2: f64,
    /// ∫ q dt of the estimated field along the executed trajectory, J/m².
    pub heat_dose_j_m2: f64,
    /// ∫ q dt of the true flux the robot received, J/m².
    pub true_heat_dose_j_m2: f64,
    /// Times the plan for the goal changed after the first one.
    pub replans: usize,
    pub q_danger_w_m2: f64,
    pub fires: Vec<FireSummary>,
    /// A fleet's mission: each robot's own summary (the fields above are then the fleet's:
    /// every robot reached its goal, the closest approach and peaks of all, the sums of all).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub robots: Vec<crate::fleet_demo::RobotSummary>,
    #[serde(skip)]
    pub trajectory: Vec<Point2<f64>>,
    #[serde(skip)]
    pub last_path: Vec<Point2<f64>>,
    #[serde(skip)]
    pub occupancy: Option<(GridSpec, Vec<f32>)>,
    #[serde(skip)]
    pub heat_flux: Option<(GridSpec, Vec<f32>)>,
}

pub(crate) struct Timed<T> {
    stamp_ns: u64,
    value: T,
}

/// The demo's view of the mission, as an operator tool would watch it.
pub(crate) struct Observer {
    statuses: Subscriber<Status>,
    paths: Subscriber<Path>,
    /// Full grids and their windowed updates, assembled.
    fluxes: GridSubscriber,
    occupancies: GridSubscriber,
    fires: Subscriber<Fires>,
    /// The robot's walk as the simulator records it.
    trajectory: Arc<Mutex<Vec<TrajectorySample>>>,
    /// The modelled flux at each sample of the walk judged so far: that of the grid in effect at
    /// its stamp (the last one stamped no later; the first grid for samples before it).
    estimated: Vec<Option<f64>>,
    /// The heat-flux grid in effect: the latest one.
    flux: Option<Timed<(GridSpec, Vec<f32>)>>,
    last_fires: Option<Fires>,
    last_occupancy: Option<(GridSpec, Vec<f32>)>,
    final_state: Option<PlanState>,
    path_count: usize,
    last_path: Vec<Point2<f64>>,
}

impl Observer {
    pub(crate) async fn new(
        hub: &Bus,
        trajectory: Arc<Mutex<Vec<TrajectorySample>>>,
    ) -> Result<Self, ServiceError> {
        Ok(Self {
            statuses: hub.subscribe(topic::STATUS, 64).await?,
            paths: hub.subscribe(topic::PATH, 64).await?,
            fluxes: hub.subscribe_grid(topic::HEAT_FLUX, 64).await?,
            occupancies: hub.subscribe_grid(topic::OCCUPANCY, 4).await?,
            fires: hub.subscribe(topic::FIRES, 16).await?,
            trajectory,
            estimated: Vec::new(),
            flux: None,
            last_fires: None,
            last_occupancy: None,
            final_state: None,
            path_count: 0,
            last_path: Vec::new(),
        })
    }

    /// Watches until the goal is reached or refused, the simulated time is over, the real
    /// time runs out, or `until` completes. Without a goal it follows every goal's status and
    /// stops only on `until` or the times.
    pub(crate) async fn watch(
        &mut self,
        goal_id: Option<&str>,
        clock: &SimClock,
        end_ns: u64,
        timeout: Duration,
        until: impl std::future::Future<Output = ()>,
    ) {
        let deadline = tokio::time::Instant::now() + timeout;
        let until = until;
        tokio::pin!(until);
        let mut check = tokio::time::interval(Duration::from_millis(20));
        loop {
            tokio::select! {
                () = tokio::time::sleep_until(deadline) => break,
                () = &mut until => break,
                Some(s) = self.statuses.recv() => {
                    if goal_id.is_none_or(|g| g == s.goal_id) {
                        self.final_state = Some(s.state);
                        let done = matches!(s.state, PlanState::Reached | PlanState::NoPath | PlanState::GoalInHazard);
                        if done && goal_id.is_some() {
                            break;
                        }
                    }
                }
                Some(p) = self.paths.recv() => {
                    if goal_id.is_none_or(|g| g == p.goal_id) {
                        self.path_count += 1;
                        self.last_path = p.poses.iter().copied().map(Point2::from).collect();
                    }
                }
                Some(g) = self.fluxes.recv() => self.on_heat_flux(&g),
                Some(g) = self.occupancies.recv() => {
                    if let (Ok(s), Ok(v)) = (grid_spec(&g), g.occupancy_f32(0.0)) {
                        self.last_occupancy = Some((s, v));
                    }
                }
                Some(f) = self.fires.recv() => self.last_fires = Some(f),
                _ = check.tick() => {
                    if clock.now_ns() >= end_ns { break; }
                }
            }
        }
    }
}

impl Observer {
    /// Takes the fire maps that arrived while stopping.
    pub(crate) fn drain_fires(&mut self) {
        while let Some(f) = self.fires.try_recv() {
            self.last_fires = Some(f);
        }
    }

    /// A heat-flux grid. The field's grids come in the order of their stamps, so a later one
    /// settles which grid was in effect for every sample before it: those are judged now, and
    /// only the newest grid is kept (the memory of a long mission stays flat). Two grids may
    /// carry one stamp: the field updates after each input, and two inputs of one instant (a
    /// LiDAR scan and the hot clusters of a frame) give two grids, the second the state at that
    /// stamp. It replaces the first, as the field service's republish of a grid (the same stamp,
    /// the same cells) replaces it with itself; an older one than the grid in effect is stale.
    fn on_heat_flux(&mut self, g: &firefield_proto::msg::Grid) {
        let (Ok(spec), Ok(flux)) = (grid_spec(g), g.heat_flux_w_m2()) else {
            return;
        };
        match &self.flux {
            Some(last) if g.stamp_ns < last.stamp_ns => return,
            Some(last) if g.stamp_ns > last.stamp_ns => self.judge_before(g.stamp_ns),
            _ => {}
        }
        self.flux = Some(Timed {
            stamp_ns: g.stamp_ns,
            value: (spec, flux),
        });
    }

    /// Judges the samples stamped before `stamp_ns` by the grid in effect (none before the
    /// first grid: those wait for it).
    fn judge_before(&mut self, stamp_ns: u64) {
        let Some(grid) = &self.flux else {
            return;
        };
        let Ok(samples) = self.trajectory.lock() else {
            return;
        };
        while let Some(sample) = samples.get(self.estimated.len()) {
            if sample.now_ns >= stamp_ns {
                break;
            }
            self.estimated.push(flux_at(&grid.value, sample));
        }
    }
}

/// The modelled flux at a sample's position in a heat-flux grid.
fn flux_at((spec, flux): &(GridSpec, Vec<f32>), sample: &TrajectorySample) -> Option<f64> {
    let cell = spec.cell_of(sample.x_m, sample.y_m)?;
    flux.get(spec.index(cell)).map(|&q| f64::from(q))
}

/// Stops the Foxglove server and finishes the recording, where there are.
pub(crate) async fn stop_outputs(
    foxglove: Option<firefield_foxglove::FoxgloveServer>,
    recorder: Option<firefield_record::Recorder>,
) -> Result<(), ServiceError> {
    if let Some(foxglove) = foxglove {
        foxglove.stop().await;
    }
    if let Some(recorder) = recorder {
        let stats = recorder
            .stop()
            .await
            .map_err(|e| ServiceError::Setup(e.to_string()))?;
        tracing::info!(file = %stats.path.display(), messages = stats.messages, "mission recorded");
    }
    Ok(())
}

/// Starts the Foxglove server on `addr`, if given.
pub(crate) async fn start_foxglove(
    hub: &Bus,
    addr: Option<std::net::SocketAddr>,
) -> Result<Option<firefield_foxglove::FoxgloveServer>, ServiceError> {
    let Some(addr) = addr else {
        return Ok(None);
    };
    let options = firefield_foxglove::FoxgloveOptions::default();
    let server = firefield_foxglove::FoxgloveServer::start(hub, addr, options)
        .await
        .map_err(|e| ServiceError::Setup(e.to_string()))?;
    tracing::info!("Foxglove: open ws://{} in the app", server.local_addr());
    Ok(Some(server))
}

/// Starts recording the whole key space to `path`, if given.
pub(crate) async fn start_recorder(
    hub: &Bus,
    path: Option<&std::path::Path>,
    clock: Arc<dyn Clock>,
) -> Result<Option<firefield_record::Recorder>, ServiceError> {
    let Some(path) = path else {
        return Ok(None);
    };
    let options = firefield_record::RecordOptions {
        clock,
        ..firefield_record::RecordOptions::default()
    };
    firefield_record::Recorder::start(hub, path, options)
        .await
        .map(Some)
        .map_err(|e| ServiceError::Setup(e.to_string()))
}

/// How the demo's services are started.
struct Services<'a> {
    config: &'a BusConfig,
    clock: &'a SimClock,
    shutdown: &'a ShutdownHandle,
    ros2: Option<&'a crate::Ros2Options>,
}

pub(crate) type ServiceTasks = tokio::task::JoinSet<Result<(), ServiceError>>;

impl Services<'_> {
    /// Field, planner, perception and the simulated Spot, each on its own session.
    async fn spawn(
        &self,
        scenario: &Scenario,
        field: FieldOptions,
        speedup: f64,
        trajectory: &Arc<Mutex<Vec<TrajectorySample>>>,
    ) -> Result<ServiceTasks, ServiceError> {
        let shared: Arc<dyn Clock> = Arc::new(self.clock.clone());
        let mut tasks = tokio::task::JoinSet::new();
        let field_bus = Bus::open(self.config).await?;
        if let Some(ros2) = self.ros2 {
            let edge = crate::Ros2Options {
                node_name: "firefield_edge".into(),
                ..ros2.clone()
            };
            tasks.spawn(crate::run_ros2_edge(
                field_bus.clone(),
                shared.clone(),
                edge,
                self.shutdown.subscribe(),
            ));
        }
        tasks.spawn(run_field(
            field_bus,
            shared.clone(),
            field,
            self.shutdown.subscribe(),
        ));
        let planner_bus = Bus::open(self.config).await?;
        tasks.spawn(run_planner(
            planner_bus,
            shared.clone(),
            PlannerOptions::default(),
            self.shutdown.subscribe(),
        ));
        let perception_bus = Bus::open(self.config).await?;
        if let Some(ros2) = self.ros2 {
            let robot_side = crate::Ros2Options {
                node_name: "firefield_perception".into(),
                ..ros2.clone()
            };
            tasks.spawn(crate::run_ros2_robot(
                perception_bus.clone(),
                robot_side,
                self.shutdown.subscribe(),
            ));
        }
        tasks.spawn(run_perception(
            perception_bus,
            PerceptionParams::default(),
            self.shutdown.subscribe(),
        ));
        let sim_bus = Bus::open(self.config).await?;
        let mut sim_options = SimOptions::new(Pace::Accelerated {
            clock: self.clock.clone(),
            factor: speedup,
        });
        sim_options.trajectory = Some(trajectory.clone());
        sim_options.ros2 = self.ros2.cloned();
        tasks.spawn(run_sim(
            sim_bus,
            shared,
            scenario.clone(),
            sim_options,
            self.shutdown.subscribe(),
        ));
        Ok(tasks)
    }
}

/// Stops the gateway (already told to), then the services, and waits for them all.
pub(crate) async fn stop_all(
    gateway: Option<GatewayTask>,
    services: &ShutdownHandle,
    tasks: &mut ServiceTasks,
) {
    if let Some(task) = gateway {
        match task.await {
            Ok(Ok(())) => {}
            Ok(Err(e)) => tracing::warn!(error = %e, "the gateway stopped with an error"),
            Err(e) => tracing::warn!(error = %e, "the gateway task failed"),
        }
    }
    services.stop();
    while let Some(joined) = tasks.join_next().await {
        match joined {
            Ok(Ok(())) => {}
            Ok(Err(e)) => tracing::warn!(error = %e, "a service stopped with an error"),
            Err(e) => tracing::warn!(error = %e, "a service task failed"),
        }
    }
}

pub(crate) type GatewayTask = tokio::task::JoinHandle<Result<(), firefield_gateway::GatewayError>>;

/// Starts the gateway of `console` on `hub`, serving until `stop`.
pub(crate) async fn start_console(
    hub: &Bus,
    clock: Arc<dyn Clock>,
    console: Console,
    stop: &ShutdownHandle,
) -> Result<GatewayTask, ServiceError> {
    let gateway = firefield_gateway::Gateway::start(hub.clone(), clock, console.options)
        .await
        .map_err(|e| ServiceError::Setup(e.to_string()))?;
    let mut stopped = stop.subscribe();
    Ok(tokio::spawn(gateway.serve(console.listener, async move {
        stopped.wait().await;
    })))
}

/// Runs a scenario to its end (goal reached, a failed plan, or its time limit).
pub async fn run_demo(
    scenario: &Scenario,
    options: &DemoOptions,
) -> Result<DemoSummary, ServiceError> {
    run_mission(scenario, options, None, std::future::pending()).await
}

/// Runs a scenario with its operator console until `until` completes (Ctrl-C): the gateway
/// serves on the console's listener and the operator sends the goals (the scenario's own goal
/// is not sent).
pub async fn run_demo_console(
    scenario: &Scenario,
    options: &DemoOptions,
    console: Console,
    until: impl std::future::Future<Output = ()> + Send,
) -> Result<DemoSummary, ServiceError> {
    run_mission(scenario, options, Some(console), until).await
}

async fn run_mission(
    scenario: &Scenario,
    options: &DemoOptions,
    console: Option<Console>,
    until: impl std::future::Future<Output = ()> + Send,
) -> Result<DemoSummary, ServiceError> {
    if scenario.is_fleet() {
        return crate::fleet_demo::run(scenario, options, console, until).await;
    }
    let setup = |e: firefield_sim::ScenarioError| ServiceError::Setup(e.to_string());
    let robot = scenario.robot().map_err(setup)?;
    let spec = scenario.map.spec().map_err(setup)?;
    let params = scenario.field.params().map_err(setup)?;
    let clock = SimClock::new(options.start_ns);
    let shared: Arc<dyn Clock> = Arc::new(clock.clone());

    // The demo's own session is a router on loopback; every service is a client of it, so
    // all traffic stays on 127.0.0.1 and goes through one place.
    let mut hub_config = BusConfig {
        mode: Some("router".to_owned()),
        ..BusConfig::loopback_test(robot.clone())
    };
    hub_config.listen.extend(options.listen.iter().cloned());
    let hub = Bus::open(&hub_config).await?;
    let locators = hub.locators().await;
    let service_config = BusConfig {
        connect: locators,
        mode: Some("client".to_owned()),
        ..BusConfig::new(robot.clone())
    };
    let handle = ShutdownHandle::new();
    let trajectory = Arc::new(Mutex::new(Vec::<TrajectorySample>::new()));

    // The observer (and the recorder) first, so that nothing the services say is missed.
    let mut observer = Observer::new(&hub, trajectory.clone()).await?;
    let recorder = start_recorder(&hub, options.record.as_deref(), shared.clone()).await?;
    let foxglove = start_foxglove(&hub, options.foxglove).await?;
    let config = hub.publisher(topic::FIELD_CONFIG, true).await?;
    config
        .put(&scenario.field_config(clock.now_ns()).map_err(setup)?)
        .await?;
    // Kept for late joiners: the hub's own recorder matches the key at once, so waiting for a
    // subscriber does not mean the planner has subscribed; the planner's late-joiner query
    // finds the goal if the put beats its subscription.
    let goals = hub.publisher(topic::GOAL, true).await?;

    let services = Services {
        config: &service_config,
        clock: &clock,
        shutdown: &handle,
        ros2: options.ros2.as_ref(),
    };
    let mut tasks = services
        .spawn(
            scenario,
            FieldOptions {
                spec,
                params,
                state_dir: None,
            },
            options.speedup,
            &trajectory,
        )
        .await?;

    // The console: the gateway on the hub's session, stamping commands with the mission clock.
    let gateway_stop = ShutdownHandle::new();
    let gateway_task = match console {
        Some(console) => Some(start_console(&hub, shared.clone(), console, &gateway_stop).await?),
        None => None,
    };
    let interactive = gateway_task.is_some();

    let goal = if interactive {
        None
    } else {
        scenario.goal_message(clock.now_ns()).map_err(setup)?
    };
    if let Some(goal) = &goal {
        tokio::time::timeout(Duration::from_secs(10), goals.wait_for_subscribers())
            .await
            .map_err(|_| {
                ServiceError::Setup("the planner did not subscribe to goals within 10 s".into())
            })??;
        goals.put(goal).await?;
    }
    let goal_id = goal.as_ref().map(|g| g.goal_id.clone());

    let (end_ns, timeout) = if interactive {
        (u64::MAX, Duration::from_secs(u64::from(u32::MAX)))
    } else {
        (
            options.start_ns + (scenario.max_time_s * 1e9) as u64,
            options.timeout,
        )
    };
    observer
        .watch(goal_id.as_deref(), &clock, end_ns, timeout, until)
        .await;
    gateway_stop.stop();
    stop_all(gateway_task, &handle, &mut tasks).await;
    observer.drain_fires();
    stop_outputs(foxglove, recorder).await?;
    hub.close().await;

    let samples = trajectory.lock().map(|t| t.clone()).unwrap_or_default();
    Ok(summarise(
        scenario,
        &samples,
        observer,
        params.q_danger_w_m2(),
    ))
}

pub(crate) fn summarise(
    scenario: &Scenario,
    samples: &[TrajectorySample],
    observed: Observer,
    q_danger_w_m2: f64,
) -> DemoSummary {
    let Observer {
        estimated,
        flux,
        last_fires,
        last_occupancy: occupancy,
        final_state,
        path_count,
        last_path,
        ..
    } = observed;
    let fires = last_fires.as_ref();
    // Samples not judged yet are in the last grid's time (or before any grid).
    let estimated_at = |i: usize, sample: &TrajectorySample| match estimated.get(i) {
        Some(q) => *q,
        None => flux.as_ref().and_then(|g| flux_at(&g.value, sample)),
    };
    let mut summary = DemoSummary {
        scenario: scenario.name.clone(),
        reached_goal: final_state == Some(PlanState::Reached),
        final_state: final_state.map(|s| s.as_str().to_owned()),
        sim_time_s: samples.last().map_or(0.0, |s| s.t_s),
        path_length_m: 0.0,
        min_fire_distance_m: None,
        max_heat_flux_w_m2: 0.0,
        max_true_heat_flux_w_m2: 0.0,
        heat_dose_j_m2: 0.0,
        true_heat_dose_j_m2: 0.0,
        replans: path_count.saturating_sub(1),
        q_danger_w_m2,
        fires: fires
            .map(|f| {
                f.fires
                    .iter()
                    .map(|f| FireSummary {
                        x_m: f.x_m,
                        y_m: f.y_m,
                        radius_m: f.radius_m,
                        power_w: f.power_w,
                        safe_distance_m: firefield_core::fire::safe_distance_m(
                            f.power_w,
                            q_danger_w_m2,
                        ),
                    })
                    .collect()
            })
            .unwrap_or_default(),
        robots: Vec::new(),
        trajectory: samples.iter().map(|s| Point2::new(s.x_m, s.y_m)).collect(),
        last_path,
        occupancy,
        heat_flux: flux.as_ref().map(|g| g.value.clone()),
    };
    for (i, pair) in samples.windows(2).enumerate() {
        let (a, b) = (&pair[0], &pair[1]);
        let dt = (b.t_s - a.t_s).max(0.0);
        summary.path_length_m += (b.x_m - a.x_m).hypot(b.y_m - a.y_m);
        let q = estimated_at(i + 1, b).unwrap_or(0.0);
        summary.heat_dose_j_m2 += q * dt;
        summary.true_heat_dose_j_m2 += b.true_heat_flux_w_m2 * dt;
    }
    for (i, s) in samples.iter().enumerate() {
        summary.max_heat_flux_w_m2 = summary
            .max_heat_flux_w_m2
            .max(estimated_at(i, s).unwrap_or(0.0));
        summary.max_true_heat_flux_w_m2 =
            summary.max_true_heat_flux_w_m2.max(s.true_heat_flux_w_m2);
        for d in &scenario.devices {
            let distance = (s.x_m - d.x_m).hypot(s.y_m - d.y_m);
            summary.min_fire_distance_m = Some(
                summary
                    .min_fire_distance_m
                    .map_or(distance, |m: f64| m.min(distance)),
            );
        }
    }
    summary
}
