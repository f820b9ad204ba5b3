//! The demo of a fleet ([`Scenario::robots`]): every robot's simulator and perception, and one
//! edge serving them all ([`crate::run_edge`]: a field and a planner per robot and the fleet's
//! fire map), on a shared simulated clock; each robot is driven to its goal and summarised.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use firefield_bus::{Bus, BusConfig, Clock, SimClock};
use firefield_nodes::perception::PerceptionParams;
use firefield_proto::keys::topic;
use firefield_sim::Scenario;
use serde::Serialize;

use crate::demo::{
    Observer, ServiceTasks, start_console, start_foxglove, start_recorder, stop_all, stop_outputs,
    summarise,
};
use crate::robot::{Pace, SimOptions, TrajectorySample, run_perception, run_sim};
use crate::{
    Console, DemoOptions, DemoSummary, EdgeOptions, Robots, ServiceError, ShutdownHandle, run_edge,
};

/// One robot's part of a fleet's summary (`robots` in `demo --json`).
#[derive(Debug, Clone, Serialize)]
pub struct RobotSummary {
    pub robot_id: String,
    /// Whether it carried a thermal camera (without one, only the fleet's map protects it).
    pub thermal_camera: bool,
    pub reached_goal: bool,
    pub final_state: Option<String>,
    pub path_length_m: f64,
    /// Its closest approach to a fire device, m.
    pub min_fire_distance_m: Option<f64>,
    /// Peak of its field's modelled heat flux along its walk, W/m².
    pub max_heat_flux_w_m2: f64,
    /// Peak of the simulator's true heat flux it received, W/m².
    pub max_true_heat_flux_w_m2: f64,
    pub heat_dose_j_m2: f64,
    pub true_heat_dose_j_m2: f64,
    pub replans: usize,
    /// Fires in its own fire map at the end (what it saw itself, or an operator gave it).
    pub own_fires: usize,
}

/// What the demo keeps of one robot while the mission runs.
struct Member {
    scenario: Scenario,
    trajectory: Arc<Mutex<Vec<TrajectorySample>>>,
}

/// Runs a fleet's mission: see the module's documentation. With a console, the operators send
/// the goals and it runs until `until`.
pub(crate) async fn run(
    scenario: &Scenario,
    options: &DemoOptions,
    console: Option<Console>,
    until: impl std::future::Future<Output = ()> + Send,
) -> Result<DemoSummary, ServiceError> {
    if options.ros2.is_some() {
        return Err(ServiceError::Setup(
            "the ROS 2 face serves one robot: a fleet's demo runs without --ros2".into(),
        ));
    }
    let members: Vec<Member> = scenario
        .per_robot()
        .into_iter()
        .map(|scenario| Member {
            scenario,
            trajectory: Arc::new(Mutex::new(Vec::new())),
        })
        .collect();
    let ids = members
        .iter()
        .map(|m| m.scenario.robot())
        .collect::<Result<Vec<_>, _>>()
        .map_err(setup)?;
    let params = scenario.field.params().map_err(setup)?;
    let clock = SimClock::new(options.start_ns);
    let shared: Arc<dyn Clock> = Arc::new(clock.clone());

    // A router on loopback, every service a client of it (as the one-robot demo).
    let mut hub_config = BusConfig {
        mode: Some("router".to_owned()),
        ..BusConfig::loopback_test(ids[0].clone())
    };
    hub_config.listen.extend(options.listen.iter().cloned());
    let hub = Bus::open(&hub_config).await?;
    let service_config = BusConfig {
        connect: hub.locators().await,
        mode: Some("client".to_owned()),
        ..BusConfig::new(ids[0].clone())
    };
    let handle = ShutdownHandle::new();

    let mut observers = Vec::with_capacity(members.len());
    for (m, id) in members.iter().zip(&ids) {
        observers.push(Observer::new(&hub.with_robot(id.clone()), m.trajectory.clone()).await?);
    }
    let recorder = start_recorder(&hub, options.record.as_deref(), shared.clone()).await?;
    let foxglove = start_foxglove(&hub, options.foxglove).await?;
    // Each robot's field parameters and goals, kept for late joiners.
    let mut configs = Vec::new();
    let mut goals = Vec::new();
    for (m, id) in members.iter().zip(&ids) {
        let bus = hub.with_robot(id.clone());
        let config = bus.publisher(topic::FIELD_CONFIG, true).await?;
        config
            .put(&m.scenario.field_config(clock.now_ns()).map_err(setup)?)
            .await?;
        configs.push(config);
        goals.push(bus.publisher(topic::GOAL, true).await?);
    }
    let mut tasks = spawn_services(
        scenario,
        &members,
        &ids,
        &service_config,
        &clock,
        options.speedup,
        &handle,
    )
    .await?;

    let gateway_stop = ShutdownHandle::new();
    let gateway_task = match console {
        Some(console) => Some(start_console(&hub, shared, console, &gateway_stop).await?),
        None => None,
    };
    let interactive = gateway_task.is_some();
    let goal_ids = if interactive {
        vec![None; members.len()]
    } else {
        send_goals(&members, &goals, &clock).await?
    };
    let end = if interactive {
        (u64::MAX, Duration::from_secs(u64::from(u32::MAX)))
    } else {
        (
            options.start_ns + (scenario.max_time_s * 1e9) as u64,
            options.timeout,
        )
    };
    let finished = watch_all(observers, goal_ids, &clock, end, until).await?;
    gateway_stop.stop();
    stop_all(gateway_task, &handle, &mut tasks).await;
    stop_outputs(foxglove, recorder).await?;
    hub.close().await;
    drop((configs, goals));

    let q_danger = params.q_danger_w_m2();
    let mut summaries = Vec::with_capacity(members.len());
    for (m, observer) in members.iter().zip(finished) {
        let Some(mut observer) = observer else {
            continue;
        };
        observer.drain_fires();
        let samples = m.trajectory.lock().map(|t| t.clone()).unwrap_or_default();
        summaries.push((m, summarise(&m.scenario, &samples, observer, q_danger)));
    }
    Ok(fleet_summary(scenario, summaries))
}

