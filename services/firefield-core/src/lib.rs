//! The method of "Understanding Fire Through Thermal Radiation Fields for Mobile Robots" as
//! pure, synchronous Rust, with the conventions of SPEC.md. No I/O, no async, no clock: time
//! and inputs are arguments, so every stage is tested in microseconds and replays exactly.

pub mod camera;
