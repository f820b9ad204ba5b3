//! The Zenoh services: `firefield run <service>`, `firefield robot`, `firefield edge`,
//! `firefield demo`.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use firefield_bus::{Bus, BusConfig, Clock, WallClock};
use firefield_nodes::perception::PerceptionParams;
use firefield_proto::RobotId;
use firefield_proto::keys::Topic;
use firefield_proto::msg::{FieldConfig, Goal};
use firefield_render::{MapLayers, default_px_per_cell, encode_png, render_map};
use firefield_services::{
    DemoOptions, FieldOptions, Pace, ShutdownHandle, SimOptions, run_demo, run_field,
    run_perception, run_planner, run_sim,
};
use firefield_sim::Scenario;

use crate::files;
use crate::output::Outcome;

/// How a service process joins the Zenoh network.
#[derive(Debug, Clone, clap::Args)]
pub struct NetArgs {
    /// The robot whose keys the services use, `firefield/{robot_id}/...` (default: the
    /// scenario's, else spot1).
    #[arg(long)]
    robot_id: Option<String>,
    /// A Zenoh JSON5 configuration file (see deploy/zenoh/).
    #[arg(long, value_name = "CONFIG.json5")]
    zenoh: Option<PathBuf>,
    /// An endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// An endpoint to connect to, e.g. tcp/192.168.1.20:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
}

impl NetArgs {
    pub(crate) fn config(&self, default_robot: &str) -> Result<BusConfig> {
        let robot = RobotId::new(self.robot_id.as_deref().unwrap_or(default_robot))?;
        Ok(BusConfig {
            zenoh_config: self.zenoh.clone(),
            listen: self.listen.clone(),
            connect: self.connect.clone(),
            ..BusConfig::new(robot)
        })
    }
}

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

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ServiceName {
    Perception,
    Field,
    Planner,
    Sim,
}

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The service to run.
    #[arg(value_enum)]
    service: ServiceName,
    #[command(flatten)]
    net: NetArgs,
    /// The scenario (the sim's world; the field's map size), built-in name or TOML file.
    #[arg(long, default_value = "wall")]
    scenario: String,
}

#[derive(Debug, clap::Args)]
pub struct SplitArgs {
    #[command(flatten)]
    net: NetArgs,
    /// The scenario, built-in name or TOML file.
    #[arg(long, default_value = "wall")]
    scenario: String,
    /// Also send the scenario's goal and field parameters (robot side: once the planner listens).
    #[arg(long)]
    send_goal: bool,
}

#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// The scenario, built-in name or TOML file.
    #[arg(long, default_value = "wall")]
    scenario: String,
    /// Run to the end and print the summary (no operator console).
    #[arg(long)]
    headless: bool,
    /// Simulated seconds per real second.
    #[arg(long, default_value_t = 10.0, value_parser = crate::args::positive)]
    speedup: f64,
    /// Draw the final map with the trajectory to this PNG.
    #[arg(long)]
    png: Option<PathBuf>,
    /// Record every sample of the mission to this MCAP file.
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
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
            };
            tasks.spawn(run_field(bus, clock, options, stop));
        }
        ServiceName::Planner => {
            tasks.spawn(run_planner(bus, clock, stop));
        }
        ServiceName::Sim => {
            tasks.spawn(run_sim(
                bus,
                clock,
                scenario.clone(),
                SimOptions::new(Pace::RealTime),
                stop,
            ));
        }
    }
    Ok(())
}

async fn run_until_stopped(
    services: &[ServiceName],
    config: BusConfig,
    scenario: Scenario,
    send_goal: bool,
) -> Result<()> {
    firefield_bus::init_tracing();
    let handle = ShutdownHandle::new();
    stop_on_signal(&handle);
    // One session for the process: its services share its links (and its listen port).
    let bus = Bus::open(&config).await?;
    tracing::info!(locators = ?bus.locators().await, "zenoh session open");
    let mut tasks = tokio::task::JoinSet::new();
    for &s in services {
        spawn_service(s, &bus, &scenario, &handle, &mut tasks)?;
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

/// Publishes the scenario's field parameters and, once a planner listens, its goal; returns the
/// config publisher, which keeps serving the parameters to late joiners while it is kept.
async fn send_mission(
    bus: &Bus,
    scenario: &Scenario,
) -> Result<firefield_bus::Publisher<FieldConfig>> {
    let clock = WallClock;
    let config = bus
        .publisher::<FieldConfig>(Topic::FieldConfig, true)
        .await?;
    config.put(&scenario.field_config(clock.now_ns())?).await?;
    if let Some(goal) = scenario.goal_message(clock.now_ns())? {
        let goals = bus.publisher::<Goal>(Topic::Goal, false).await?;
        tokio::time::timeout(Duration::from_secs(60), goals.wait_for_subscribers())
            .await
            .context("no planner subscribed to goals within 60 s")??;
        goals.put(&goal).await?;
        tracing::info!(goal = %goal.goal_id, x_m = goal.x_m, y_m = goal.y_m, "goal sent");
    }
    Ok(config)
}

pub fn run(a: &RunArgs) -> Result<Outcome> {
    let scenario = scenario(&a.scenario)?;
    let config = a.net.config(&scenario.robot_id)?;
    runtime()?.block_on(run_until_stopped(&[a.service], config, scenario, false))?;
    Outcome::new(&serde_json::json!({"stopped": true}), false)
}

pub fn robot(a: &SplitArgs) -> Result<Outcome> {
    let scenario = scenario(&a.scenario)?;
    let config = a.net.config(&scenario.robot_id)?;
    runtime()?.block_on(run_until_stopped(
        &[ServiceName::Sim, ServiceName::Perception],
        config,
        scenario,
        a.send_goal,
    ))?;
    Outcome::new(&serde_json::json!({"stopped": true}), false)
}

pub fn edge(a: &SplitArgs) -> Result<Outcome> {
    let scenario = scenario(&a.scenario)?;
    let config = a.net.config(&scenario.robot_id)?;
    runtime()?.block_on(run_until_stopped(
        &[ServiceName::Field, ServiceName::Planner],
        config,
        scenario,
        a.send_goal,
    ))?;
    Outcome::new(&serde_json::json!({"stopped": true}), false)
}

pub fn demo(a: &DemoArgs) -> Result<Outcome> {
    let scenario = scenario(&a.scenario)?;
    if !a.headless {
        eprintln!("firefield: the operator console comes with the gateway; running headless");
    }
    let options = DemoOptions {
        speedup: a.speedup,
        record: a.record.clone(),
        ..DemoOptions::default()
    };
    let summary = runtime()?.block_on(run_demo(&scenario, &options))?;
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
                })
                .collect();
            let title = format!("firefield demo: {}", summary.scenario);
            let layers = MapLayers {
                path: &summary.trajectory,
                start: summary.trajectory.first().copied(),
                goal: scenario.goal.map(|[x, y]| (x, y)),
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
