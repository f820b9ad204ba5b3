//! One module per offline command. Each parses its arguments, reads its files, runs the core and
//! reports an [`Outcome`](crate::output::Outcome).

pub mod bench;
pub mod certs;
pub mod cluster;
pub mod example;
pub mod field;
pub mod foxglove;
pub mod fuse;
pub mod mcap;
pub mod model;
pub mod plan;
pub mod render;
pub mod replay;
pub mod services;
pub mod token;
