//! A soak of the whole system (issue 7, "bounded queues everywhere"): `firefield demo` with its
//! gateway, run fast (speedup 20), sent back and forth between the wall scenario's start and
//! goal over HTTP for `FIREFIELD_SOAK_S` seconds (default 60 in CI; 600 for the 10-minute
//! soak), while the demo's resident memory is sampled from /proc. Memory must stay flat: the
//! median of the last quarter of the samples within 32 MiB of the median of the second quarter
//! (the first quarter is warm-up).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::too_many_lines)]

mod common;

use std::io::{BufRead as _, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{Reaped, http};

/// Resident memory of `pid`, KiB.
fn rss_kib(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap()
}

fn median(mut v: Vec<u64>) -> u64 {
    v.sort_unstable();
    v[v.len() / 2]
}

#[test]
fn the_demo_runs_missions_for_a_minute_with_flat_memory() {
    let soak = Duration::from_secs(
        std::env::var("FIREFIELD_SOAK_S")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(60),
    );
    let mut child = Command::new(env!("CARGO_BIN_EXE_firefield"))
        .args([
            "demo",
            "--scenario",
            "wall",
            "--listen-http",
            "127.0.0.1:0",
            "--speedup",
            "20",
        ])
        .env("RUST_LOG", "error")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let demo = Reaped(child);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            let _ = tx.send(line);
        }
    });
    let line = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("the demo did not print its console URL");
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .unwrap()
        .trim_end_matches(';')
        .to_owned();
    std::thread::spawn(move || while rx.recv().is_ok() {});

    let ends = [(5.0, 1.6), (-5.0, 1.6)];
    let mut next = 0;
    let mut current: Option<String> = None;
    let mut reached = 0_u32;
    let mut samples = Vec::new();
    let start = Instant::now();
    let mut last_sample = start;
    while start.elapsed() < soak {
        if last_sample.elapsed() >= Duration::from_millis(500) || samples.is_empty() {
            samples.push(rss_kib(demo.0.id()));
            last_sample = Instant::now();
        }
        let (status, body) = http("GET", &url, "/api/v1/robots/spot1/state", None, None);
        let state: serde_json::Value = if status == 200 {
            serde_json::from_str(&body).unwrap()
        } else {
            // Not known yet (no liveliness seen): ask again.
            std::thread::sleep(Duration::from_millis(100));
            continue;
        };
        let plan = &state["status"];
        let done = match &current {
            None => true,
            Some(id) => {
                plan["goal_id"] == id.as_str()
                    && matches!(plan["state"].as_str(), Some("reached" | "no_path"))
            }
        };
        if done {
            if current.is_some() && plan["state"] == "reached" {
                reached += 1;
            }
            let (x, y) = ends[next];
            next = 1 - next;
            let body = format!(r#"{{"x_m": {x}, "y_m": {y}}}"#);
            let (status, answer) =
                http("POST", &url, "/api/v1/robots/spot1/goal", None, Some(&body));
            match status {
                202 => {
                    let v: serde_json::Value = serde_json::from_str(&answer).unwrap();
                    current = Some(v["goal_id"].as_str().unwrap().to_owned());
                }
                // No map yet: try again.
                409 => current = None,
                _ => panic!("goal refused: {status} {answer}"),
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let quarter = samples.len() / 4;
    assert!(quarter >= 4, "only {} memory samples", samples.len());
    let early = median(samples[quarter..2 * quarter].to_vec());
    let late = median(samples[samples.len() - quarter..].to_vec());
    let peak = samples.iter().max().copied().unwrap_or(0);
    eprintln!(
        "soak {soak:?}: {reached} goals reached; RSS median {early} KiB after warm-up, \
         {late} KiB at the end, peak {peak} KiB"
    );
    assert!(reached >= 2, "only {reached} goals reached in {soak:?}");
    assert!(
        late <= early + 32 * 1024,
        "memory grew from {early} KiB to {late} KiB over {soak:?}"
    );
    // A clean exit on SIGINT.
    let pid = demo.0.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-INT", &pid])
            .status()
            .unwrap()
            .success()
    );
    let mut demo = demo;
    let deadline = Instant::now() + Duration::from_secs(30);
    let code = loop {
        if let Some(status) = demo.0.try_wait().unwrap() {
            break status.code();
        }
        assert!(Instant::now() < deadline, "the demo did not stop on SIGINT");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(code, Some(0));
}
