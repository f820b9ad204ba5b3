//! Operator commands: checked against what the gateway has seen, then published on Zenoh.
//! The HTTP routes and the WebSocket share these, so both answer exactly alike.

use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use axum::http::StatusCode;
use firefield_bus::{Bus, Clock, Publisher};
use firefield_core::fire::q_danger_w_m2;
use firefield_nodes::goal::GoalRefused;
use firefield_proto::RobotId;
use firefield_proto::keys::topic;
use firefield_proto::msg::{
    FieldConfig, FireSource, Goal, Header, OperatorFire, OperatorFireAction, PlanState, Stop,
};
use serde_json::{Value, json};
use tokio::sync::Mutex;

use crate::App;
use crate::http::{ApiError, Caller};
use crate::parse::{self, CommandError};
pub(crate) use crate::parse::{ConfigRequest, FireRequest, GoalRequest};
use crate::state::{Kind, Robot, Timed};

/// A command's answer: the HTTP status and the JSON body.
#[derive(Debug)]
pub(crate) struct Reply {
    pub status: StatusCode,
    pub body: Value,
}

impl Reply {
    fn new(status: StatusCode, body: Value) -> Self {
        Self { status, body }
    }
}

/// One robot's command publishers.
struct Publishers {
    goal: Publisher<Goal>,
    stop: Publisher<Stop>,
    config: Publisher<FieldConfig>,
    fires: Publisher<OperatorFire>,
}

/// Publishes commands for any robot, declaring its publishers on first use.
pub(crate) struct Commander {
    bus: Bus,
    clock: Arc<dyn Clock>,
    publishers: Mutex<HashMap<String, Arc<Publishers>>>,
    goals_sent: AtomicU64,
}

impl Commander {
    pub fn new(bus: Bus, clock: Arc<dyn Clock>) -> Self {
        Self {
            bus,
            clock,
            publishers: Mutex::new(HashMap::new()),
            goals_sent: AtomicU64::new(0),
        }
    }

    async fn publishers(&self, robot: &RobotId) -> Result<Arc<Publishers>, ApiError> {
        let mut map = self.publishers.lock().await;
        if let Some(p) = map.get(robot.as_str()) {
            return Ok(Arc::clone(p));
        }
        let bus = self.bus.with_robot(robot.clone());
        let p = Arc::new(Publishers {
            goal: bus.publisher(topic::GOAL, false).await.map_err(bus_error)?,
            stop: bus.publisher(topic::STOP, false).await.map_err(bus_error)?,
            // Config is state: late joiners (a restarted field service) must get it.
            config: bus
                .publisher(topic::FIELD_CONFIG, true)
                .await
                .map_err(bus_error)?,
            fires: bus
                .publisher(topic::OPERATOR_FIRES, false)
                .await
                .map_err(bus_error)?,
        });
        map.insert(robot.as_str().to_owned(), Arc::clone(&p));
        Ok(p)
    }

    fn header(&self, robot: &RobotId) -> Header {
        Header::map(self.clock.now_ns(), robot)
    }

    fn next_goal_id(&self) -> String {
        let n = self.goals_sent.fetch_add(1, Ordering::Relaxed) + 1;
        let ms = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_millis());
        format!("op-{ms}-{n}")
    }
}

// By value: it is used as `map_err(bus_error)`.
#[allow(clippy::needless_pass_by_value)]
fn bus_error(e: firefield_bus::BusError) -> ApiError {
    ApiError::new(
        StatusCode::SERVICE_UNAVAILABLE,
        format!("cannot publish on Zenoh: {e}"),
    )
}

fn unprocessable(message: impl Into<String>) -> ApiError {
    ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, message)
}

impl From<CommandError> for ApiError {
    fn from(e: CommandError) -> Self {
        Self::new(
            StatusCode::from_u16(e.status).unwrap_or(StatusCode::BAD_REQUEST),
            e.message,
        )
    }
}

