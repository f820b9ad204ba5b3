//! `firefield certs new`: a development CA and the role certificates for mutual TLS.

use std::path::PathBuf;

use anyhow::Result;
use firefield_bus::tls;

use crate::output::Outcome;

#[derive(Debug, clap::Subcommand)]
pub enum CertsCommand {
    /// Writes DIR/ca.pem and DIR/{robot,edge,operator,viewer}.{pem,key} (PEM; each
    /// certificate's common name is its role, valid for localhost, 127.0.0.1 and each --host).
    New(NewArgs),
}

#[derive(Debug, clap::Args)]
pub struct NewArgs {
    /// The directory to write (created if needed).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// A name or address the edge is reached at, e.g. 192.168.1.20 (repeatable).
    #[arg(long, value_name = "HOST")]
    host: Vec<String>,
    /// Replace certificates already in DIR.
    #[arg(long)]
    force: bool,
    /// Print the files written as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(c: &CertsCommand) -> Result<Outcome> {
    let CertsCommand::New(a) = c;
    let certs = tls::make_certs(&a.out, &a.host, a.force).map_err(anyhow::Error::msg)?;
    let roles: Vec<_> = certs
        .roles
        .iter()
        .map(|(role, cert, key)| {
            serde_json::json!({
                "role": role.as_str(),
                "certificate": cert.display().to_string(),
                "key": key.display().to_string(),
            })
        })
        .collect();
    let summary = serde_json::json!({
        "ca": certs.ca.display().to_string(),
        "roles": roles,
    });
    if a.json {
        return Outcome::new(&summary, true);
    }
    println!("CA: {}", certs.ca.display());
    for (role, cert, key) in &certs.roles {
        println!("{role}: {} {}", cert.display(), key.display());
    }
    println!(
        "(development only: the CA's key is not kept, so no more certificates can be signed by it)"
    );
    Ok(Outcome::quiet())
}
