//! The flags of `firefield run`, `robot`, `edge` and `demo`: how a process joins the Zenoh
//! network, the ROS 2 face, the gateway's HTTP side.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use firefield_bus::BusConfig;
use firefield_bus::KeyLimits;
use firefield_bus::tls::{Role, Tls};
use firefield_proto::RobotId;

/// How a service process joins the Zenoh network.
#[derive(Debug, Clone, clap::Args)]
pub struct NetArgs {
    /// The robot whose keys the services use, `firefield/{robot_id}/...` (default: the
    /// scenario's, else spot1).
    #[arg(long)]
    pub(super) robot_id: Option<String>,
    /// A Zenoh JSON5 configuration file (see deploy/zenoh/).
    #[arg(long, value_name = "CONFIG.json5")]
    pub(super) zenoh: Option<PathBuf>,
    /// An endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub(super) listen: Vec<String>,
    /// An endpoint to connect to, e.g. tcp/192.168.1.20:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub(super) connect: Vec<String>,
    /// Mutual TLS on tls/ endpoints with the certificates of `firefield certs new` (DIR/ca.pem,
    /// DIR/ROLE.pem, DIR/ROLE.key); the edge also enforces who may publish what.
    #[arg(long, value_name = "DIR")]
    pub(super) tls_dir: Option<PathBuf>,
    /// The certificate to use from --tls-dir: robot, edge, operator or viewer (default: the
    /// command's own: robot for `robot`, sim and perception; edge for `edge`, field and
    /// planner; operator for the gateway).
    #[arg(long, value_parser = parse_role, requires = "tls_dir")]
    pub(super) role: Option<Role>,
    /// Payload limits per topic, a TOML file: `[default]` and `[topic."sensors/depth"]`
    /// tables of max_message_bytes, max_cells, max_points, max_items, max_id_chars,
    /// max_text_chars (see firefield_bus::KeyLimits); what exceeds them is dropped and counted.
    #[arg(long, value_name = "FILE.toml")]
    pub(super) limits: Option<PathBuf>,
}

pub(crate) fn parse_role(s: &str) -> Result<Role, String> {
    s.parse()
}

impl NetArgs {
    /// The flags of a tool that only connects (no Zenoh listen endpoints of its own).
    pub(crate) fn connecting(
        robot_id: Option<String>,
        zenoh: Option<PathBuf>,
        connect: Vec<String>,
        tls_dir: Option<PathBuf>,
        role: Option<Role>,
    ) -> Self {
        Self {
            robot_id,
            zenoh,
            listen: Vec::new(),
            connect,
            tls_dir,
            role,
            limits: None,
        }
    }

    /// The session's configuration; with --tls-dir, --role must be given.
    pub(crate) fn config(&self, default_robot: &str) -> Result<BusConfig> {
        self.build(default_robot, None)
    }

    /// The session's configuration, with `role` as the default certificate.
    pub(crate) fn config_as(&self, default_robot: &str, role: Role) -> Result<BusConfig> {
        self.build(default_robot, Some(role))
    }

    fn build(&self, default_robot: &str, default_role: Option<Role>) -> Result<BusConfig> {
        let robot = RobotId::new(self.robot_id.as_deref().unwrap_or(default_robot))?;
        let tls = match &self.tls_dir {
            Some(dir) => {
                let Some(role) = self.role.or(default_role) else {
                    bail!("--tls-dir needs --role (robot, edge, operator or viewer)");
                };
                Some(Tls {
                    dir: dir.clone(),
                    role,
                })
            }
            None => None,
        };
        // The edge is where the robot's and the operators' links arrive: it enforces the roles.
        let access_control = tls.as_ref().is_some_and(|t| t.role == Role::Edge);
        let limits = match &self.limits {
            Some(path) => KeyLimits::load(path)?,
            None => KeyLimits::default(),
        };
        Ok(BusConfig {
            zenoh_config: self.zenoh.clone(),
            limits,
            listen: self.listen.clone(),
            connect: self.connect.clone(),
            tls,
            access_control,
            ..BusConfig::new(robot)
        })
    }
}

