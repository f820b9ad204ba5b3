//! The fleet service (edge): every robot's fire map in, the fleet's map and each robot's view of
//! it out (docs/protocol.md, "Fleets"), so that a fire one robot sees protects the others.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use firefield_bus::{Bus, Clock, Publisher};
use firefield_nodes::fleet::FleetMap;
use firefield_proto::RobotId;
use firefield_proto::keys::{self, Service, topic};
use firefield_proto::msg::FleetFires;

use crate::{FieldOptions, PlannerOptions, ServiceError, Shutdown, run_field, run_planner};

/// Which robots the fleet service merges.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Robots {
    /// Every robot whose field publishes `field/fires`.
    Every,
    /// Only these.
    Only(Vec<RobotId>),
}

impl Robots {
    fn takes(&self, robot: &str) -> bool {
        match self {
            Self::Every => true,
            Self::Only(ids) => ids.iter().any(|id| id.as_str() == robot),
        }
    }
}

/// How long the fleet service waits for a new robot's field to match its view's publisher.
const NEW_VIEW_WAIT: std::time::Duration = std::time::Duration::from_secs(1);

/// The fleet service: subscribes `firefield/*/field/fires`, merges them ([`FleetMap`]) and
/// publishes `firefield/fleet/fires` and each robot's `field/fleet_fires` (both latched) when
/// they change. Runs on the edge, beside the robots' field services.
pub async fn run_fleet(
    bus: Bus,
    robots: Robots,
    mut shutdown: Shutdown,
) -> Result<(), ServiceError> {
    let mut fires = bus.subscribe_fleet(topic::FIRES, 64).await?;
    let all: Publisher<FleetFires> = bus.publisher_key(keys::fleet_fires(), true).await?;
    let mut views: BTreeMap<RobotId, Publisher<FleetFires>> = BTreeMap::new();
    let mut map = FleetMap::default();
    tracing::info!(?robots, "fleet service up");
    loop {
        let msg = tokio::select! {
            () = shutdown.wait() => break,
            m = fires.recv() => match m {
                Some(m) => m,
                None => break,
            },
        };
        if !robots.takes(&msg.robot_id) {
            continue;
        }
        let change = map.on_fires(&msg);
        if let Some(robot) = &change.new_robot {
            let publisher = bus
                .with_robot(robot.clone())
                .publisher(topic::FLEET_FIRES, true)
                .await?;
            // A put on a publisher declared a moment ago goes nowhere until the session knows
            // who subscribes: the robot's field has subscribed since it started (it published
            // the fires that made the robot known), so this is a short wait. A robot whose field
            // is not there gets its view as a late joiner.
            let _ = tokio::time::timeout(NEW_VIEW_WAIT, publisher.wait_for_subscribers()).await;
            views.insert(robot.clone(), publisher);
        }
        if change.map {
            let message = map.message();
            tracing::info!(fires = message.fires.len(), "fleet fire map changed");
            all.put(&message).await?;
            for (robot, view) in &views {
                view.put(&map.view_for(robot)).await?;
            }
        } else if let Some(robot) = &change.new_robot {
            if let Some(view) = views.get(robot) {
                view.put(&map.view_for(robot)).await?;
            }
        }
    }
    tracing::info!("fleet service stopped");
    Ok(())
}

/// What [`run_edge`] runs for each robot.
#[derive(Debug, Clone)]
pub struct EdgeOptions {
    /// The field service's start-up settings (one shared map frame: the same map for all).
    pub field: FieldOptions,
    pub planner: PlannerOptions,
}

/// The services that announce a robot: a robot is known once one of them is alive.
const ROBOT_SERVICES: [Service; 2] = [Service::Perception, Service::Sim];

/// The edge of a fleet: a field and a planner service for each robot of `robots` (for
/// [`Robots::Every`], for each robot whose perception or simulator announces itself, from the
/// moment it does), and the fleet service. They share `bus`'s session. Returns when `shutdown`
/// fires and all have stopped, or with the first service's error.
pub async fn run_edge(
    bus: Bus,
    clock: Arc<dyn Clock>,
    robots: Robots,
    options: EdgeOptions,
    shutdown: Shutdown,
) -> Result<(), ServiceError> {
    let mut tasks = tokio::task::JoinSet::new();
    tasks.spawn(run_fleet(bus.clone(), robots.clone(), shutdown.clone()));
    let mut running: BTreeSet<RobotId> = BTreeSet::new();
    let mut start = |robot: RobotId, tasks: &mut ServiceTasks| {
        if running.insert(robot.clone()) {
            tracing::info!(robot = %robot, "field and planner up for a robot of the fleet");
            let robot_bus = bus.with_robot(robot);
            tasks.spawn(run_field(
                robot_bus.clone(),
                clock.clone(),
                options.field.clone(),
                shutdown.clone(),
            ));
            tasks.spawn(run_planner(
                robot_bus,
                clock.clone(),
                options.planner.clone(),
                shutdown.clone(),
            ));
        }
    };
    let mut announced = match &robots {
        Robots::Only(ids) => {
            for id in ids {
                start(id.clone(), &mut tasks);
            }
            None
        }
        Robots::Every => {
            let key = keys::fleet_alive();
            Some(
                bus.session()
                    .liveliness()
                    .declare_subscriber(key.clone())
                    .history(true)
                    .await
                    .map_err(|e| ServiceError::Setup(format!("liveliness of {key}: {e}")))?,
            )
        }
    };
    let mut stopping = shutdown.clone();
    let mut result = Ok(());
    loop {
        tokio::select! {
            () = stopping.wait(), if result.is_ok() => break,
            sample = async {
                match announced.as_mut() {
                    Some(s) => s.recv_async().await.ok(),
                    None => std::future::pending().await,
                }
            } => {
                let Some(sample) = sample else {
                    announced = None;
                    continue;
                };
                if sample.kind() != zenoh::sample::SampleKind::Put {
                    continue;
                }
                let Some(parsed) = keys::parse(sample.key_expr().as_str()) else {
                    continue;
                };
                if parsed.service().is_some_and(|s| ROBOT_SERVICES.contains(&s)) {
                    start(parsed.robot_id, &mut tasks);
                }
            }
            Some(joined) = tasks.join_next() => {
                let joined = joined.map_err(|e| ServiceError::Setup(format!("a service task failed: {e}")));
                if let Err(e) = joined.and_then(|r| r) {
                    tracing::error!(error = %e, "an edge service stopped");
                    result = Err(e);
                    break;
                }
            }
        }
    }
    if result.is_err() {
        tasks.abort_all();
    }
    while let Some(joined) = tasks.join_next().await {
        if let Ok(Err(e)) = joined {
            tracing::warn!(error = %e, "an edge service stopped with an error");
        }
    }
    result
}

type ServiceTasks = tokio::task::JoinSet<Result<(), ServiceError>>;
