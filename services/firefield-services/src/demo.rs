//! The demo: sim, perception, field and planner in one process, each on its own Zenoh session
//! (connected over loopback TCP), on a shared simulated clock running faster than real time. It
//! drives the robot to the scenario's goal and summarises the mission.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use firefield_bus::{Bus, BusConfig, Clock, SimClock};
use firefield_core::grid::GridSpec;
use firefield_nodes::perception::PerceptionParams;
use firefield_proto::keys::topic;
use firefield_sim::Scenario;
use nalgebra::Point2;
use serde::Serialize;

use crate::robot::{Pace, SimOptions, TrajectorySample, run_perception, run_sim};
use crate::{FieldOptions, PlannerOptions, ServiceError, ShutdownHandle, run_field, run_planner};

mod observer;

pub(crate) use observer::{Observer, summarise};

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
