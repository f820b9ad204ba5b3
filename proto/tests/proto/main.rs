//! Integration tests of firefield-proto, one binary: wire format, round trips, validation,
//! fuzzing and keys.

#![allow(clippy::unwrap_used, clippy::expect_used)]
// The wire must carry floats bit for bit: exact comparisons are the point of these tests.
#![allow(clippy::float_cmp)]

mod fuzz;
mod keys;
mod round_trip;
mod samples;
mod validation;
mod wire;
