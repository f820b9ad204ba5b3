//! The Zenoh services: `firefield run <service>`, `firefield robot`, `firefield edge`,
//! `firefield demo`.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use firefield_bus::tls::Role;
use firefield_bus::{Bus, BusConfig, Clock, WallClock};
use firefield_nodes::perception::PerceptionParams;
use firefield_proto::RobotId;
use firefield_proto::keys::{Service, topic};
use firefield_proto::msg::FieldConfig;
use firefield_render::{MapLayers, default_px_per_cell, encode_png, render_map};
use firefield_services::persist::StateDir;
use firefield_services::{
    Console, DemoOptions, EdgeOptions, FieldOptions, Pace, PlannerOptions, Robots, ShutdownHandle,
    SimOptions, run_demo, run_demo_console, run_edge, run_field, run_perception, run_planner,
    run_sim,
};
use firefield_sim::Scenario;
use nalgebra::Point2;

use crate::files;
use crate::output::Outcome;

mod args;

pub(crate) use args::parse_role;
pub use args::{DemoArgs, NetArgs, RunArgs, SplitArgs};
use args::{HttpArgs, Ros2Side, ServiceName, announce, with_ros2_acl};

/// Which scenario: a built-in name or a TOML file.
fn scenario(name: &str) -> Result<Scenario> {
    if let Some(s) = Scenario::builtin(name) {
        return Ok(s);
    }
    let path = PathBuf::from(name);
    if path.exists() {
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        return Scenario::from_toml(&text).with_context(|| path.display().to_string());
    }
    bail!(
        "no scenario `{name}`: give a file or one of {}",
        Scenario::builtin_names().join(", ")
    )
}

fn runtime() -> Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?)
}

/// Stops the handle on SIGINT or SIGTERM.
fn stop_on_signal(handle: &ShutdownHandle) {
    let handle = handle.clone();
    tokio::spawn(async move {
        firefield_bus::shutdown_signal().await;
        tracing::info!("signal received: shutting down");
        handle.stop();
    });
}

fn spawn_service(
    service: ServiceName,
    bus: &Bus,
    scenario: &Scenario,
    handle: &ShutdownHandle,
    state_dir: Option<&StateDir>,
    ros2: Option<&Ros2Side>,
    tasks: &mut tokio::task::JoinSet<Result<(), firefield_services::ServiceError>>,
) -> Result<()> {
    let clock: Arc<dyn Clock> = Arc::new(WallClock);
    let bus = bus.clone();
    let stop = handle.subscribe();
    match service {
        ServiceName::Perception => {
            tasks.spawn(run_perception(bus, PerceptionParams::default(), stop));
        }
        ServiceName::Field => {
            let options = FieldOptions {
                spec: scenario.map.spec()?,
                params: scenario.field.params()?,
                state_dir: state_dir.cloned(),
            };
            tasks.spawn(run_field(bus, clock, options, stop));
        }
        ServiceName::Planner => {
            let options = PlannerOptions {
                state_dir: state_dir.cloned(),
                ..PlannerOptions::default()
            };
            tasks.spawn(run_planner(bus, clock, options, stop));
        }
        ServiceName::Sim => {
            let mut options = SimOptions::new(Pace::RealTime);
            if let Some(Ros2Side::Robot(ros2)) = ros2 {
                options.ros2 = Some(ros2.clone());
            }
            tasks.spawn(run_sim(bus, clock, scenario.clone(), options, stop));
        }
        // Started by `run_until_stopped`, which binds its listener first.
        ServiceName::Gateway => {}
    }
    Ok(())
}

