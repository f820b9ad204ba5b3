//! Operator command bodies, parsed and checked without a running gateway: the HTTP routes and
//! the WebSocket call these, and so do the fuzz targets (`fuzz/harness`), so that what is
//! fuzzed is exactly what the gateway runs on a request.
//!
//! Parsing is in two steps, because the gateway answers in this order: the shape of the body
//! first (a body that is not a command is refused before anything else), then who is asking
//! and which robot, and only then the values ([`Command::check`]: finite numbers within the
//! ranges below). [`parse_command`] does both steps at once, for tools and fuzzers.
//!
//! ```
//! use firefield_gateway::parse::{Command, Route, parse_command};
//! let cmd = parse_command(Route::Goal, br#"{"x_m": 3.5, "y_m": -1.0}"#).unwrap();
//! assert!(matches!(cmd, Command::Goal(g) if g.x_m == 3.5));
//! let err = parse_command(Route::Config, br#"{"caution": 1000}"#).unwrap_err();
//! assert_eq!(err.status, 422);
//! ```

use std::fmt;

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// The largest caution accepted (q_danger = 25 W/m² at 100).
pub const MAX_CAUTION: f64 = 100.0;
/// The largest β accepted.
pub const MAX_BETA: f64 = 1.0e6;
/// The largest robot radius accepted, m.
pub const MAX_ROBOT_RADIUS_M: f64 = 5.0;
/// The largest operator fire accepted, W (a large warehouse fire is tens of MW).
pub const MAX_FIRE_POWER_W: f64 = 1.0e9;
/// Grid rate of a WebSocket when the client does not ask for one, Hz.
pub const DEFAULT_GRID_HZ: f64 = 2.0;
/// The fastest grid rate a WebSocket client may ask for, Hz (faster asks get this).
pub const MAX_GRID_HZ: f64 = 10.0;

/// A refused command: the HTTP status the gateway answers with, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CommandError {
    /// 400 (not JSON, not a command), 422 (a command whose values are refused).
    pub status: u16,
    /// What is wrong, for the operator.
    pub message: String,
}

impl CommandError {
    fn bad_request(message: impl Into<String>) -> Self {
        Self {
            status: 400,
            message: message.into(),
        }
    }

    fn unprocessable(message: impl Into<String>) -> Self {
        Self {
            status: 422,
            message: message.into(),
        }
    }
}

impl fmt::Display for CommandError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {}", self.status, self.message)
    }
}

impl std::error::Error for CommandError {}

/// `POST .../goal`: `{x_m, y_m}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalRequest {
    /// Map x, m.
    pub x_m: f64,
    /// Map y, m.
    pub y_m: f64,
}

/// `PUT .../config`: any of the three; the others keep their current value.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfigRequest {
    /// 0 to [`MAX_CAUTION`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub caution: Option<f64>,
    /// 0 to [`MAX_BETA`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beta: Option<f64>,
    /// 0 to [`MAX_ROBOT_RADIUS_M`], m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot_radius_m: Option<f64>,
}

/// `POST .../fires`: `{x_m, y_m, power_w}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FireRequest {
    /// Map x, m.
    pub x_m: f64,
    /// Map y, m.
    pub y_m: f64,
    /// More than 0, at most [`MAX_FIRE_POWER_W`], W.
    pub power_w: f64,
}

/// A command, as an HTTP body or a WebSocket message carries it.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Send the robot to a point.
    Goal(GoalRequest),
    /// Cancel the active goal.
    Cancel,
    /// Stop the robot.
    Stop,
    /// Set the field service's live parameters.
    Config(ConfigRequest),
    /// Mark a known fire.
    AddFire(FireRequest),
    /// Clear a fire; the id as the client gave it (a number, or a string of one).
    ClearFire {
        /// The fire's id.
        fire_id: String,
    },
    /// WebSocket only: change the rate of grid updates, Hz (0: no grids).
    Subscribe {
        /// The rate asked for.
        grid_hz: f64,
    },
}

/// The HTTP routes that take a JSON body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Route {
    /// `POST /api/v1/robots/{id}/goal`.
    Goal,
    /// `PUT /api/v1/robots/{id}/config`.
    Config,
    /// `POST /api/v1/robots/{id}/fires`.
    AddFire,
}

impl Route {
    /// Every route with a body.
    pub const ALL: [Self; 3] = [Self::Goal, Self::Config, Self::AddFire];
}

fn finite(name: &str, v: f64) -> Result<f64, CommandError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(CommandError::unprocessable(format!(
            "{name} must be a finite number, not {v}"
        )))
    }
}

