//! `GET /api/v1/robots/{id}/stream`: every update of one robot as it happens, the fleet around
//! it, and commands.

use std::sync::Arc;
use std::time::Duration;

use axum::extract::rejection::QueryRejection;
use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::Response;
use serde_json::{Value, json};
use tokio::sync::{Semaphore, broadcast, mpsc};
use tokio::time::Instant;

use crate::App;
use crate::commands::{self, Reply};
use crate::http::{self, ApiError, Caller, StreamQuery};
use crate::parse::{self, ClientRequest, Command};
use crate::state::{self, GridMessage, Kind};
use firefield_proto::msg::Grid;

/// Commands of one connection running at once.
const MAX_IN_FLIGHT: usize = 8;

/// `fleet` messages a second at most: the other robots move on the map about this often.
const FLEET_HZ: f64 = 2.0;

/// A message sent at most `hz` times a second, and only after a change: the grids, the fleet.
#[derive(Debug)]
struct Throttle {
    /// Something changed since the last send.
    dirty: bool,
    /// The earliest the next send may go.
    next: Instant,
}

impl Throttle {
    /// A throttle whose first send may go at once (when `dirty`).
    fn new(dirty: bool) -> Self {
        Self {
            dirty,
            next: Instant::now(),
        }
    }

    fn mark(&mut self) {
        self.dirty = true;
    }

    /// Whether a send waits for its time (nothing does at 0 Hz).
    fn armed(&self, hz: f64) -> bool {
        self.dirty && hz > 0.0
    }

    /// A send goes now: the next one no sooner than `1 / hz` from now.
    fn fired(&mut self, hz: f64) {
        self.dirty = false;
        self.next = Instant::now() + Duration::from_secs_f64(1.0 / hz);
    }
}

fn grid_hz(requested: Option<f64>) -> Result<f64, ApiError> {
    parse::grid_hz(requested).map_err(ApiError::from)
}

/// A browser page from another site must not drive the robot with the operator's token: the
/// `Origin` of a browser's WebSocket must be the gateway's own (or one allowed explicitly).
/// Clients that are not browsers send no `Origin`.
fn check_origin(app: &App, headers: &HeaderMap) -> Result<(), ApiError> {
    let Some(origin) = headers.get(header::ORIGIN) else {
        return Ok(());
    };
    let origin = origin.to_str().unwrap_or("");
    if app.options.allowed_origins.iter().any(|o| o == origin) {
        return Ok(());
    }
    let origin_host = origin
        .strip_prefix("http://")
        .or_else(|| origin.strip_prefix("https://"));
    match (origin_host, http::host(headers)) {
        (Some(o), Some(host)) if o.eq_ignore_ascii_case(host) => Ok(()),
        _ => Err(ApiError::new(
            StatusCode::FORBIDDEN,
            format!("WebSocket origin {origin:?} is not allowed (only the gateway's own page)"),
        )),
    }
}