/// The robot, which must have been seen on Zenoh.
pub(crate) fn known_robot(app: &App, robot_id: &str) -> Result<RobotId, ApiError> {
    let robot = RobotId::new(robot_id).map_err(|e| {
        ApiError::new(
            StatusCode::BAD_REQUEST,
            format!("robot id {robot_id:?}: {e}"),
        )
    })?;
    if app.fleet.read(robot.as_str(), |_| ()).is_none() {
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            format!("no robot {robot_id:?} has been seen on Zenoh"),
        ));
    }
    Ok(robot)
}

/// The caution and q_danger in force: the field service's (from `field/fires`), else the
/// config's, else the defaults.
fn danger(robot: &Robot) -> (f64, f64) {
    if let Some(f) = &robot.fires {
        return (f.value.caution, f.value.q_danger_w_m2);
    }
    let caution = robot.config.as_ref().map_or(1.0, |c| c.value.caution);
    (caution, q_danger_w_m2(caution))
}

/// Why `goal` may not be sent, given the current grid and heat field.
fn check_goal(robot: &Robot, x: f64, y: f64) -> Result<(), ApiError> {
    let (caution, q_danger) = danger(robot);
    firefield_nodes::goal::check_goal(
        robot.occupancy.as_ref().map(|o| o.value.as_ref()),
        robot.heat_flux.as_ref().map(|h| h.value.as_ref()),
        caution,
        q_danger,
        x,
        y,
    )
    .map_err(|refused| match refused {
        GoalRefused::NoMap => ApiError::new(StatusCode::CONFLICT, refused.to_string()),
        _ => unprocessable(refused.to_string()),
    })
}

/// Sends a goal, after checking it against the current map.
pub(crate) async fn goal(
    app: &App,
    robot_id: &str,
    caller: &Caller,
    req: &GoalRequest,
) -> Result<Reply, ApiError> {
    caller.require_operator()?;
    let robot = known_robot(app, robot_id)?;
    req.check()?;
    let (x, y) = (req.x_m, req.y_m);
    app.fleet
        .read(robot.as_str(), |r| check_goal(r, x, y))
        .unwrap_or(Ok(()))?;
    let commander = &app.commands;
    let publishers = commander.publishers(&robot).await?;
    let header = commander.header(&robot);
    let goal = Goal {
        stamp_ns: header.stamp_ns,
        frame_id: header.frame_id,
        robot_id: header.robot_id,
        goal_id: commander.next_goal_id(),
        x_m: x,
        y_m: y,
    };
    publishers.goal.put(&goal).await.map_err(bus_error)?;
    tracing::info!(robot = %robot, goal = %goal.goal_id, x_m = x, y_m = y, by = %caller.name, "goal sent");
    let body = json!({"goal_id": goal.goal_id, "x_m": x, "y_m": y});
    app.fleet.update(robot.as_str(), Kind::Goal, |r| {
        r.goal = Some(Timed::now(goal));
    });
    Ok(Reply::new(StatusCode::ACCEPTED, body))
}

/// Whether a plan state ends a goal.
fn is_final(state: PlanState) -> bool {
    matches!(
        state,
        PlanState::Reached
            | PlanState::NoPath
            | PlanState::GoalInHazard
            | PlanState::Cancelled
            | PlanState::Stopped
    )
}

