//! `firefield foxglove`: a Foxglove WebSocket server on a running mission (docs/foxglove.md).

use std::net::SocketAddr;
use std::path::PathBuf;

use anyhow::Result;
use firefield_bus::Bus;
use firefield_bus::tls::Role;
use firefield_foxglove::{FoxgloveOptions, FoxgloveServer};
use firefield_proto::RobotId;

use super::services::{NetArgs, parse_role};
use crate::output::Outcome;

#[derive(Debug, clap::Args)]
pub struct FoxgloveArgs {
    /// Where the Foxglove app connects (`ws://ADDR`).
    #[arg(long, default_value = "127.0.0.1:8765", value_name = "ADDR")]
    listen: SocketAddr,
    /// A Zenoh endpoint to connect to, e.g. tcp/EDGE:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// A Zenoh endpoint for this tool's session to listen on, e.g. tcp/127.0.0.1:0 (repeatable;
    /// default: Zenoh's).
    #[arg(long, value_name = "ENDPOINT")]
    zenoh_listen: Vec<String>,
    /// A Zenoh JSON5 configuration file (see deploy/zenoh/).
    #[arg(long, value_name = "CONFIG.json5")]
    zenoh: Option<PathBuf>,
    /// Only this robot (default: every robot on the key space).
    #[arg(long)]
    robot_id: Option<String>,
    /// Mutual TLS with the certificates of `firefield certs new` (default role: viewer).
    #[arg(long, value_name = "DIR")]
    tls_dir: Option<PathBuf>,
    /// The certificate to use from --tls-dir.
    #[arg(long, value_parser = parse_role, requires = "tls_dir")]
    role: Option<Role>,
}

pub fn run(a: &FoxgloveArgs) -> Result<Outcome> {
    let robot = a.robot_id.as_deref().map(RobotId::new).transpose()?;
    let net = NetArgs::connecting(
        a.robot_id.clone(),
        a.zenoh.clone(),
        a.connect.clone(),
        a.tls_dir.clone(),
        a.role,
    );
    let mut config = net.config_as("spot1", Role::Viewer)?;
    config.listen.extend(a.zenoh_listen.iter().cloned());
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async {
        firefield_bus::init_tracing();
        let bus = Bus::open(&config).await?;
        let server = FoxgloveServer::start(&bus, a.listen, FoxgloveOptions { robot }).await?;
        // The one line on stdout: where to point the app.
        println!("Foxglove: open ws://{} in the app", server.local_addr());
        firefield_bus::shutdown_signal().await;
        server.stop().await;
        bus.close().await;
        anyhow::Ok(())
    })?;
    Ok(Outcome::quiet())
}