async fn run_until_stopped(
    services: &[ServiceName],
    config: BusConfig,
    scenario: Scenario,
    send_goal: bool,
    gateway: Option<&HttpArgs>,
    state_dir: Option<&std::path::Path>,
    ros2: Option<Ros2Side>,
) -> Result<()> {
    firefield_bus::init_tracing();
    let handle = ShutdownHandle::new();
    stop_on_signal(&handle);
    let state_dir = state_dir
        .map(StateDir::open)
        .transpose()
        .map_err(anyhow::Error::msg)?;
    // The HTTP side is checked and bound first: a bad address or tokens file fails fast.
    let http = match gateway {
        Some(http) => Some(http.bind().await?),
        None => None,
    };
    // One session for the process: its services share its links (and its listen port).
    let bus = Bus::open(&config).await?;
    tracing::info!(locators = ?bus.locators().await, "zenoh session open");
    let mut tasks = tokio::task::JoinSet::new();
    for &s in services {
        spawn_service(
            s,
            &bus,
            &scenario,
            &handle,
            state_dir.as_ref(),
            ros2.as_ref(),
            &mut tasks,
        )?;
    }
    match ros2 {
        Some(Ros2Side::Edge(options)) => {
            let clock: Arc<dyn Clock> = Arc::new(WallClock);
            tasks.spawn(firefield_services::run_ros2_edge(
                bus.clone(),
                clock,
                options,
                handle.subscribe(),
            ));
        }
        Some(Ros2Side::Robot(options)) => {
            tasks.spawn(firefield_services::run_ros2_robot(
                bus.clone(),
                options,
                handle.subscribe(),
            ));
        }
        None => {}
    }
    if let Some((listener, options)) = http {
        let with_tokens = options.tokens.is_some();
        let gateway =
            firefield_gateway::Gateway::start(bus.clone(), Arc::new(WallClock), options).await?;
        announce(&listener, with_tokens)?;
        let mut stop = handle.subscribe();
        tasks.spawn(async move {
            gateway
                .serve(listener, async move { stop.wait().await })
                .await
                .map_err(|e| firefield_services::ServiceError::Setup(e.to_string()))
        });
    }
    // Held until shutdown: the config publisher answers late joiners while it lives.
    let _mission = if send_goal {
        Some(send_mission(&bus, &scenario).await?)
    } else {
        None
    };
    let mut first_error = None;
    while let Some(joined) = tasks.join_next().await {
        let result = joined
            .map_err(anyhow::Error::from)
            .and_then(|r| r.map_err(anyhow::Error::from));
        if let Err(e) = result {
            tracing::error!(error = %e, "a service stopped");
            handle.stop();
            first_error.get_or_insert(e);
        }
    }
    first_error.map_or(Ok(()), Err)
}

/// `firefield edge --robots`: the fleet's edge ([`firefield_services::run_edge`]) until a
/// signal.
async fn run_fleet_edge(
    config: BusConfig,
    scenario: Scenario,
    robots: Robots,
    edge_id: Option<String>,
    send_goal: bool,
    state_dir: Option<&std::path::Path>,
) -> Result<()> {
    firefield_bus::init_tracing();
    let handle = ShutdownHandle::new();
    stop_on_signal(&handle);
    let state_dir = state_dir
        .map(StateDir::open)
        .transpose()
        .map_err(anyhow::Error::msg)?;
    let bus = Bus::open(&config).await?;
    tracing::info!(locators = ?bus.locators().await, "zenoh session open");
    let options = EdgeOptions::for_scenario(&scenario, state_dir, edge_id)?;
    let edge = tokio::spawn(run_edge(
        bus.clone(),
        Arc::new(WallClock),
        robots,
        options,
        handle.subscribe(),
    ));
    let _mission = if send_goal {
        Some(send_mission(&bus, &scenario).await?)
    } else {
        None
    };
    edge.await??;
    Ok(())
}

/// What `--send-goal` keeps publishing while the process runs.
struct Mission {
    /// Serves the parameters to late joiners.
    _config: firefield_bus::Publisher<FieldConfig>,
    /// Serves the goal to a planner that starts (or is matched) late.
    _goal: Option<firefield_bus::Publisher<firefield_proto::msg::Goal>>,
}