pub(crate) async fn upgrade(
    State(app): State<App>,
    caller: Caller,
    crate::http::Params(id): crate::http::Params<String>,
    query: Result<Query<StreamQuery>, QueryRejection>,
    headers: HeaderMap,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Result<Response, ApiError> {
    let query = http::stream_query(query)?;
    let hz = grid_hz(query.grid_hz)?;
    let robot = commands::known_robot(&app, &id)?;
    check_origin(&app, &headers)?;
    let ws = ws.map_err(|e| {
        ApiError::new(
            e.status(),
            format!("this is a WebSocket endpoint: {}", e.body_text()),
        )
    })?;
    let limit = app.options.ws_message_limit_bytes;
    Ok(ws
        .max_message_size(limit)
        .max_frame_size(limit)
        .on_upgrade(move |socket| async move {
            Stream {
                app,
                robot_id: robot.as_str().to_owned(),
                caller,
                grid_hz: hz,
                grid_updates: query.grid_updates.unwrap_or(false),
                sent: None,
                fleet_sent: None,
                socket,
            }
            .run()
            .await;
        }))
}

fn reply_json(request_id: &Value, reply: Result<Reply, ApiError>) -> Value {
    let (status, body) = match reply {
        Ok(r) => (r.status, r.body),
        Err(e) => (e.status, e.body()),
    };
    json!({"type": "reply", "request_id": request_id, "status": status.as_u16(), "body": body})
}

struct Stream {
    app: App,
    robot_id: String,
    caller: Caller,
    grid_hz: f64,
    /// Changes go as `grid_update` windows on the grids last sent (asked for with
    /// `grid_updates=true`; a client that knows only `grid` gets every grid whole).
    grid_updates: bool,
    /// The occupancy and heat flux the client was last sent: the base of the next update.
    sent: Option<(Arc<Grid>, Option<Arc<Grid>>)>,
    /// The fleet last sent, without its ages ([`state::fleet_without_ages`]).
    fleet_sent: Option<Value>,
    socket: WebSocket,
}

impl Stream {
    async fn send(&mut self, v: &Value) -> bool {
        self.socket
            .send(Message::Text(v.to_string().into()))
            .await
            .is_ok()
    }

    /// The piece of state `kind` names, as its stream message; `None` for the grids, which go
    /// throttled, as a window or whole ([`Self::grid_piece`]).
    fn piece(&self, kind: Kind) -> Option<Value> {
        let (name, view): (&str, fn(&state::Robot) -> Value) = match kind {
            Kind::Pose => ("pose", state::pose_view),
            Kind::Goal => ("goal", state::goal_view),
            Kind::Path => ("path", state::path_view),
            Kind::Status => ("status", state::status_view),
            Kind::RobotStatus => ("robot_status", state::robot_status_view),
            Kind::Fires => ("fires", state::fires_view),
            Kind::Config => ("config", state::config_view),
            Kind::Services => ("services", state::services_view),
            Kind::Grid | Kind::FleetFires => return None,
        };
        let value = self.app.fleet.read(&self.robot_id, view)?;
        Some(json!({"type": name, name: value}))
    }

    /// The robot's grids as the next `grid` or `grid_update` message (`None`: no grid yet, or
    /// nothing changed since the last sent). The grids are taken out of the fleet's lock
    /// first: their encoding does not hold up the ingest.
    fn grid_piece(&mut self) -> Option<Value> {
        let (g, flux) = self.app.fleet.read(&self.robot_id, state::grid_layers)??;
        if let (true, Some((sent_g, sent_flux))) = (self.grid_updates, &self.sent) {
            match state::grid_update_json((sent_g, sent_flux.as_deref()), &g, flux.as_deref()) {
                GridMessage::Unchanged => return None,
                GridMessage::Update(v) => {
                    self.sent = Some((g, flux));
                    return Some(json!({"type": "grid_update", "grid_update": v}));
                }
                GridMessage::Full => {}
            }
        }
        let v = state::grid_cells_json(&g, flux.as_deref());
        self.sent = Some((g, flux));
        Some(json!({"type": "grid", "grid": v}))
    }

    /// The next `fleet` message: `None` when the fleet is as last sent but for its ages.
    fn fleet_piece(&mut self) -> Option<Value> {
        let view = self.app.fleet.fleet_view();
        let seen = state::fleet_without_ages(&view);
        if self.fleet_sent.as_ref() == Some(&seen) {
            return None;
        }
        self.fleet_sent = Some(seen);
        Some(json!({"type": "fleet", "fleet": view}))
    }

    fn snapshot(&self) -> Option<Value> {
        self.app
            .fleet
            .read(&self.robot_id, |r| state::state_view(&self.robot_id, r))
            .map(|s| json!({"type": "state", "state": s}))
    }

    async fn run(mut self) {
        // Listen first, then send the snapshot: nothing between the two is lost.
        let mut updates = self.app.fleet.subscribe();
        let mut closing = self.app.closing.subscribe();
        let (replies_tx, mut replies) = mpsc::channel::<Value>(MAX_IN_FLIGHT);
        let in_flight = Arc::new(Semaphore::new(MAX_IN_FLIGHT));
        let hello = json!({
            "type": "hello", "robot_id": self.robot_id, "role": self.caller.role.as_str(),
            "grid_hz": self.grid_hz, "grid_updates": self.grid_updates,
        });
        if !self.send(&hello).await {
            return;
        }
        if let Some(s) = self.snapshot() {
            if !self.send(&s).await {
                return;
            }
        }
        let mut grids = Throttle::new(
            self.app
                .fleet
                .read(&self.robot_id, |r| r.occupancy.is_some())
                .unwrap_or(false),
        );
        // The fleet as it is goes first, then as it changes.
        let mut fleet = Throttle::new(true);
        loop {
            let grids_on = grids.armed(self.grid_hz);
            let fleet_on = fleet.armed(FLEET_HZ);
            tokio::select! {
                _ = closing.changed() => {
                    let _ = self.socket.send(Message::Close(None)).await;
                    break;
                }
                incoming = self.socket.recv() => match incoming {
                    Some(Ok(Message::Text(text))) => {
                        self.command(text.as_str(), &replies_tx, &in_flight).await;
                    }
                    Some(Ok(Message::Binary(_))) => {
                        let v = reply_json(&Value::Null, Err(ApiError::new(StatusCode::BAD_REQUEST, "send commands as JSON text frames")));
                        if !self.send(&v).await { break; }
                    }
                    Some(Ok(Message::Ping(_) | Message::Pong(_))) => {}
                    Some(Ok(Message::Close(_)) | Err(_)) | None => break,
                },
                Some(reply) = replies.recv() => {
                    if !self.send(&reply).await { break; }
                }
                update = updates.recv() => match update {
                    Ok(u) => {
                        // Any change may be the fleet's: a new robot, one that moved, the
                        // fleet's fires. The fleet view tells, when it is next due.
                        fleet.mark();
                        if u.robot_id != self.robot_id {
                            continue;
                        }
                        if u.kind == Kind::Grid {
                            grids.mark();
                        } else if let Some(v) = self.piece(u.kind) {
                            if !self.send(&v).await { break; }
                        }
                    }
                    Err(broadcast::error::RecvError::Lagged(missed)) => {
                        // Too slow: the newest whole state replaces what was missed.
                        tracing::debug!(robot = %self.robot_id, missed, "stream lagged; sending the state again");
                        grids.mark();
                        fleet.mark();
                        if let Some(s) = self.snapshot() {
                            if !self.send(&s).await { break; }
                        }
                    }
                    Err(broadcast::error::RecvError::Closed) => break,
                },
                () = tokio::time::sleep_until(grids.next), if grids_on => {
                    grids.fired(self.grid_hz);
                    if let Some(v) = self.grid_piece() {
                        if !self.send(&v).await { break; }
                    }
                }
                () = tokio::time::sleep_until(fleet.next), if fleet_on => {
                    fleet.fired(FLEET_HZ);
                    if let Some(v) = self.fleet_piece() {
                        if !self.send(&v).await { break; }
                    }
                }
            }
        }
        tracing::debug!(robot = %self.robot_id, "stream closed");
    }

    /// Runs one client message; the reply comes back through `replies`.
    async fn command(
        &mut self,
        text: &str,
        replies: &mpsc::Sender<Value>,
        in_flight: &Arc<Semaphore>,
    ) {
        let ClientRequest {
            request_id,
            command,
        } = match parse::parse_client_message(text) {
            Ok(request) => request,
            Err((request_id, e)) => {
                let v = reply_json(&request_id, Err(e.into()));
                self.send(&v).await;
                return;
            }
        };
        if let Command::Subscribe { grid_hz: hz } = command {
            match grid_hz(Some(hz)) {
                Ok(hz) => {
                    self.grid_hz = hz;
                    let v = reply_json(
                        &request_id,
                        Ok(Reply {
                            status: StatusCode::OK,
                            body: json!({"grid_hz": hz}),
                        }),
                    );
                    self.send(&v).await;
                }
                Err(e) => {
                    let v = reply_json(&request_id, Err(e));
                    self.send(&v).await;
                }
            }
            return;
        }
        let Ok(permit) = Arc::clone(in_flight).try_acquire_owned() else {
            let v = reply_json(
                &request_id,
                Err(ApiError::new(
                    StatusCode::TOO_MANY_REQUESTS,
                    format!("more than {MAX_IN_FLIGHT} commands in flight"),
                )),
            );
            self.send(&v).await;
            return;
        };
        let (app, robot, caller, replies) = (
            self.app.clone(),
            self.robot_id.clone(),
            self.caller.clone(),
            replies.clone(),
        );
        tokio::spawn(async move {
            let reply = match &command {
                Command::Goal(req) => commands::goal(&app, &robot, &caller, req).await,
                Command::Cancel => commands::cancel(&app, &robot, &caller).await,
                Command::Stop => commands::stop(&app, &robot, &caller).await,
                Command::Config(req) => commands::config(&app, &robot, &caller, req).await,
                Command::AddFire(req) => commands::add_fire(&app, &robot, &caller, req).await,
                Command::ClearFire { fire_id } => {
                    commands::clear_fire(&app, &robot, &caller, fire_id).await
                }
                Command::Subscribe { .. } => return,
            };
            // The connection may have closed meanwhile; nobody is left to tell.
            let _ = replies.send(reply_json(&request_id, reply)).await;
            drop(permit);
        });
    }
}
