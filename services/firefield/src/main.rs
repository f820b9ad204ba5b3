//! `firefield`: every stage of the method on files (and, later, the services).
//!
//! Exit status: 0 success; 1 bad input (unreadable file, wrong format, invalid number); 2 bad
//! command line; 3 the stage ran but has no result (a plan with no path, a goal in a hazard, a
//! start outside the map). Errors are one line on stderr; results go to stdout.

mod args;
mod commands;
mod files;
mod output;

use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

/// Fire-aware robot navigation: thermal–depth fusion, fire detection, radiant heat fields and
/// thermally safe planning (after "Understanding Fire Through Thermal Radiation Fields for
/// Mobile Robots").
#[derive(Debug, Parser)]
#[command(name = "firefield", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The fire model: power, radius, heat flux at a distance and the safe distance.
    Model(commands::model::Args),
    /// Registers a depth frame with a thermal image into a temperature-annotated cloud.
    Fuse(commands::fuse::Args),
    /// Finds the hot clusters of a temperature-annotated cloud and fits the fire.
    Cluster(commands::cluster::Args),
    /// Builds the fire-aware occupancy grid (Algorithm 1) from LiDAR and fires.
    Field(commands::field::Args),
    /// Plans a thermally safe path with A* on an occupancy grid.
    Plan(commands::plan::Args),
    /// Draws the outputs of `field` (and a plan) as a PNG.
    Render(commands::render::Args),
    /// Runs every stage on a built-in scene (the paper's wall experiment) and writes the files.
    Example(commands::example::Args),
    /// Runs one service on Zenoh until SIGINT/SIGTERM.
    Run(commands::services::RunArgs),
    /// The robot side: the simulated Spot and perception.
    Robot(commands::services::SplitArgs),
    /// The edge side: field and planner.
    Edge(commands::services::SplitArgs),
    /// Sim, perception, field and planner in one process on a scenario; prints a summary.
    Demo(commands::services::DemoArgs),
    /// The performance targets' workloads on generated data: measured medians beside targets.
    Bench(commands::bench::Args),
    /// Records every sample of the key space to an MCAP file.
    Record(commands::mcap::RecordArgs),
    /// Publishes a recording's inputs back onto Zenoh (and re-runs the edge on them).
    Replay(commands::replay::ReplayArgs),
    /// Serves the running mission to the Foxglove app (a Foxglove WebSocket server).
    Foxglove(commands::foxglove::FoxgloveArgs),
    /// Reads and repairs MCAP recordings.
    #[command(subcommand)]
    Mcap(commands::mcap::McapCommand),
    /// Bearer tokens for the gateway.
    #[command(subcommand)]
    Token(commands::token::TokenCommand),
    /// Certificates for mutual TLS between robot, edge and operator tools.
    #[command(subcommand)]
    Certs(commands::certs::CertsCommand),
}

/// clap's error as one line: the paragraph before its usage and tips, whitespace folded.
fn one_line(err: &clap::Error) -> String {
    let text = err.render().to_string();
    let head: Vec<&str> = text
        .lines()
        .take_while(|l| !l.trim().is_empty())
        .map(str::trim)
        .collect();
    head.join(" ").trim_start_matches("error: ").to_owned()
}

fn main() -> ExitCode {
    // Negative numbers are values (`--robot -5,0`, `--caution -1` is refused by its parser).
    let command = Cli::command().mut_subcommands(|c| c.allow_negative_numbers(true));
    let parsed = command
        .try_get_matches()
        .and_then(|m| Cli::from_arg_matches(&m));
    let cli = match parsed {
        Ok(cli) => cli,
        Err(err) if !err.use_stderr() => {
            // --help and --version.
            let _ = err.print();
            return ExitCode::SUCCESS;
        }
        Err(err) => {
            eprintln!("firefield: error: {}", one_line(&err));
            return ExitCode::from(2);
        }
    };
    if let Command::Field(a) = &cli.command {
        if let Err(e) = commands::field::check_usage(a) {
            eprintln!("firefield: error: {e}");
            return ExitCode::from(2);
        }
    }
    let result = match cli.command {
        Command::Model(a) => commands::model::run(&a),
        Command::Fuse(a) => commands::fuse::run(&a),
        Command::Cluster(a) => commands::cluster::run(&a),
        Command::Field(a) => commands::field::run(&a),
        Command::Plan(a) => commands::plan::run(&a),
        Command::Render(a) => commands::render::run(&a),
        Command::Example(a) => commands::example::run(&a),
        Command::Run(a) => commands::services::run(&a),
        Command::Robot(a) => commands::services::robot(&a),
        Command::Edge(a) => commands::services::edge(&a),
        Command::Demo(a) => commands::services::demo(&a),
        Command::Bench(a) => commands::bench::run(&a),
        Command::Record(a) => commands::mcap::record(&a),
        Command::Replay(a) => commands::replay::run(&a),
        Command::Foxglove(a) => commands::foxglove::run(&a),
        Command::Mcap(c) => commands::mcap::mcap(&c),
        Command::Token(c) => commands::token::run(&c),
        Command::Certs(c) => commands::certs::run(&c),
    };
    match result {
        Ok(outcome) => outcome.finish(),
        Err(err) => {
            eprintln!("firefield: error: {err:#}");
            ExitCode::from(1)
        }
    }
}