/// Publishes the scenario's field parameters and, once the robot's planner is alive, its goal,
/// both latched: the goal reaches a planner whose subscription this session learns of only after
/// the put (a planner behind another router, say), by its start-up query. Other subscribers of
/// goals (a gateway, a standby command post) do not count as the planner.
async fn send_mission(bus: &Bus, scenario: &Scenario) -> Result<Mission> {
    let clock = WallClock;
    let config = bus.publisher(topic::FIELD_CONFIG, true).await?;
    config.put(&scenario.field_config(clock.now_ns())?).await?;
    let mut kept = None;
    if let Some(goal) = scenario.goal_message(clock.now_ns())? {
        let planner = firefield_proto::keys::alive(bus.robot_id(), Service::Planner);
        tokio::time::timeout(Duration::from_secs(60), async {
            loop {
                if let Ok(replies) = bus.session().liveliness().get(&planner).await {
                    if replies.recv_async().await.is_ok() {
                        return;
                    }
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        })
        .await
        .context("no planner alive for the robot within 60 s")?;
        let goals = bus.publisher(topic::GOAL, true).await?;
        // (A subscriber matched now gets the put; one matched later asks.)
        let _ = tokio::time::timeout(Duration::from_secs(5), goals.wait_for_subscribers()).await;
        goals.put(&goal).await?;
        tracing::info!(goal = %goal.goal_id, x_m = goal.x_m, y_m = goal.y_m, "goal sent");
        kept = Some(goals);
    }
    Ok(Mission {
        _config: config,
        _goal: kept,
    })
}

pub fn run(a: &RunArgs) -> Result<Outcome> {
    let scenario = scenario(&a.scenario)?;
    let role = match a.service {
        ServiceName::Perception | ServiceName::Sim => Role::Robot,
        ServiceName::Field | ServiceName::Planner => Role::Edge,
        ServiceName::Gateway => Role::Operator,
    };
    let config = a.net.config_as(&scenario.robot_id, role)?;
    let scenario = scenario.for_robot(config.robot_id.as_str())?;
    let gateway = (a.service == ServiceName::Gateway).then_some(&a.http);
    let ros2 = match a.service {
        ServiceName::Field => a
            .ros2
            .options("firefield_field", true, false)?
            .map(Ros2Side::Edge),
        ServiceName::Planner => a
            .ros2
            .options("firefield_planner", false, true)?
            .map(Ros2Side::Edge),
        ServiceName::Perception => a
            .ros2
            .options("firefield_perception", false, false)?
            .map(Ros2Side::Robot),
        ServiceName::Sim | ServiceName::Gateway => {
            if a.ros2.ros2 {
                bail!("--ros2 is for `run perception|field|planner`, `robot`, `edge` and `demo`");
            }
            None
        }
    };
    let config = with_ros2_acl(config, ros2.as_ref());
    runtime()?.block_on(run_until_stopped(
        &[a.service],
        config,
        scenario,
        false,
        gateway,
        a.state_dir.as_deref(),
        ros2,
    ))?;
    Outcome::new(&serde_json::json!({"stopped": true}), false)
}

pub fn robot(a: &SplitArgs) -> Result<Outcome> {
    if a.state_dir.is_some() {
        bail!("--state-dir is for `firefield edge`: the robot keeps no state on disk");
    }
    if a.robots.is_some() {
        bail!("--robots is for `firefield edge`: a robot is one robot (its id: --robot-id)");
    }
    let scenario = scenario(&a.scenario)?;
    let config = a.net.config_as(&scenario.robot_id, Role::Robot)?;
    // A fleet's robot takes its own start, goal and camera; one robot takes the id asked for.
    let scenario = scenario.for_robot(config.robot_id.as_str())?;
    // With --ros2 the simulated Spot speaks ROS 2 as a driver would, and perception hears it
    // through the robot side of the face.
    let ros2 = a
        .ros2
        .options("firefield_perception", false, false)?
        .map(Ros2Side::Robot);
    let config = with_ros2_acl(config, ros2.as_ref());
    runtime()?.block_on(run_until_stopped(
        &[ServiceName::Sim, ServiceName::Perception],
        config,
        scenario,
        a.send_goal,
        None,
        None,
        ros2,
    ))?;
    Outcome::new(&serde_json::json!({"stopped": true}), false)
}

/// The robots of `--robots`: `*` for every robot, else comma-separated ids.
fn parse_robots(list: &str) -> Result<Robots> {
    if list.trim() == "*" {
        return Ok(Robots::Every);
    }
    let mut ids = Vec::new();
    for id in list.split(',').map(str::trim) {
        let id = RobotId::new(id).with_context(|| format!("--robots {list:?}"))?;
        if !ids.contains(&id) {
            ids.push(id);
        }
    }
    Ok(Robots::Only(ids))
}

pub fn edge(a: &SplitArgs) -> Result<Outcome> {
    let scenario = scenario(&a.scenario)?;
    let config = a.net.config_as(&scenario.robot_id, Role::Edge)?;
    let scenario = scenario.for_robot(config.robot_id.as_str())?;
    if let Some(list) = &a.robots {
        let robots = parse_robots(list)?;
        if a.ros2.ros2 {
            bail!("--ros2 serves one robot: leave out --robots");
        }
        if let Some(id) = &a.edge_id {
            RobotId::check(id).with_context(|| format!("--edge-id {id:?}"))?;
        }
        runtime()?.block_on(run_fleet_edge(
            config,
            scenario,
            robots,
            a.edge_id.clone(),
            a.send_goal,
            a.state_dir.as_deref(),
        ))?;
        return Outcome::new(&serde_json::json!({"stopped": true}), false);
    }
    let ros2 = a
        .ros2
        .options("firefield_edge", true, true)?
        .map(Ros2Side::Edge);
    let config = with_ros2_acl(config, ros2.as_ref());
    runtime()?.block_on(run_until_stopped(
        &[ServiceName::Field, ServiceName::Planner],
        config,
        scenario,
        a.send_goal,
        None,
        a.state_dir.as_deref(),
        ros2,
    ))?;
    Outcome::new(&serde_json::json!({"stopped": true}), false)
}

pub fn demo(a: &DemoArgs) -> Result<Outcome> {
    let scenario = scenario(&a.scenario)?;
    let options = DemoOptions {
        speedup: a.speedup.unwrap_or(if a.headless { 10.0 } else { 1.0 }),
        record: a.record.clone(),
        ros2: a.ros2.options("firefield_edge", true, true)?,
        listen: a.listen.clone(),
        foxglove: a.foxglove,
        ..DemoOptions::default()
    };
    let summary = if a.headless {
        // Quiet unless asked: the summary is the output.
        if std::env::var_os("RUST_LOG").is_some() {
            firefield_bus::init_tracing();
        }
        runtime()?.block_on(run_demo(&scenario, &options))?
    } else {
        runtime()?.block_on(async {
            firefield_bus::init_tracing();
            let (listener, gateway) = a.http.bind().await?;
            announce(&listener, gateway.tokens.is_some())?;
            let console = Console {
                listener,
                options: gateway,
            };
            let summary = run_demo_console(
                &scenario,
                &options,
                console,
                firefield_bus::shutdown_signal(),
            )
            .await?;
            anyhow::Ok(summary)
        })?
    };
    if let Some(png) = &a.png {
        if let Some((spec, occupancy)) = &summary.occupancy {
            let flux = summary
                .heat_flux
                .as_ref()
                .filter(|(s, _)| s == spec)
                .map(|(_, f)| f.as_slice());
            let fires: Vec<_> = summary
                .fires
                .iter()
                .map(|f| firefield_core::fire::Fire {
                    x_m: f.x_m,
                    y_m: f.y_m,
                    radius_m: f.radius_m,
                    power_w: f.power_w,
                    extent_m: None,
                })
                .collect();
            let title = format!("firefield demo: {}", summary.scenario);
            let layers = MapLayers {
                path: &summary.trajectory,
                start: summary.trajectory.first().copied(),
                goal: scenario.goal.map(Point2::from),
                robot: None,
                title: Some(&title),
                fires: &fires,
                q_danger_w_m2: summary.q_danger_w_m2,
                heat_flux_w_m2: flux,
                obstacle: None,
                ..MapLayers::new(*spec, occupancy)
            };
            files::write(
                png,
                &encode_png(&render_map(&layers, default_px_per_cell(spec))?)?,
            )?;
        }
    }
    Outcome::new(&summary, a.json)
}
