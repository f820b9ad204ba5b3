//! Shared helpers of the integration tests: run the real `firefield` binary and read its files.

#![allow(dead_code)] // each test binary uses its own subset
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::float_cmp)] // test helpers

use std::path::{Path, PathBuf};
use std::process::Command;

use firefield_io::NpyArray;

/// What one run of the binary did.
#[derive(Debug)]
pub struct Run {
    pub status: Option<i32>,
    pub stdout: String,
    pub stderr: String,
}

impl Run {
    /// The stdout as JSON; panics with the run's output when it is not.
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_str(&self.stdout)
            .unwrap_or_else(|e| panic!("stdout is not JSON ({e}): {self:?}"))
    }

    #[track_caller]
    pub fn assert_ok(&self) -> &Self {
        assert_eq!(self.status, Some(0), "{self:?}");
        self
    }

    /// Asserts a failure with exit status `code` and exactly one line on stderr containing `needle`.
    #[track_caller]
    pub fn assert_error(&self, code: i32, needle: &str) {
        assert_eq!(self.status, Some(code), "{self:?}");
        let lines: Vec<&str> = self.stderr.lines().collect();
        assert_eq!(lines.len(), 1, "expected one line on stderr: {self:?}");
        assert!(
            lines[0].contains(needle),
            "stderr {:?} does not mention {needle:?}",
            lines[0]
        );
    }
}

pub fn firefield(args: &[&str]) -> Run {
    let out = Command::new(env!("CARGO_BIN_EXE_firefield"))
        .args(args)
        .output()
        .expect("run firefield");
    Run {
        status: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// [`firefield`] with the arguments `base` and then `extra`: one command line tried with
/// several endings.
pub fn firefield_with(base: &[&str], extra: &[&str]) -> Run {
    let mut args = base.to_vec();
    args.extend_from_slice(extra);
    firefield(&args)
}

/// `tests/data/...` in the repository.
pub fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data")
        .join(name)
}

pub fn conformance(name: &str) -> PathBuf {
    data("conformance").join(name)
}

pub fn path_str(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

pub fn npy(path: &Path) -> NpyArray {
    firefield_io::read_npy(path).unwrap_or_else(|e| panic!("{e}"))
}

pub fn npy_f64(path: &Path) -> Vec<f64> {
    npy(path).to_f64()
}

pub fn case(name: &str) -> serde_json::Value {
    let text = std::fs::read_to_string(conformance(name)).expect("case json");
    serde_json::from_str(&text).expect("case is JSON")
}

pub fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("{v} is not a number"))
}

/// `"X,Y"` of a JSON pair.
pub fn xy(v: &serde_json::Value) -> String {
    format!("{},{}", f(&v[0]), f(&v[1]))
}

/// Relative closeness for physics values.
#[track_caller]
pub fn assert_close(got: f64, want: f64, rel: f64, what: &str) {
    let tol = rel * want.abs().max(1e-12);
    assert!(
        (got - want).abs() <= tol,
        "{what}: got {got}, want {want} (tolerance {tol})"
    );
}

/// Whether two labelings are the same partition (cluster ids may be permuted; -1 and -2 fixed).
pub fn same_partition(a: &[i64], b: &[i64]) -> bool {
    use std::collections::HashMap;
    if a.len() != b.len() {
        return false;
    }
    let mut fwd: HashMap<i64, i64> = HashMap::new();
    let mut back: HashMap<i64, i64> = HashMap::new();
    for (&x, &y) in a.iter().zip(b) {
        if x < 0 || y < 0 {
            if x != y {
                return false;
            }
            continue;
        }
        if *fwd.entry(x).or_insert(y) != y || *back.entry(y).or_insert(x) != x {
            return false;
        }
    }
    true
}

/// Asserts two grids are equal, reporting the number of differing cells and the first one
/// (never the whole grid).
#[track_caller]
pub fn assert_same_grid(got: &[f64], want: &[f64], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: lengths differ");
    let differ: Vec<usize> = (0..got.len())
        .filter(|&i| !(got[i] == want[i] || (got[i].is_nan() && want[i].is_nan())))
        .collect();
    if let Some(&i) = differ.first() {
        panic!(
            "{what}: {} cells differ, the first at index {i}: {} vs {}",
            differ.len(),
            got[i],
            want[i]
        );
    }
}

/// One HTTP/1.1 request on a fresh loopback connection to `url` (`http://ADDR:PORT/`):
/// returns the status code and the body.
pub fn http(
    method: &str,
    url: &str,
    path: &str,
    token: Option<&str>,
    body: Option<&str>,
) -> (u16, String) {
    use std::io::{Read as _, Write as _};
    let host = url
        .trim_start_matches("http://")
        .trim_end_matches('/')
        .to_owned();
    let mut stream = std::net::TcpStream::connect(&host).unwrap();
    stream
        .set_read_timeout(Some(std::time::Duration::from_secs(60)))
        .unwrap();
    let auth = token.map_or(String::new(), |t| format!("Authorization: Bearer {t}\r\n"));
    let content = body.map_or(String::new(), |b| {
        format!(
            "Content-Type: application/json\r\nContent-Length: {}\r\n",
            b.len()
        )
    });
    write!(
        stream,
        "{method} {path} HTTP/1.1\r\nHost: {host}\r\n{auth}{content}Connection: close\r\n\r\n{}",
        body.unwrap_or("")
    )
    .unwrap();
    let mut response = String::new();
    stream.read_to_string(&mut response).unwrap();
    let status = response
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("not an HTTP response: {response:?}"));
    let body = response
        .split_once("\r\n\r\n")
        .map_or("", |(_, b)| b)
        .to_owned();
    (status, body)
}

/// A child process killed (and reaped) when the test ends, however it ends.
pub struct Reaped(pub std::process::Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The binary started as a service process (`RUST_LOG=warn`, stdout dropped, stderr shown),
/// killed and reaped when the value drops.
pub fn spawn(args: &[&str]) -> Reaped {
    Reaped(
        Command::new(env!("CARGO_BIN_EXE_firefield"))
            .args(args)
            .env("RUST_LOG", "warn")
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::inherit())
            .spawn()
            .expect("start firefield"),
    )
}

/// Now on the wall clock, ns since the Unix epoch: the services' clock across processes, which
/// stamps a robot's reports (the tests run on one machine).
pub fn now_ns() -> u64 {
    firefield_bus::Clock::now_ns(&firefield_bus::WallClock)
}

/// A loopback port free a moment ago.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Starts `firefield run gateway` on loopback (Zenoh on `tcp/127.0.0.1:0`, HTTP on
/// `127.0.0.1:0`) with `extra` arguments; returns it and the URL it announces.
pub fn start_gateway(extra: &[&str]) -> (Reaped, String) {
    use std::io::{BufRead as _, BufReader};
    let mut child = Command::new(env!("CARGO_BIN_EXE_firefield"))
        .args([
            "run",
            "gateway",
            "--listen",
            "tcp/127.0.0.1:0",
            "--listen-http",
            "127.0.0.1:0",
        ])
        .args(extra)
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            let _ = tx.send(line);
        }
    });
    let line = rx
        .recv_timeout(std::time::Duration::from_secs(60))
        .expect("the gateway did not announce its URL");
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .unwrap_or_else(|| panic!("no URL in {line:?}"))
        .trim_end_matches(';')
        .to_owned();
    (Reaped(child), url)
}