#[allow(clippy::needless_pass_by_value)] // `map_err` hands the error over by value.
fn setup(e: firefield_sim::ScenarioError) -> ServiceError {
    ServiceError::Setup(e.to_string())
}

/// The edge of the fleet on its own session, and each robot's perception and simulator on
/// theirs.
async fn spawn_services(
    scenario: &Scenario,
    members: &[Member],
    ids: &[firefield_proto::RobotId],
    config: &BusConfig,
    clock: &SimClock,
    speedup: f64,
    handle: &ShutdownHandle,
) -> Result<ServiceTasks, ServiceError> {
    let shared: Arc<dyn Clock> = Arc::new(clock.clone());
    let mut tasks = ServiceTasks::new();
    tasks.spawn(run_edge(
        Bus::open(config).await?,
        shared.clone(),
        Robots::Only(ids.to_vec()),
        EdgeOptions::for_scenario(scenario, None, None)?,
        handle.subscribe(),
    ));
    for (i, (m, id)) in members.iter().zip(ids).enumerate() {
        let robot_config = BusConfig {
            robot_id: id.clone(),
            ..config.clone()
        };
        tasks.spawn(run_perception(
            Bus::open(&robot_config).await?,
            PerceptionParams::default(),
            handle.subscribe(),
        ));
        let mut sim_options = SimOptions::new(Pace::Accelerated {
            clock: clock.clone(),
            factor: speedup,
        });
        sim_options.trajectory = Some(m.trajectory.clone());
        // One simulator drives the shared clock; the others step to it.
        sim_options.drives_clock = i == 0;
        tasks.spawn(run_sim(
            Bus::open(&robot_config).await?,
            shared.clone(),
            m.scenario.clone(),
            sim_options,
            handle.subscribe(),
        ));
    }
    Ok(tasks)
}

/// Sends each robot's goal once its planner listens; their ids (`None`: no goal).
async fn send_goals(
    members: &[Member],
    goals: &[firefield_bus::Publisher<firefield_proto::msg::Goal>],
    clock: &SimClock,
) -> Result<Vec<Option<String>>, ServiceError> {
    let mut goal_ids = Vec::with_capacity(members.len());
    for (m, goals) in members.iter().zip(goals) {
        let goal = m.scenario.goal_message(clock.now_ns()).map_err(setup)?;
        if let Some(goal) = &goal {
            tokio::time::timeout(Duration::from_secs(10), goals.wait_for_subscribers())
                .await
                .map_err(|_| {
                    ServiceError::Setup(format!(
                        "{}'s planner did not subscribe to goals within 10 s",
                        m.scenario.robot_id
                    ))
                })??;
            goals.put(goal).await?;
        }
        goal_ids.push(goal.map(|g| g.goal_id));
    }
    Ok(goal_ids)
}

