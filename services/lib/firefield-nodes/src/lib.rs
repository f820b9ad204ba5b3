//! The services of docs/protocol.md as pure state machines (STYLE: quinn-proto's split). Each node
//! takes decoded proto messages and the time they are handled at, and returns the messages to
//! publish; the Zenoh shells only move bytes. Replaying a node's inputs reproduces its outputs.

pub mod convert;
pub mod edge;
pub mod field;
pub mod fleet;
pub mod goal;
pub mod perception;
pub mod planner;
pub mod posts;
pub mod rerun;
pub mod sequence;
pub mod wire_grid;

/// Why a node refused an input (it is dropped; the node's state is unchanged).
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error(transparent)]
    Proto(#[from] firefield_proto::ProtoError),
    #[error(transparent)]
    Camera(#[from] firefield_core::camera::CameraError),
    #[error(transparent)]
    Registration(#[from] firefield_core::registration::RegistrationError),
    #[error(transparent)]
    Detect(#[from] firefield_core::detect::DetectError),
    #[error(transparent)]
    Grid(#[from] firefield_core::grid::GridError),
    #[error(transparent)]
    Field(#[from] firefield_core::field::FieldError),
    #[error(transparent)]
    Fire(#[from] firefield_core::fire::FireError),
    #[error(transparent)]
    Plan(#[from] firefield_core::plan::PlanError),
    #[error("{0}")]
    Invalid(String),
}