/// Cancels the robot's active goal.
pub(crate) async fn cancel(app: &App, robot_id: &str, caller: &Caller) -> Result<Reply, ApiError> {
    caller.require_operator()?;
    let robot = known_robot(app, robot_id)?;
    let active = app
        .fleet
        .read(robot.as_str(), |r| {
            let goal = r.goal.as_ref().map(|g| g.value.goal_id.clone())?;
            let ended = r
                .status
                .as_ref()
                .filter(|s| s.value.goal_id == goal && is_final(s.value.state))
                .map(|s| s.value.state);
            Some((goal, ended))
        })
        .flatten();
    let goal_id = match active {
        None => {
            return Err(ApiError::new(
                StatusCode::CONFLICT,
                format!("robot {robot} has no goal to cancel"),
            ));
        }
        Some((goal, Some(state))) => {
            return Err(ApiError::new(
                StatusCode::CONFLICT,
                format!("goal {goal} has already ended ({state})"),
            ));
        }
        Some((goal, None)) => goal,
    };
    let publishers = app.commands.publishers(&robot).await?;
    let header = app.commands.header(&robot);
    let stop = Stop {
        stamp_ns: header.stamp_ns,
        frame_id: header.frame_id,
        robot_id: header.robot_id,
        reason: format!("cancelled by {}", caller.name),
        goal_id: goal_id.clone(),
    };
    publishers.stop.put(&stop).await.map_err(bus_error)?;
    tracing::info!(robot = %robot, goal = %goal_id, by = %caller.name, "goal cancelled");
    Ok(Reply::new(
        StatusCode::ACCEPTED,
        json!({"goal_id": goal_id}),
    ))
}

/// Stops the robot: it holds until a new goal.
pub(crate) async fn stop(app: &App, robot_id: &str, caller: &Caller) -> Result<Reply, ApiError> {
    caller.require_operator()?;
    let robot = known_robot(app, robot_id)?;
    let publishers = app.commands.publishers(&robot).await?;
    let header = app.commands.header(&robot);
    let stop = Stop {
        stamp_ns: header.stamp_ns,
        frame_id: header.frame_id,
        robot_id: header.robot_id,
        reason: format!("stop from {}", caller.name),
        goal_id: String::new(),
    };
    publishers.stop.put(&stop).await.map_err(bus_error)?;
    tracing::info!(robot = %robot, by = %caller.name, "stop sent");
    Ok(Reply::new(StatusCode::ACCEPTED, json!({})))
}

/// Sets the field service's live parameters.
pub(crate) async fn config(
    app: &App,
    robot_id: &str,
    caller: &Caller,
    req: &ConfigRequest,
) -> Result<Reply, ApiError> {
    caller.require_operator()?;
    let robot = known_robot(app, robot_id)?;
    let current = app
        .fleet
        .read(robot.as_str(), |r| {
            r.config.as_ref().map(|c| c.value.clone())
        })
        .flatten()
        .ok_or_else(|| {
            ApiError::new(
                StatusCode::CONFLICT,
                format!(
                    "no config/field of robot {robot} seen yet (the field service publishes it \
                     when it starts)"
                ),
            )
        })?;
    req.check()?;
    let caution = req.caution.unwrap_or(current.caution);
    let beta = req.beta.unwrap_or(current.beta);
    let robot_radius_m = req.robot_radius_m.unwrap_or(current.robot_radius_m);
    let header = app.commands.header(&robot);
    let config = FieldConfig {
        stamp_ns: header.stamp_ns,
        frame_id: header.frame_id,
        robot_id: header.robot_id,
        caution,
        beta,
        h_robot_m: current.h_robot_m,
        robot_radius_m,
    };
    let publishers = app.commands.publishers(&robot).await?;
    publishers.config.put(&config).await.map_err(bus_error)?;
    tracing::info!(robot = %robot, caution, beta, robot_radius_m, by = %caller.name, "field config sent");
    let body = json!({
        "caution": config.caution, "beta": config.beta, "h_robot_m": config.h_robot_m,
        "robot_radius_m": config.robot_radius_m, "stamp_ns": config.stamp_ns,
        "q_danger_w_m2": q_danger_w_m2(config.caution),
    });
    app.fleet.update(robot.as_str(), Kind::Config, |r| {
        r.config = Some(Timed::now(config));
    });
    Ok(Reply::new(StatusCode::OK, body))
}