/// Watches every robot at once, until each robot with a goal is done (then the others stop
/// too), the simulated end, the real-time limit (`end`), or `until` (the console's Ctrl-C).
async fn watch_all(
    observers: Vec<Observer>,
    goal_ids: Vec<Option<String>>,
    clock: &SimClock,
    (end_ns, timeout): (u64, Duration),
    until: impl std::future::Future<Output = ()> + Send,
) -> Result<Vec<Option<Observer>>, ServiceError> {
    let watching = ShutdownHandle::new();
    let mut watches = tokio::task::JoinSet::new();
    let with_goals = goal_ids.iter().filter(|g| g.is_some()).count();
    for (k, (mut observer, goal_id)) in observers.into_iter().zip(goal_ids).enumerate() {
        let clock = clock.clone();
        let mut stop = watching.subscribe();
        watches.spawn(async move {
            let stopped = async move { stop.wait().await };
            let has_goal = goal_id.is_some();
            observer
                .watch(goal_id.as_deref(), &clock, end_ns, timeout, stopped)
                .await;
            (k, observer, has_goal)
        });
    }
    let mut finished: Vec<Option<Observer>> = Vec::new();
    finished.resize_with(watches.len(), || None);
    let mut goals_done = 0;
    tokio::pin!(until);
    loop {
        tokio::select! {
            () = &mut until => watching.stop(),
            joined = watches.join_next() => {
                let Some(joined) = joined else { break };
                let (k, observer, has_goal) = joined
                    .map_err(|e| ServiceError::Setup(format!("a robot's watch failed: {e}")))?;
                goals_done += usize::from(has_goal);
                finished[k] = Some(observer);
                if with_goals > 0 && goals_done >= with_goals {
                    watching.stop();
                }
            }
        }
    }
    Ok(finished)
}

/// The fleet's summary: the first robot's map and walk for the picture, each robot's own
/// figures in `robots`, and the fleet's at the top.
fn fleet_summary(scenario: &Scenario, each: Vec<(&Member, DemoSummary)>) -> DemoSummary {
    let robots: Vec<RobotSummary> = each
        .iter()
        .map(|(m, s)| RobotSummary {
            robot_id: m.scenario.robot_id.clone(),
            thermal_camera: m.scenario.thermal_camera,
            reached_goal: s.reached_goal,
            final_state: s.final_state.clone(),
            path_length_m: s.path_length_m,
            min_fire_distance_m: s.min_fire_distance_m,
            max_heat_flux_w_m2: s.max_heat_flux_w_m2,
            max_true_heat_flux_w_m2: s.max_true_heat_flux_w_m2,
            heat_dose_j_m2: s.heat_dose_j_m2,
            true_heat_dose_j_m2: s.true_heat_dose_j_m2,
            replans: s.replans,
            own_fires: s.fires.len(),
        })
        .collect();
    let with_goals: Vec<bool> = each
        .iter()
        .filter(|(m, _)| m.scenario.goal.is_some())
        .map(|(_, s)| s.reached_goal)
        .collect();
    let mut iter = each.into_iter().map(|(_, s)| s);
    let Some(mut fleet) = iter.next() else {
        return DemoSummary {
            scenario: scenario.name.clone(),
            reached_goal: false,
            final_state: None,
            sim_time_s: 0.0,
            path_length_m: 0.0,
            min_fire_distance_m: None,
            max_heat_flux_w_m2: 0.0,
            max_true_heat_flux_w_m2: 0.0,
            heat_dose_j_m2: 0.0,
            true_heat_dose_j_m2: 0.0,
            replans: 0,
            q_danger_w_m2: 0.0,
            fires: Vec::new(),
            robots,
            trajectory: Vec::new(),
            last_path: Vec::new(),
            occupancy: None,
            heat_flux: None,
        };
    };
    fleet.scenario.clone_from(&scenario.name);
    fleet.reached_goal = !with_goals.is_empty() && with_goals.iter().all(|&r| r);
    for s in iter {
        fleet.sim_time_s = fleet.sim_time_s.max(s.sim_time_s);
        fleet.path_length_m += s.path_length_m;
        fleet.min_fire_distance_m = match (fleet.min_fire_distance_m, s.min_fire_distance_m) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        fleet.max_heat_flux_w_m2 = fleet.max_heat_flux_w_m2.max(s.max_heat_flux_w_m2);
        fleet.max_true_heat_flux_w_m2 =
            fleet.max_true_heat_flux_w_m2.max(s.max_true_heat_flux_w_m2);
        fleet.heat_dose_j_m2 += s.heat_dose_j_m2;
        fleet.true_heat_dose_j_m2 += s.true_heat_dose_j_m2;
        fleet.replans += s.replans;
        if fleet.fires.len() < s.fires.len() {
            fleet.fires = s.fires;
        }
    }
    fleet.robots = robots;
    fleet
}
