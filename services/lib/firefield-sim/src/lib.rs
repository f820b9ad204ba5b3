//! A simulated Boston Dynamics Spot for firefield: it walks the paths the planner sends and
//! publishes exactly the sensor messages a Spot driver would (thermal and depth images with
//! their calibration and poses, LiDAR scans, the robot pose), in the worlds of the paper's four
//! experiments and beyond ([`Scenario`], `deploy/scenarios/*.toml`).
//!
//! Pure, like `firefield-core`: no Zenoh, no async, no clock, no OS randomness. Time (`now_ns`)
//! is an argument of every call and the noise is a hash of the scenario's seed and the frame
//! time, so a run is deterministic and replays byte for byte. A shell wires it to the bus:
//! `plan/path` → [`Sim::follow`], `plan/stop` → [`Sim::hold`], a timer → [`Sim::step`] and the
//! sensor methods → `sensors/*`, `state/pose`.
//!
//! ```
//! use firefield_sim::{Scenario, Sim};
//! let scenario = Scenario::builtin("wide-margin").expect("a built-in scenario");
//! let start_ns = 1_700_000_000_000_000_000;
//! let mut sim = Sim::new(&scenario, start_ns)?;
//! sim.step(start_ns + 100_000_000);
//! let thermal = sim.thermal(start_ns + 100_000_000);
//! assert_eq!((thermal.width, thermal.height), (160, 120));
//! // The truth: 6400 W/m² at 0.45 m from the lit device.
//! assert!((sim.true_heat_flux_w_m2(0.45, 0.0, start_ns) - 6400.0).abs() < 1e-9);
//! # Ok::<(), firefield_sim::ScenarioError>(())
//! ```

#![cfg_attr(
    test,
    allow(clippy::unwrap_used, clippy::expect_used, clippy::float_cmp)
)]

pub mod frames;
pub mod motion;
mod noise;
pub mod scenario;
pub mod scene;
pub mod sensors;
mod sim;

pub use scenario::{Device, FieldSettings, MapSettings, Scenario, ScenarioError, Wall};
pub use sim::{FLUX_MIN_DISTANCE_M, FLUX_REFERENCE_DISTANCE_M, Sim};
