//! firefield's ROS 2 face, as pure code: what rmw_zenoh_cpp (ROS 2 Jazzy) puts on the wire and
//! how firefield reads and writes it. The Zenoh side (sessions, publishers, tokens) is in
//! `firefield-bus`; the services' adapters are in `firefield-services`. docs/ros2.md is the
//! contract.

pub mod cdr;
pub mod config;
pub mod convert;
pub mod inputs;
pub mod msg;
pub mod rmw;
pub mod sensors_out;
pub mod tf;
