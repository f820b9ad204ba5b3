//! How a command reports: a JSON summary on stdout (`--json`), or the same as `key: value` lines.

use std::process::ExitCode;

use serde::Serialize;
use serde_json::Value;

/// The result of a command.
#[derive(Debug)]
pub struct Outcome {
    summary: Value,
    json: bool,
    /// The stage ran but has no result: one line for stderr, exit status 3.
    failure: Option<String>,
}

impl Outcome {
    pub fn new(summary: &impl Serialize, json: bool) -> anyhow::Result<Self> {
        Ok(Self {
            summary: serde_json::to_value(summary)?,
            json,
            failure: None,
        })
    }

    /// A command that printed its own output.
    pub fn quiet() -> Self {
        Self {
            summary: Value::Null,
            json: false,
            failure: None,
        }
    }

    pub fn failed(mut self, message: String) -> Self {
        self.failure = Some(message);
        self
    }

    pub fn finish(self) -> ExitCode {
        if self.summary.is_null() {
            // Printed already.
        } else if self.json {
            println!("{}", self.summary);
        } else {
            print_text(&self.summary, "");
        }
        match self.failure {
            Some(message) => {
                eprintln!("firefield: {message}");
                ExitCode::from(3)
            }
            None => ExitCode::SUCCESS,
        }
    }
}

/// Prints a JSON value as indented `key: value` lines; short arrays of numbers stay on one line.
fn print_text(value: &Value, indent: &str) {
    let Value::Object(map) = value else {
        println!("{indent}{value}");
        return;
    };
    for (key, v) in map {
        match v {
            Value::Object(_) => {
                println!("{indent}{key}:");
                print_text(v, &format!("{indent}  "));
            }
            Value::Array(items) if items.iter().any(Value::is_object) => {
                println!("{indent}{key}:");
                for (i, item) in items.iter().enumerate() {
                    println!("{indent}  [{i}]");
                    print_text(item, &format!("{indent}    "));
                }
            }
            Value::Array(items) if items.len() > 12 => {
                println!("{indent}{key}: [{} items]", items.len());
            }
            _ => println!("{indent}{key}: {v}"),
        }
    }
}

/// Compute time of a command's stages (file I/O excluded), reported as `timing_ms`.
#[derive(Debug, Default, Serialize)]
pub struct Timing(std::collections::BTreeMap<&'static str, f64>);

impl Timing {
    /// Runs `f`, adding its wall time to `stage` (and to `total`).
    pub fn time<T>(&mut self, stage: &'static str, f: impl FnOnce() -> T) -> T {
        let start = std::time::Instant::now();
        let out = f();
        let ms = start.elapsed().as_secs_f64() * 1e3;
        *self.0.entry(stage).or_insert(0.0) += ms;
        *self.0.entry("total").or_insert(0.0) += ms;
        out
    }
}
