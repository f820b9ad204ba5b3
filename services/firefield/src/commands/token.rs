//! `firefield token new`: a fresh bearer token for the gateway and its tokens-file entry.

use anyhow::Result;
use firefield_gateway::Role;
use firefield_gateway::tokens;

use crate::output::Outcome;

#[derive(Debug, clap::Subcommand)]
pub enum TokenCommand {
    /// Prints a new random token and the `[[token]]` entry (its SHA-256) for the tokens file.
    New(NewArgs),
}

#[derive(Debug, clap::Args)]
pub struct NewArgs {
    /// Who holds the token (shown in the gateway's logs).
    #[arg(long)]
    name: String,
    /// viewer (reads) or operator (also commands).
    #[arg(long, value_parser = parse_role)]
    role: Role,
    /// Print {token, entry} as JSON.
    #[arg(long)]
    json: bool,
}

fn parse_role(s: &str) -> Result<Role, String> {
    s.parse().map_err(|e: tokens::TokenError| e.to_string())
}

pub fn run(c: &TokenCommand) -> Result<Outcome> {
    let TokenCommand::New(a) = c;
    let token = tokens::new_token()?;
    let entry = tokens::entry(&a.name, a.role, &token)?;
    if a.json {
        return Outcome::new(
            &serde_json::json!({"token": token, "name": a.name, "role": a.role, "entry": entry}),
            true,
        );
    }
    println!("token: {token}");
    println!(
        "(shown once: give it to {}; only its SHA-256 goes in the file)",
        a.name
    );
    println!();
    println!("# add to the gateway's tokens file:");
    print!("{entry}");
    Ok(Outcome::quiet())
}