/// The ROS 2 face (docs/ros2.md): firefield's services as rmw_zenoh participants on the same
/// Zenoh session, beside the firefield key space.
#[derive(Debug, Clone, clap::Args)]
pub struct Ros2Args {
    /// Also speak ROS 2 (rmw_zenoh_cpp, Jazzy): the maps, fires and plan as ROS topics,
    /// RViz2's /goal_pose as a goal.
    #[arg(long)]
    pub(super) ros2: bool,
    /// The ROS 2 face's settings, a TOML file (topic names, frames, conversions; every field
    /// optional, see docs/ros2.md).
    #[arg(long, value_name = "FILE.toml", requires = "ros2")]
    pub(super) ros2_config: Option<PathBuf>,
    /// The ROS domain (default: the file's, else ROS_DOMAIN_ID, else 0).
    #[arg(long, value_name = "N", requires = "ros2")]
    pub(super) ros2_domain: Option<u32>,
}

impl Ros2Args {
    /// The face's options for the parts `maps` (the field's outputs) and `plan` (the planner's
    /// side), as node `node_name`; `None` without `--ros2`.
    pub(super) fn options(
        &self,
        node_name: &str,
        maps: bool,
        plan: bool,
    ) -> Result<Option<firefield_services::Ros2Options>> {
        if !self.ros2 {
            return Ok(None);
        }
        let config = match &self.ros2_config {
            Some(path) => firefield_ros2::config::Ros2Config::load(path)?,
            None => firefield_ros2::config::Ros2Config::default(),
        };
        let env = std::env::var("ROS_DOMAIN_ID").ok();
        let domain = config.domain(self.ros2_domain, env.as_deref())?;
        Ok(Some(firefield_services::Ros2Options {
            config,
            domain,
            node_name: node_name.to_owned(),
            maps,
            plan,
        }))
    }
}

/// Which side of the ROS 2 face a process runs.
pub(super) enum Ros2Side {
    /// The edge's: maps, fires and plan out, goals in.
    Edge(firefield_services::Ros2Options),
    /// The robot's: ROS 2 sensors and TF in.
    Robot(firefield_services::Ros2Options),
}

impl Ros2Side {
    pub(super) fn domain(&self) -> u32 {
        match self {
            Self::Edge(o) | Self::Robot(o) => o.domain,
        }
    }
}

