//! The method of "Understanding Fire Through Thermal Radiation Fields for Mobile Robots" as
//! pure, synchronous Rust, with the conventions of docs/method.md. No I/O, no async, no clock: time
//! and inputs are arguments, so every stage is tested in microseconds and replays exactly.
//!
//! Stages, in pipeline order: [`camera`] and [`registration`] (thermal–depth fusion),
//! [`dbscan`] and [`detect`] (hot clusters and the fire fit), [`fire`] (Stefan–Boltzmann and
//! inverse-square model), [`field`] with [`los`], [`footprint`] (a burning object does not
//! shade itself), [`ground`] (a ground that follows the floor, free-space clearing), [`body`]
//! (the heat inflated by the robot's radius) and [`grid`] (Algorithm 1), [`plan`] (cost map
//! and A*) with [`escape`] (the way out of a hazard), [`incremental`] (the field kept up to
//! date as scans and fires change), [`exposure`] (what a path costs the robot in heat),
//! [`firemap`] (fire memory).

#![cfg_attr(test, allow(clippy::float_cmp))] // tests compare exact, expected values

pub mod body;
pub mod camera;
pub mod dbscan;
pub mod detect;
pub mod escape;
pub mod exposure;
pub mod field;
pub mod fire;
pub mod firemap;
pub mod footprint;
pub mod grid;
pub mod ground;
pub mod incremental;
pub mod los;
pub mod plan;
pub mod registration;
mod reuse;
pub mod rng;
pub mod workload;
