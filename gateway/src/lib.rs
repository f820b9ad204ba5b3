//! The gateway: the command post's door into firefield's Zenoh key space.
//!
//! An HTTP + WebSocket service (axum on tokio) that watches every robot's keys
//! (`firefield/*/...`) and the fleet's fire map (`firefield/fleet/fires`), validates operator commands against what it sees (a goal is checked
//! against the current grid and heat field before it goes out) and publishes them, and serves
//! the operator console. The API is in `gateway/PROTOCOL.md` and, as OpenAPI, at
//! `/api/v1/openapi.json`.
//!
//! ```no_run
//! # async fn run(bus: firefield_bus::Bus) -> Result<(), Box<dyn std::error::Error>> {
//! use std::sync::Arc;
//! use firefield_gateway::{Gateway, GatewayOptions};
//! let gateway = Gateway::start(bus, Arc::new(firefield_bus::WallClock), GatewayOptions::default()).await?;
//! let listener = tokio::net::TcpListener::bind("127.0.0.1:8080").await?;
//! gateway.serve(listener, std::future::pending()).await?;
//! # Ok(()) }
//! ```

mod assets;
mod commands;
mod http;
mod ingest;
pub mod parse;
mod state;
pub mod tokens;
mod ws;

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use firefield_bus::{AliveToken, Bus, BusError, Clock};
use firefield_proto::keys::Service;

pub use http::ROUTES;
pub use tokens::{Role, Tokens};

/// How the gateway behaves.
#[derive(Debug, Clone)]
pub struct GatewayOptions {
    /// Accepted bearer tokens; `None`: no authentication, loopback only.
    pub tokens: Option<Tokens>,
    /// Origins (e.g. `https://console.example:8443`) allowed to open the WebSocket besides the
    /// gateway's own.
    pub allowed_origins: Vec<String>,
    /// Largest request body accepted.
    pub body_limit_bytes: usize,
    /// Longest a request may take.
    pub request_timeout: Duration,
    /// How long `POST .../fires` waits for the field service to give the fire an id.
    pub fire_confirm_timeout: Duration,
    /// Largest WebSocket message accepted from a client.
    pub ws_message_limit_bytes: usize,
}

impl Default for GatewayOptions {
    fn default() -> Self {
        Self {
            tokens: None,
            allowed_origins: Vec::new(),
            body_limit_bytes: 16 * 1024,
            request_timeout: Duration::from_secs(10),
            fire_confirm_timeout: Duration::from_secs(2),
            ws_message_limit_bytes: 16 * 1024,
        }
    }
}

/// Why the gateway could not start or serve.
#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error("{0}")]
    Refused(String),
    #[error("HTTP on {addr}: {source}")]
    Io {
        addr: String,
        source: std::io::Error,
    },
}

/// The gateway's shared state: what it has seen, its publishers, its options.
#[derive(Clone)]
pub(crate) struct App {
    pub fleet: Arc<state::Fleet>,
    pub commands: Arc<commands::Commander>,
    pub options: Arc<GatewayOptions>,
    /// Set when the server shuts down, so that open streams close too.
    pub closing: Arc<tokio::sync::watch::Sender<bool>>,
}

/// A running gateway: its Zenoh inputs feed its state while it (or a clone) lives.
///
/// Cheap to clone; every clone is the same gateway.
#[derive(Clone)]
pub struct Gateway {
    app: App,
    _inputs: Arc<Inputs>,
}

/// The gateway's presence on Zenoh: its liveliness token and the task feeding its state.
struct Inputs {
    _alive: AliveToken,
    task: tokio::task::JoinHandle<()>,
}

impl Drop for Inputs {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl std::fmt::Debug for Gateway {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gateway")
            .field("options", &self.app.options)
            .finish_non_exhaustive()
    }
}

impl Gateway {
    /// Subscribes the fleet's keys on `bus`, declares the gateway's liveliness token, and
    /// starts feeding its state. Commands are stamped with `clock`.
    pub async fn start(
        bus: Bus,
        clock: Arc<dyn Clock>,
        options: GatewayOptions,
    ) -> Result<Self, GatewayError> {
        let fleet = Arc::new(state::Fleet::new());
        let inputs = ingest::Inputs::open(&bus).await?;
        let alive = bus.alive(Service::Gateway).await?;
        let task = tokio::spawn(inputs.run(Arc::clone(&fleet)));
        Ok(Self {
            app: App {
                fleet,
                commands: Arc::new(commands::Commander::new(bus, clock)),
                options: Arc::new(options),
                closing: Arc::new(tokio::sync::watch::channel(false).0),
            },
            _inputs: Arc::new(Inputs {
                _alive: alive,
                task,
            }),
        })
    }

    /// The HTTP router (for tests with `tower::ServiceExt::oneshot`, or another server).
    pub fn router(&self) -> axum::Router {
        http::router(self.app.clone())
    }

    /// Serves HTTP on `listener` until `shutdown` completes; open streams are closed then.
    ///
    /// Without tokens only a loopback listener is accepted: an open gateway must not be
    /// reachable from the network.
    pub async fn serve(
        self,
        listener: tokio::net::TcpListener,
        shutdown: impl Future<Output = ()> + Send + 'static,
    ) -> Result<(), GatewayError> {
        let addr = listener.local_addr().map_err(|source| GatewayError::Io {
            addr: "?".to_owned(),
            source,
        })?;
        check_bind(addr, self.app.options.tokens.is_some())?;
        let router = self.router();
        let closing = Arc::clone(&self.app.closing);
        let shutdown = async move {
            shutdown.await;
            closing.send_replace(true);
        };
        axum::serve(
            listener,
            router.into_make_service_with_connect_info::<SocketAddr>(),
        )
        .with_graceful_shutdown(shutdown)
        .await
        .map_err(|source| GatewayError::Io {
            addr: addr.to_string(),
            source,
        })
    }
}

/// Refuses a gateway without tokens on an address other than loopback.
pub fn check_bind(addr: SocketAddr, has_tokens: bool) -> Result<(), GatewayError> {
    if has_tokens || addr.ip().is_loopback() {
        Ok(())
    } else {
        Err(GatewayError::Refused(format!(
            "without --tokens the gateway has no authentication and listens on loopback only; \
             {addr} is not loopback: give --tokens FILE (see `firefield token new`) or listen on \
             127.0.0.1"
        )))
    }
}
