//! Integration tests of firefield-bus, one binary: real Zenoh sessions on loopback TCP
//! (`tcp/127.0.0.1:0`, multicast scouting off), every await bounded by a timeout.

#![allow(clippy::unwrap_used, clippy::expect_used)]
// Poses travel bit for bit: exact comparisons are the point.
#![allow(clippy::float_cmp)]

mod clock;
mod common;
mod config;
mod history;
mod invalid;
mod liveliness;
mod pubsub;
mod ros2;
mod signal;
mod tls;