/// Marks a known fire; answers with the id the field service gave it, if it did in time.
pub(crate) async fn add_fire(
    app: &App,
    robot_id: &str,
    caller: &Caller,
    req: &FireRequest,
) -> Result<Reply, ApiError> {
    caller.require_operator()?;
    let robot = known_robot(app, robot_id)?;
    req.check()?;
    let (x, y, power_w) = (req.x_m, req.y_m, req.power_w);
    let before = fire_ids(app, &robot);
    // Listen before sending, so the answer cannot slip past.
    let mut updates = app.fleet.subscribe();
    let publishers = app.commands.publishers(&robot).await?;
    let header = app.commands.header(&robot);
    let msg = OperatorFire {
        stamp_ns: header.stamp_ns,
        frame_id: header.frame_id,
        robot_id: header.robot_id,
        action: OperatorFireAction::Add {
            fire_id: None,
            x_m: x,
            y_m: y,
            power_w,
        },
    };
    publishers.fires.put(&msg).await.map_err(bus_error)?;
    tracing::info!(robot = %robot, x_m = x, y_m = y, power_w, by = %caller.name, "operator fire sent");
    let find = |r: &Robot| {
        r.fires.as_ref().and_then(|f| {
            f.value
                .fires
                .iter()
                .find(|f| {
                    f.source == FireSource::Operator
                        && !before.contains(&f.id)
                        && (f.x_m - x).hypot(f.y_m - y) < 1e-3
                })
                .map(|f| f.id)
        })
    };
    let deadline = tokio::time::Instant::now() + app.options.fire_confirm_timeout;
    let fire_id = loop {
        match tokio::time::timeout_at(deadline, updates.recv()).await {
            Ok(Ok(u)) if u.robot_id == robot.as_str() && u.kind == Kind::Fires => {
                if let Some(id) = app.fleet.read(robot.as_str(), find).flatten() {
                    break Some(id);
                }
            }
            Ok(Ok(_) | Err(tokio::sync::broadcast::error::RecvError::Lagged(_))) => {
                if let Some(id) = app.fleet.read(robot.as_str(), find).flatten() {
                    break Some(id);
                }
            }
            Ok(Err(tokio::sync::broadcast::error::RecvError::Closed)) | Err(_) => break None,
        }
    };
    Ok(Reply::new(
        StatusCode::ACCEPTED,
        json!({"fire_id": fire_id, "x_m": x, "y_m": y, "power_w": power_w}),
    ))
}

/// Clears a fire (observed or operator) from the fire map.
pub(crate) async fn clear_fire(
    app: &App,
    robot_id: &str,
    caller: &Caller,
    fire_id: &str,
) -> Result<Reply, ApiError> {
    caller.require_operator()?;
    let robot = known_robot(app, robot_id)?;
    let fire_id = parse::fire_id(fire_id)?;
    let known = fire_ids(app, &robot);
    if !known.contains(&fire_id) {
        let list = if known.is_empty() {
            "none".to_owned()
        } else {
            known
                .iter()
                .map(u32::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        };
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            format!("robot {robot} has no fire {fire_id} (its fires: {list})"),
        ));
    }
    let publishers = app.commands.publishers(&robot).await?;
    let header = app.commands.header(&robot);
    let msg = OperatorFire {
        stamp_ns: header.stamp_ns,
        frame_id: header.frame_id,
        robot_id: header.robot_id,
        action: OperatorFireAction::Clear { fire_id },
    };
    publishers.fires.put(&msg).await.map_err(bus_error)?;
    tracing::info!(robot = %robot, fire = fire_id, by = %caller.name, "fire cleared");
    Ok(Reply::new(
        StatusCode::ACCEPTED,
        json!({"fire_id": fire_id}),
    ))
}

/// The ids of the fires the gateway last saw for `robot`.
fn fire_ids(app: &App, robot: &RobotId) -> Vec<u32> {
    app.fleet
        .read(robot.as_str(), |r| {
            r.fires
                .as_ref()
                .map(|f| f.value.fires.iter().map(|f| f.id).collect())
                .unwrap_or_default()
        })
        .unwrap_or_default()
}