/// The session's configuration with the ROS 2 face's domain opened in the access control (an
/// edge with --tls-dir enforces it).
pub(super) fn with_ros2_acl(mut config: BusConfig, ros2: Option<&Ros2Side>) -> BusConfig {
    if let Some(side) = ros2 {
        config.ros2_domains.push(side.domain());
    }
    config
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ServiceName {
    Perception,
    Field,
    Planner,
    Sim,
    Gateway,
}

/// The gateway's HTTP side.
#[derive(Debug, Clone, clap::Args)]
pub struct HttpArgs {
    /// Where the gateway serves HTTP and the console (port 0: any free port).
    #[arg(long, value_name = "ADDR:PORT", default_value = "127.0.0.1:8080")]
    pub(super) listen_http: String,
    /// The bearer tokens file (`[[token]] name, role, sha256`; see `firefield token new`).
    /// Without it there is no authentication and only loopback is served.
    #[arg(long, value_name = "FILE")]
    pub(super) tokens: Option<PathBuf>,
    /// An origin allowed to open the WebSocket besides the gateway's own (repeatable).
    #[arg(long, value_name = "ORIGIN")]
    pub(super) allow_origin: Vec<String>,
}

impl HttpArgs {
    /// Reads the tokens, checks the address, binds the listener.
    pub(super) async fn bind(
        &self,
    ) -> Result<(tokio::net::TcpListener, firefield_gateway::GatewayOptions)> {
        let tokens = match &self.tokens {
            Some(path) => Some(
                firefield_gateway::Tokens::load(path)
                    .with_context(|| format!("--tokens {}", path.display()))?,
            ),
            None => None,
        };
        let addr: std::net::SocketAddr = self.listen_http.parse().with_context(|| {
            format!(
                "--listen-http {:?}: give ADDR:PORT, e.g. 127.0.0.1:8080",
                self.listen_http
            )
        })?;
        firefield_gateway::check_bind(addr, tokens.is_some())?;
        if tokens.is_none() {
            eprintln!(
                "firefield: no --tokens: the gateway has no authentication, so it listens on loopback only"
            );
        }
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .with_context(|| format!("--listen-http {addr}: cannot listen"))?;
        let options = firefield_gateway::GatewayOptions {
            tokens,
            allowed_origins: self.allow_origin.clone(),
            ..firefield_gateway::GatewayOptions::default()
        };
        Ok((listener, options))
    }
}

/// Tells where the console is (stdout, one line: scripts and tests read it).
pub(super) fn announce(listener: &tokio::net::TcpListener, with_tokens: bool) -> Result<()> {
    use std::io::Write as _;
    let addr = listener.local_addr()?;
    let hint = if with_tokens {
        " (append #token=YOUR_TOKEN)"
    } else {
        ""
    };
    println!("firefield: operator console at http://{addr}/{hint}; Ctrl-C to stop");
    std::io::stdout().flush()?;
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The service to run.
    #[arg(value_enum)]
    pub(super) service: ServiceName,
    #[command(flatten)]
    pub(super) net: NetArgs,
    /// The scenario (the sim's world; the field's map size), built-in name or TOML file.
    #[arg(long, default_value = "wall")]
    pub(super) scenario: String,
    #[command(flatten)]
    pub(super) http: HttpArgs,
    /// Keep the edge's state here across restarts (field: the fire map; planner: the goal).
    #[arg(long, value_name = "DIR")]
    pub(super) state_dir: Option<PathBuf>,
    #[command(flatten)]
    pub(super) ros2: Ros2Args,
}

#[derive(Debug, clap::Args)]
pub struct SplitArgs {
    #[command(flatten)]
    pub(super) net: NetArgs,
    /// The scenario, built-in name or TOML file.
    #[arg(long, default_value = "wall")]
    pub(super) scenario: String,
    /// Also send the scenario's goal and field parameters (robot side: once the planner listens).
    #[arg(long)]
    pub(super) send_goal: bool,
    /// Keep the edge's state here across restarts: the fire map and the current goal
    /// (`firefield edge`; the robot keeps none).
    #[arg(long, value_name = "DIR")]
    pub(super) state_dir: Option<PathBuf>,
    /// `firefield edge`: serve a fleet, a field and a planner for each of these robots
    /// (comma-separated ids), or `'*'` for every robot that announces itself, with the fleet's
    /// fire map (`firefield/fleet/fires`) shared between them.
    #[arg(long, value_name = "ID,...|*")]
    pub(super) robots: Option<String>,
    /// `firefield edge --robots`: this command post's id when several serve one fleet (their
    /// routers connected): of the edges that can serve a robot the lowest id does, and the next
    /// takes it over when that one goes (default: the Zenoh session's id).
    #[arg(long, value_name = "ID", requires = "robots")]
    pub(super) edge_id: Option<String>,
    #[command(flatten)]
    pub(super) ros2: Ros2Args,
}

#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// The scenario, built-in name or TOML file.
    #[arg(long, default_value = "wall")]
    pub(super) scenario: String,
    /// Run the scenario's goal to the end and print the summary, without the operator console.
    #[arg(long)]
    pub(super) headless: bool,
    /// Simulated seconds per real second (default: 10 headless, 1 with the console).
    #[arg(long, value_parser = crate::args::positive)]
    pub(super) speedup: Option<f64>,
    #[command(flatten)]
    pub(super) http: HttpArgs,
    /// Draw the final map with the trajectory to this PNG.
    #[arg(long)]
    pub(super) png: Option<PathBuf>,
    /// Record every sample of the mission to this MCAP file.
    #[arg(long, value_name = "FILE.mcap")]
    pub(super) record: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub(super) json: bool,
    /// Where the demo's router also listens, e.g. tcp/127.0.0.1:7447 for RViz2 on rmw_zenoh
    /// (repeatable; it always listens on a loopback port of its own).
    #[arg(long, value_name = "ENDPOINT")]
    pub(super) listen: Vec<String>,
    #[command(flatten)]
    pub(super) ros2: Ros2Args,
    /// Serve the mission to the Foxglove app on this address, e.g. 127.0.0.1:8765 (a Foxglove
    /// WebSocket server, docs/foxglove.md).
    #[arg(long, value_name = "ADDR")]
    pub(super) foxglove: Option<std::net::SocketAddr>,
}
