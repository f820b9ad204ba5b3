//! The gateway's command line: `firefield token new` and `firefield run gateway` (tokens,
//! the loopback-only rule without them, the announced URL, a clean exit on SIGTERM).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::process::Command;
use std::time::Duration;

use common::*;

const WAIT: Duration = Duration::from_secs(60);

/// One HTTP/1.1 GET on a fresh connection; returns the status code and the body.
fn get(url: &str, path: &str, token: Option<&str>) -> (u16, String) {
    http("GET", url, path, token, None)
}

fn sigterm_and_wait(mut child: Reaped) -> Option<i32> {
    let pid = child.0.id().to_string();
    let killed = Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    assert!(killed.success());
    let deadline = std::time::Instant::now() + WAIT;
    loop {
        if let Some(status) = child.0.try_wait().unwrap() {
            return status.code();
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the gateway did not exit on SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn token_new_prints_a_fresh_token_and_the_line_for_the_file() {
    let a = firefield(&[
        "token", "new", "--name", "alice", "--role", "operator", "--json",
    ]);
    a.assert_ok();
    let a = a.json();
    let token = a["token"].as_str().unwrap();
    assert!(token.starts_with("ff_") && token.len() >= 40, "{token}");
    let entry = a["entry"].as_str().unwrap();
    assert!(entry.contains("[[token]]"), "{entry}");
    assert!(entry.contains("name = \"alice\""), "{entry}");
    assert!(entry.contains("role = \"operator\""), "{entry}");
    // The secret itself never goes in the file: only its SHA-256 (64 hex digits).
    assert!(!entry.contains(token), "{entry}");
    let sha = entry
        .lines()
        .find_map(|l| l.strip_prefix("sha256 = \""))
        .and_then(|l| l.strip_suffix('"'))
        .unwrap_or_else(|| panic!("no sha256 line in {entry}"));
    assert_eq!(sha.len(), 64);
    assert!(sha.bytes().all(|b| b.is_ascii_hexdigit()));

    // Two calls never give the same token.
    let b = firefield(&[
        "token", "new", "--name", "alice", "--role", "operator", "--json",
    ]);
    assert_ne!(b.json()["token"], a["token"]);

    // The text form shows the token and the entry.
    let text = firefield(&["token", "new", "--name", "bob", "--role", "viewer"]);
    text.assert_ok();
    assert!(text.stdout.contains("token: ff_"), "{}", text.stdout);
    assert!(text.stdout.contains("role = \"viewer\""), "{}", text.stdout);

    // An unknown role is a usage error that names the choices.
    let bad = firefield(&["token", "new", "--name", "eve", "--role", "admin"]);
    assert_eq!(bad.status, Some(2), "{bad:?}");
    assert!(bad.stderr.contains("viewer"), "{}", bad.stderr);
}

#[test]
fn gateway_without_tokens_refuses_a_public_address() {
    let run = firefield(&[
        "run",
        "gateway",
        "--listen",
        "tcp/127.0.0.1:0",
        "--listen-http",
        "0.0.0.0:0",
    ]);
    run.assert_error(1, "loopback only");
    // A tokens file that is not there is an error too, before anything listens.
    let missing = firefield(&[
        "run",
        "gateway",
        "--listen",
        "tcp/127.0.0.1:0",
        "--listen-http",
        "127.0.0.1:0",
        "--tokens",
        "/nonexistent/tokens.toml",
    ]);
    missing.assert_error(1, "/nonexistent/tokens.toml");
    let bad_addr = firefield(&["run", "gateway", "--listen-http", "localhost"]);
    bad_addr.assert_error(1, "--listen-http");
}

#[test]
fn gateway_with_tokens_serves_and_authenticates() {
    let dir = tempfile::tempdir().unwrap();
    let viewer = firefield(&["token", "new", "--name", "v", "--role", "viewer", "--json"]).json();
    let tokens = dir.path().join("tokens.toml");
    std::fs::write(&tokens, viewer["entry"].as_str().unwrap()).unwrap();
    let token = viewer["token"].as_str().unwrap();

    let (gateway, url) = start_gateway(&["--tokens", path_str(&tokens)]);
    let (status, body) = get(&url, "/healthz", None);
    assert_eq!(status, 200, "{body}");
    let (status, body) = get(&url, "/api/v1/robots", None);
    assert_eq!(status, 401, "{body}");
    assert!(body.contains("\"error\""), "{body}");
    let (status, body) = get(&url, "/api/v1/robots", Some("ff_not-a-token"));
    assert_eq!(status, 401, "{body}");
    let (status, body) = get(&url, "/api/v1/robots", Some(token));
    assert_eq!(status, 200, "{body}");
    let robots: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert!(robots.is_object() || robots.is_array(), "{body}");
    let (status, body) = get(&url, "/api/v1/openapi.json", Some(token));
    assert_eq!(status, 200);
    assert!(body.contains("\"openapi\""), "{body}");

    assert_eq!(sigterm_and_wait(gateway), Some(0));
}
