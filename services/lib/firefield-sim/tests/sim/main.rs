//! Integration tests of the simulated Spot: scenarios, messages, the perception pipeline run on
//! its images, LiDAR through the field's height grid, the truth, motion, determinism, and a
//! closed loop through the core's field and planner.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::float_cmp)]

mod closed_loop;
mod common;
mod determinism;
mod lidar;
mod messages;
mod motion;
mod perception;
mod scenarios;
mod truth;
