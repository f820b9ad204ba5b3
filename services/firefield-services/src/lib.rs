//! The services of docs/protocol.md as Zenoh shells around the pure nodes of `firefield-nodes`
//! and the simulator of `firefield-sim`: each runner subscribes, hands the decoded messages
//! and the clock's `now` to its node, and publishes what the node returns, until told to stop.

#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used))]

mod demo;
mod edge;
mod fleet;
mod fleet_demo;
pub mod fleet_load;
pub mod latency;
pub mod persist;
mod robot;
mod ros2;
mod ros2_robot;
mod shutdown;

pub use demo::{Console, DemoOptions, DemoSummary, FireSummary, run_demo, run_demo_console};
pub use edge::{FieldOptions, PlannerOptions, run_field, run_planner};
pub use fleet::{EdgeOptions, Robots, run_edge, run_fleet};
pub use fleet_demo::RobotSummary;
pub use robot::{Pace, SimOptions, TrajectorySample, run_perception, run_sim};
pub use ros2::{Ros2Counts, Ros2Options, run_ros2_edge};
pub use ros2_robot::run_ros2_robot;
pub use shutdown::{Shutdown, ShutdownHandle};

/// Why a service stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    #[error(transparent)]
    Bus(#[from] firefield_bus::BusError),
    #[error("{0}")]
    Setup(String),
}