fn in_range(name: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<f64, CommandError> {
    finite(name, v)?;
    if (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(CommandError::unprocessable(format!(
            "{name} = {v}{unit} is out of range: give {lo}{unit} to {hi}{unit}"
        )))
    }
}

impl GoalRequest {
    /// Both coordinates finite (whether the goal is on the map is the gateway's to check).
    ///
    /// # Errors
    /// 422 naming the coordinate that is not a finite number.
    pub fn check(&self) -> Result<(), CommandError> {
        finite("x_m", self.x_m)?;
        finite("y_m", self.y_m)?;
        Ok(())
    }
}

impl ConfigRequest {
    /// Every value given is finite and in range.
    ///
    /// # Errors
    /// 422 naming the first value out of range.
    pub fn check(&self) -> Result<(), CommandError> {
        if let Some(v) = self.caution {
            in_range("caution", v, 0.0, MAX_CAUTION, "")?;
        }
        if let Some(v) = self.beta {
            in_range("beta", v, 0.0, MAX_BETA, "")?;
        }
        if let Some(v) = self.robot_radius_m {
            in_range("robot_radius_m", v, 0.0, MAX_ROBOT_RADIUS_M, " m")?;
        }
        Ok(())
    }
}

impl FireRequest {
    /// Finite coordinates and a power in (0, [`MAX_FIRE_POWER_W`]].
    ///
    /// # Errors
    /// 422 naming the value refused.
    pub fn check(&self) -> Result<(), CommandError> {
        finite("x_m", self.x_m)?;
        finite("y_m", self.y_m)?;
        let power_w = finite("power_w", self.power_w)?;
        if power_w > 0.0 && power_w <= MAX_FIRE_POWER_W {
            Ok(())
        } else {
            Err(CommandError::unprocessable(format!(
                "power_w = {power_w} W is out of range: give more than 0 W and at most \
                 {MAX_FIRE_POWER_W:e} W"
            )))
        }
    }
}

/// A fire id as a client gives it: a number.
///
/// # Errors
/// 400 when it is not one.
pub fn fire_id(raw: &str) -> Result<u32, CommandError> {
    raw.parse().map_err(|_| {
        CommandError::bad_request(format!("fire id {raw:?} is not a fire id (a number)"))
    })
}

/// The grid rate a WebSocket client asks for, capped at [`MAX_GRID_HZ`]; none asked:
/// [`DEFAULT_GRID_HZ`].
///
/// # Errors
/// 400 for a negative or non-finite rate.
pub fn grid_hz(requested: Option<f64>) -> Result<f64, CommandError> {
    match requested {
        None => Ok(DEFAULT_GRID_HZ),
        Some(hz) if hz.is_finite() && hz >= 0.0 => Ok(hz.min(MAX_GRID_HZ)),
        Some(hz) => Err(CommandError::bad_request(format!(
            "grid_hz = {hz}: give a rate from 0 (no grids) to {MAX_GRID_HZ} Hz"
        ))),
    }
}

impl Command {
    /// The value checks, which the gateway makes after the shape, the caller and the robot.
    ///
    /// # Errors
    /// The refusal the gateway answers with.
    pub fn check(&self) -> Result<(), CommandError> {
        match self {
            Self::Goal(g) => g.check(),
            Self::Config(c) => c.check(),
            Self::AddFire(f) => f.check(),
            Self::ClearFire { fire_id: id } => fire_id(id).map(drop),
            Self::Subscribe { grid_hz: hz } => grid_hz(Some(*hz)).map(drop),
            Self::Cancel | Self::Stop => Ok(()),
        }
    }
}

/// A JSON body error as the HTTP routes answer it: 400 when it is not JSON, 422 when it is
/// JSON of the wrong shape.
fn body_error(e: &serde_json::Error) -> CommandError {
    match e.classify() {
        serde_json::error::Category::Data => {
            CommandError::unprocessable(format!("bad JSON body: {e}"))
        }
        _ => CommandError::bad_request(format!("bad JSON body: {e}")),
    }
}

/// The body of an HTTP route, shape only.
///
/// # Errors
/// 400 for what is not JSON, 422 for JSON that is not this route's body.
pub fn parse_body(route: Route, body: &[u8]) -> Result<Command, CommandError> {
    let e = |e: serde_json::Error| body_error(&e);
    Ok(match route {
        Route::Goal => Command::Goal(serde_json::from_slice(body).map_err(e)?),
        Route::Config => Command::Config(serde_json::from_slice(body).map_err(e)?),
        Route::AddFire => Command::AddFire(serde_json::from_slice(body).map_err(e)?),
    })
}

/// The body of an HTTP route, parsed and checked: what the gateway would publish for an
/// operator on a known robot (before the checks against the robot's map).
///
/// # Errors
/// The refusal the gateway answers with.
pub fn parse_command(route: Route, body: &[u8]) -> Result<Command, CommandError> {
    let command = parse_body(route, body)?;
    command.check()?;
    Ok(command)
}

/// What a WebSocket client sends.
#[derive(Debug, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
enum ClientMessage {
    Subscribe {
        grid_hz: f64,
    },
    Goal {
        x_m: f64,
        y_m: f64,
    },
    Cancel,
    Stop,
    Config {
        caution: Option<f64>,
        beta: Option<f64>,
        robot_radius_m: Option<f64>,
    },
    FireAdd {
        x_m: f64,
        y_m: f64,
        power_w: f64,
    },
    FireClear {
        fire_id: Value,
    },
}

/// A WebSocket command and the `request_id` its reply must carry.
#[derive(Debug, Clone, PartialEq)]
pub struct ClientRequest {
    /// Whatever the client sent as `request_id` (null when none).
    pub request_id: Value,
    /// The command, shape only ([`Command::check`] is still to be made).
    pub command: Command,
}

/// A WebSocket text message, shape only.
///
/// # Errors
/// 400, with the `request_id` to answer to (null when the message is not even JSON).
pub fn parse_client_message(text: &str) -> Result<ClientRequest, (Value, CommandError)> {
    let value: Value = serde_json::from_str(text).map_err(|e| {
        (
            Value::Null,
            CommandError::bad_request(format!("not JSON: {e}")),
        )
    })?;
    let request_id = value.get("request_id").cloned().unwrap_or(Value::Null);
    let message: ClientMessage = match serde_json::from_value(value) {
        Ok(m) => m,
        Err(e) => {
            return Err((
                request_id,
                CommandError::bad_request(format!("not a command: {e}")),
            ));
        }
    };
    let command = match message {
        ClientMessage::Subscribe { grid_hz } => Command::Subscribe { grid_hz },
        ClientMessage::Goal { x_m, y_m } => Command::Goal(GoalRequest { x_m, y_m }),
        ClientMessage::Cancel => Command::Cancel,
        ClientMessage::Stop => Command::Stop,
        ClientMessage::Config {
            caution,
            beta,
            robot_radius_m,
        } => Command::Config(ConfigRequest {
            caution,
            beta,
            robot_radius_m,
        }),
        ClientMessage::FireAdd { x_m, y_m, power_w } => {
            Command::AddFire(FireRequest { x_m, y_m, power_w })
        }
        ClientMessage::FireClear { fire_id } => Command::ClearFire {
            fire_id: match fire_id {
                Value::String(s) => s,
                other => other.to_string(),
            },
        },
    };
    Ok(ClientRequest {
        request_id,
        command,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn bodies_are_refused_like_the_http_routes_refuse_them() {
        assert_eq!(parse_command(Route::Goal, b"{").unwrap_err().status, 400);
        assert_eq!(parse_command(Route::Goal, b"").unwrap_err().status, 400);
        assert_eq!(
            parse_command(Route::Goal, br#"{"x_m": 1}"#)
                .unwrap_err()
                .status,
            422
        );
        assert_eq!(
            parse_command(Route::Goal, br#"{"x_m": 1, "y_m": 2, "z_m": 0}"#)
                .unwrap_err()
                .status,
            422
        );
        assert_eq!(
            parse_command(Route::Config, br#"{"beta": -1}"#)
                .unwrap_err()
                .message,
            "beta = -1 is out of range: give 0 to 1000000"
        );
        assert_eq!(
            parse_command(Route::AddFire, br#"{"x_m": 0, "y_m": 0, "power_w": 0}"#)
                .unwrap_err()
                .status,
            422
        );
        assert_eq!(
            parse_command(Route::Config, b"{}").unwrap(),
            Command::Config(ConfigRequest::default())
        );
    }

    #[test]
    fn websocket_messages_keep_their_request_id_when_refused() {
        let (id, e) = parse_client_message(r#"{"type": "fly", "request_id": "r1"}"#).unwrap_err();
        assert_eq!((id, e.status), (Value::from("r1"), 400));
        let (id, _) = parse_client_message("not json").unwrap_err();
        assert_eq!(id, Value::Null);
        let ok = parse_client_message(r#"{"type": "fire_clear", "request_id": 7, "fire_id": 3}"#)
            .unwrap();
        assert_eq!(ok.request_id, Value::from(7));
        assert_eq!(
            ok.command,
            Command::ClearFire {
                fire_id: "3".into()
            }
        );
        assert!(ok.command.check().is_ok());
        let bad = Command::ClearFire {
            fire_id: "-1".into(),
        };
        assert_eq!(bad.check().unwrap_err().status, 400);
    }
}
