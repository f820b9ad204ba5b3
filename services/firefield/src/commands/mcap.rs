//! Missions as MCAP: `firefield record`, `firefield mcap info`, `firefield mcap recover`.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Result;
use firefield_bus::Bus;
use firefield_record::{RecordOptions, Recorder};
use serde_json::json;

use super::services::NetArgs;
use crate::output::Outcome;

#[derive(Debug, clap::Args)]
pub struct RecordArgs {
    /// The MCAP file to write.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    net: NetArgs,
    /// The key expression to record.
    #[arg(long, default_value = "firefield/**", conflicts_with = "ros2")]
    keys: String,
    /// Record the ROS 2 face's outputs (occupancy, heat flux, fires, plan) instead, as a
    /// rosbag2 MCAP (ros2msg schemas, cdr) that `ros2 bag info` and the mcap ROS 2 readers
    /// open.
    #[arg(long)]
    ros2: bool,
    /// With --ros2: the face's topic names and namespace, a TOML file (docs/ros2.md).
    #[arg(long, value_name = "FILE.toml", requires = "ros2")]
    ros2_config: Option<PathBuf>,
    /// With --ros2: the ROS domain (default: the file's, else ROS_DOMAIN_ID, else 0).
    #[arg(long, value_name = "N", requires = "ros2")]
    ros2_domain: Option<u32>,
    /// Stop after this many seconds (default: at SIGINT/SIGTERM).
    #[arg(long, value_parser = crate::args::positive)]
    duration_s: Option<f64>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, clap::Subcommand)]
pub enum McapCommand {
    /// Channels, message counts and duration of a recording.
    Info {
        file: PathBuf,
        /// Print as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Rewrites a truncated recording (a recorder killed mid-mission) into a complete file.
    Recover {
        input: PathBuf,
        output: PathBuf,
        /// Print as JSON.
        #[arg(long)]
        json: bool,
    },
}

/// Until `--duration-s` or SIGINT/SIGTERM.
async fn until_stopped(duration_s: Option<f64>) {
    match duration_s {
        Some(s) => {
            tokio::select! {
                () = tokio::time::sleep(Duration::from_secs_f64(s)) => {}
                () = firefield_bus::shutdown_signal() => {}
            }
        }
        None => firefield_bus::shutdown_signal().await,
    }
}

/// `record --ros2`: the ROS 2 outputs into a rosbag2 MCAP.
fn record_ros2(a: &RecordArgs) -> Result<Outcome> {
    let ros2 = match &a.ros2_config {
        Some(path) => firefield_ros2::config::Ros2Config::load(path)?,
        None => firefield_ros2::config::Ros2Config::default(),
    };
    let env = std::env::var("ROS_DOMAIN_ID").ok();
    let domain = ros2.domain(a.ros2_domain, env.as_deref())?;
    let config = a.net.config("spot1")?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let stats = runtime.block_on(async {
        firefield_bus::init_tracing();
        let bus = Bus::open(&config).await?;
        let options = firefield_record::BagRecordOptions {
            domain,
            config: ros2,
            node_name: "firefield_recorder".into(),
        };
        let recorder = firefield_record::BagRecorder::start(&bus, &a.out, options).await?;
        until_stopped(a.duration_s).await;
        let stats = recorder.stop().await;
        bus.close().await;
        anyhow::Ok(stats?)
    })?;
    Outcome::new(
        &json!({
            "out": stats.path,
            "format": "rosbag2",
            "domain": domain,
            "messages": stats.messages,
            "topics": stats.topics,
        }),
        a.json,
    )
}

pub fn record(a: &RecordArgs) -> Result<Outcome> {
    if a.ros2 {
        return record_ros2(a);
    }
    let config = a.net.config("spot1")?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let stats = runtime.block_on(async {
        firefield_bus::init_tracing();
        let bus = Bus::open(&config).await?;
        let options = RecordOptions {
            keys: a.keys.clone(),
            ..RecordOptions::default()
        };
        let recorder = Recorder::start(&bus, &a.out, options).await?;
        tracing::info!(file = %a.out.display(), keys = %a.keys, "recording");
        until_stopped(a.duration_s).await;
        let stats = recorder.stop().await?;
        bus.close().await;
        anyhow::Ok(stats)
    })?;
    Outcome::new(
        &json!({
            "out": stats.path,
            "messages": stats.messages,
            "foxglove_messages": stats.foxglove_messages,
            "channels": stats.channels,
            "dropped": stats.dropped,
        }),
        a.json,
    )
}

pub fn mcap(command: &McapCommand) -> Result<Outcome> {
    match command {
        McapCommand::Info { file, json } => {
            let info = firefield_record::info(file)?;
            if !json {
                print!("{info}");
                return Ok(Outcome::quiet());
            }
            let channels: Vec<_> = info
                .channels
                .iter()
                .map(|c| {
                    json!({
                        "id": c.id,
                        "topic": c.topic,
                        "message_encoding": c.message_encoding,
                        "schema_name": c.schema_name,
                        "schema_encoding": c.schema_encoding,
                        "message_count": c.message_count,
                    })
                })
                .collect();
            Outcome::new(
                &json!({
                    "file": info.path,
                    "message_count": info.message_count,
                    "start_ns": info.start_ns,
                    "end_ns": info.end_ns,
                    "duration_s": info.duration.as_secs_f64(),
                    "from_summary": info.from_summary,
                    "truncated": info.truncated,
                    "channels": channels,
                }),
                true,
            )
        }
        McapCommand::Recover {
            input,
            output,
            json,
        } => {
            let total = std::fs::metadata(input).map_or(0, |m| m.len());
            let bar = super::replay::recover_progress(total);
            let stats = firefield_record::recover_with_progress(input, output, &mut |read, _| {
                bar.set_position(read);
            });
            bar.finish_and_clear();
            let stats = stats?;
            Outcome::new(
                &json!({
                    "input": input,
                    "output": output,
                    "messages": stats.messages,
                    "channels": stats.channels,
                    "stopped_at": stats.stopped_at,
                }),
                *json,
            )
        }
    }
}
