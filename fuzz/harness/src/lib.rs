//! The fuzz targets of firefield, one checking function each, shared by the cargo-fuzz
//! project (`fuzz/fuzz_targets/<name>.rs`) and by the bounded run of `cargo test`
//! (`tests/corpus.rs`).
//!
//! Every function takes arbitrary bytes, hands them to the real decoder or parser a service
//! (or the gateway, for operator commands) uses on outside input, and checks what must hold of the answer:
//! - it never panics (the fuzzer and the test catch a panic themselves);
//! - whatever is accepted is valid, stays within the limits it was decoded under, and
//!   re-encodes to something that decodes to the same value (where a writer exists);
//! - a refusal is an `Err`, never a value that breaks the invariants.
//!
//! A broken invariant is returned as a [`Violation`]; [`enforce`] turns it into the panic
//! libFuzzer reports as a crash.

mod gateway;
mod io;
mod proto;
pub mod seeds;

pub use gateway::gateway_json;
pub use io::{camera_info, npy, ply, png_u16};
pub use proto::{
    TIGHT_LIMITS, proto_depth_image, proto_field_config, proto_fires, proto_goal, proto_grid,
    proto_grid_update, proto_hot_clusters, proto_operator_fire, proto_path, proto_point_cloud,
    proto_pose, proto_status, proto_stop, proto_thermal_image,
};

/// What the code under test did with an input that broke no invariant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Verdict {
    /// Decoded or parsed, and the result passed every check.
    Accepted,
    /// Refused with an error.
    Refused,
}

/// An invariant the code under test broke on some input: a bug to report.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{target}: {what}")]
pub struct Violation {
    /// The target that found it.
    pub target: &'static str,
    /// What does not hold.
    pub what: String,
}

/// The result of one input.
pub type Outcome = Result<Verdict, Violation>;

/// One fuzz target: its name, which is also the name of its cargo-fuzz target and of its
/// corpus directory `fuzz/corpus/<name>/`, and its check.
#[derive(Debug, Clone, Copy)]
pub struct Target {
    /// `proto_pose`, `ply`, ...
    pub name: &'static str,
    /// The check of one input.
    pub check: fn(&[u8]) -> Outcome,
}

/// Every target.
pub const TARGETS: &[Target] = &[
    Target {
        name: "proto_pose",
        check: proto_pose,
    },
    Target {
        name: "proto_hot_clusters",
        check: proto_hot_clusters,
    },
    Target {
        name: "proto_fires",
        check: proto_fires,
    },
    Target {
        name: "proto_operator_fire",
        check: proto_operator_fire,
    },
    Target {
        name: "proto_grid",
        check: proto_grid,
    },
    Target {
        name: "proto_grid_update",
        check: proto_grid_update,
    },
    Target {
        name: "proto_goal",
        check: proto_goal,
    },
    Target {
        name: "proto_path",
        check: proto_path,
    },
    Target {
        name: "proto_status",
        check: proto_status,
    },
    Target {
        name: "proto_field_config",
        check: proto_field_config,
    },
    Target {
        name: "proto_stop",
        check: proto_stop,
    },
    Target {
        name: "proto_thermal_image",
        check: proto_thermal_image,
    },
    Target {
        name: "proto_depth_image",
        check: proto_depth_image,
    },
    Target {
        name: "proto_point_cloud",
        check: proto_point_cloud,
    },
    Target {
        name: "ply",
        check: ply,
    },
    Target {
        name: "npy",
        check: npy,
    },
    Target {
        name: "camera_info",
        check: camera_info,
    },
    Target {
        name: "png_u16",
        check: png_u16,
    },
    Target {
        name: "gateway_json",
        check: gateway_json,
    },
];

/// The target called `name`.
#[must_use]
pub fn target(name: &str) -> Option<&'static Target> {
    TARGETS.iter().find(|t| t.name == name)
}

/// Panics on a violation, so that libFuzzer records the input as a crash.
///
/// # Panics
/// When `outcome` is a [`Violation`]: that is its purpose.
pub fn enforce(outcome: Outcome) {
    if let Err(violation) = outcome {
        panic!("invariant broken: {violation}");
    }
}

/// `Ok(())` when `holds`, else the message `what` describes.
pub(crate) fn ensure(holds: bool, what: impl FnOnce() -> String) -> Result<(), String> {
    if holds { Ok(()) } else { Err(what()) }
}
