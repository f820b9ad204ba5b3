//! The gateway's operator commands: the JSON bodies of its HTTP routes and the messages of
//! its WebSocket, through the parser and the value checks the gateway runs
//! (`firefield_gateway::parse`).
//!
//! The first byte of an input picks what the rest is (its value modulo 4): the body of
//! `POST .../goal`, of `PUT .../config`, of `POST .../fires`, or a WebSocket text message.
//! What is accepted must:
//! - hold only finite numbers, each within the range the gateway documents;
//! - serialise back to JSON that parses and checks to the same command;
//!
//! and a refusal must be a 400 or a 422 with a message.

use firefield_gateway::parse::{
    self, Command, CommandError, FireRequest, GoalRequest, MAX_BETA, MAX_CAUTION, MAX_FIRE_POWER_W,
    MAX_GRID_HZ, MAX_ROBOT_RADIUS_M, Route,
};
use serde_json::json;

use crate::{Outcome, Verdict, Violation, ensure};

const TARGET: &str = "gateway_json";

/// What an input's first byte selects.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Surface {
    /// The body of an HTTP route.
    Http(Route),
    /// A WebSocket text message.
    WebSocket,
}

impl Surface {
    /// The selector byte of each, as seeds write it.
    pub(crate) const fn selector(self) -> u8 {
        match self {
            Self::Http(Route::Goal) => 0,
            Self::Http(Route::Config) => 1,
            Self::Http(Route::AddFire) => 2,
            Self::WebSocket => 3,
        }
    }

    fn of(selector: u8) -> Self {
        match selector % 4 {
            0 => Self::Http(Route::Goal),
            1 => Self::Http(Route::Config),
            2 => Self::Http(Route::AddFire),
            _ => Self::WebSocket,
        }
    }
}

/// `gateway_json`: see the module.
///
/// # Errors
/// A [`Violation`] when an invariant does not hold.
pub fn gateway_json(data: &[u8]) -> Outcome {
    let violation = |what: String| Violation {
        target: TARGET,
        what,
    };
    let Some((&selector, body)) = data.split_first() else {
        return Ok(Verdict::Refused);
    };
    let surface = Surface::of(selector);
    let parsed = match surface {
        Surface::Http(route) => parse::parse_command(route, body),
        Surface::WebSocket => {
            // A WebSocket text frame is UTF-8 by the protocol; other bytes never reach the
            // parser.
            let Ok(text) = std::str::from_utf8(body) else {
                return Ok(Verdict::Refused);
            };
            match parse::parse_client_message(text) {
                Ok(request) => request.command.check().map(|()| request.command),
                Err((_, e)) => Err(e),
            }
        }
    };
    match parsed {
        Err(e) => {
            refusal(&e).map_err(violation)?;
            Ok(Verdict::Refused)
        }
        Ok(command) => {
            values(&command).map_err(violation)?;
            round_trip(surface, &command).map_err(violation)?;
            Ok(Verdict::Accepted)
        }
    }
}

fn refusal(e: &CommandError) -> Result<(), String> {
    ensure(matches!(e.status, 400 | 422), || {
        format!(
            "refused with status {}, not 400 or 422: {}",
            e.status, e.message
        )
    })?;
    ensure(!e.message.trim().is_empty(), || {
        format!("refused ({}) with no message", e.status)
    })
}

fn within(name: &str, v: f64, lo: f64, hi: f64) -> Result<(), String> {
    ensure(v.is_finite() && (lo..=hi).contains(&v), || {
        format!("accepted {name} = {v}, outside [{lo}, {hi}]")
    })
}

fn values(command: &Command) -> Result<(), String> {
    match command {
        Command::Goal(GoalRequest { x_m, y_m }) => {
            within("x_m", *x_m, f64::MIN, f64::MAX)?;
            within("y_m", *y_m, f64::MIN, f64::MAX)
        }
        Command::Config(c) => {
            if let Some(v) = c.caution {
                within("caution", v, 0.0, MAX_CAUTION)?;
            }
            if let Some(v) = c.beta {
                within("beta", v, 0.0, MAX_BETA)?;
            }
            if let Some(v) = c.robot_radius_m {
                within("robot_radius_m", v, 0.0, MAX_ROBOT_RADIUS_M)?;
            }
            Ok(())
        }
        Command::AddFire(FireRequest { x_m, y_m, power_w }) => {
            within("x_m", *x_m, f64::MIN, f64::MAX)?;
            within("y_m", *y_m, f64::MIN, f64::MAX)?;
            within("power_w", *power_w, f64::MIN_POSITIVE, MAX_FIRE_POWER_W)
        }
        Command::ClearFire { fire_id } => ensure(parse::fire_id(fire_id).is_ok(), || {
            format!("accepted fire id {fire_id:?}, which is not a number")
        }),
        Command::Subscribe { grid_hz } => {
            within("grid_hz", *grid_hz, 0.0, f64::MAX)?;
            let rate = parse::grid_hz(Some(*grid_hz)).map_err(|e| e.to_string())?;
            within("the grid rate granted", rate, 0.0, MAX_GRID_HZ)
        }
        Command::Cancel | Command::Stop => Ok(()),
    }
}

/// The command as JSON again, in the form the surface takes.
fn to_json(surface: Surface, command: &Command) -> Result<serde_json::Value, String> {
    let value = |v: Result<serde_json::Value, serde_json::Error>| v.map_err(|e| e.to_string());
    let mut v = match command {
        Command::Goal(g) => value(serde_json::to_value(g))?,
        Command::Config(c) => value(serde_json::to_value(c))?,
        Command::AddFire(f) => value(serde_json::to_value(f))?,
        Command::ClearFire { fire_id } => json!({"fire_id": fire_id}),
        Command::Subscribe { grid_hz } => json!({"grid_hz": grid_hz}),
        Command::Cancel | Command::Stop => json!({}),
    };
    if surface == Surface::WebSocket {
        let kind = match command {
            Command::Goal(_) => "goal",
            Command::Config(_) => "config",
            Command::AddFire(_) => "fire_add",
            Command::ClearFire { .. } => "fire_clear",
            Command::Subscribe { .. } => "subscribe",
            Command::Cancel => "cancel",
            Command::Stop => "stop",
        };
        if let Some(map) = v.as_object_mut() {
            map.insert("type".to_owned(), json!(kind));
            map.insert("request_id".to_owned(), json!("again"));
        }
    }
    Ok(v)
}

fn round_trip(surface: Surface, command: &Command) -> Result<(), String> {
    let text = to_json(surface, command)?.to_string();
    let again = match surface {
        Surface::Http(route) => parse::parse_command(route, text.as_bytes()),
        Surface::WebSocket => match parse::parse_client_message(&text) {
            Ok(request) => request.command.check().map(|()| request.command),
            Err((_, e)) => Err(e),
        },
    };
    match again {
        Ok(same) if same == *command => Ok(()),
        Ok(other) => Err(format!("{command:?} as JSON ({text}) parses to {other:?}")),
        Err(e) => Err(format!("{command:?} as JSON ({text}) is refused: {e}")),
    }
}
