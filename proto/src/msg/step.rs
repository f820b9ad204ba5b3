//! `field/steps` and `plan/steps`: what an edge service handed its state machine, so that a
//! recording re-runs the service exactly (docs/protocol.md, "Steps").

use serde::{Deserialize, Serialize};

use super::impl_stamped;
use crate::ProtoError;
use crate::validate::{self, Limits, Validate};

/// One call of an edge service into its state machine (`firefield_nodes::edge`): at `stamp_ns`
/// on the service's clock it handed over `inputs`, in the order they arrived, and let the
/// machine run what was due. The machine depends on nothing else, so the same steps on the same
/// inputs give the same outputs, byte for byte: `firefield replay --run-edge` follows them.
///
/// A service publishes a step only when the machine did something (took an input, released
/// one, or ran a timer), not for every wake-up.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Step {
    /// The machine's `now`: when the service made the call, ns since the Unix epoch.
    pub stamp_ns: u64,
    /// See [`super::Header::frame_id`] (`map`).
    pub frame_id: String,
    /// See [`super::Header::robot_id`].
    pub robot_id: String,
    /// The step's number among the service's published steps, from 0 at its start: a gap is a
    /// step lost on the way (the re-run then differs from there on).
    #[serde(default)]
    pub seq: u64,
    /// The inputs handed over, in arrival order.
    #[serde(default)]
    pub inputs: Vec<StepInput>,
    /// The planner's: when it last heard of the occupancy grid (a full grid, an update or a
    /// heartbeat) on the same clock, if ever; what its `max_grid_age` is judged on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid_heard_ns: Option<u64>,
    /// The service was stopping: everything the machine held was released.
    #[serde(default, skip_serializing_if = "is_false")]
    pub flush: bool,
    /// What the step did, not what it was given: the field was behind and folded this many
    /// inputs into one update (absent: it was not). A re-run's step says the same.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub merged: u32,
}

#[allow(clippy::trivially_copy_pass_by_ref)] // serde's `skip_serializing_if` passes a reference.
fn is_false(b: &bool) -> bool {
    !*b
}

/// An input named by its key and stamp: the message on `firefield/{robot_id}/{topic}` with that
/// `stamp_ns` (the `n`-th of that key and stamp, from 0, when several share it).
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct StepInput {
    /// The key relative to `firefield/{robot_id}/` (`sensors/lidar`).
    pub topic: String,
    /// The input's own `stamp_ns`.
    pub stamp_ns: u64,
    /// Which of the inputs of that key and stamp, in arrival order (absent: 0).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub n: u32,
}

#[allow(clippy::trivially_copy_pass_by_ref)] // serde's `skip_serializing_if` passes a reference.
fn is_zero(n: &u32) -> bool {
    *n == 0
}

impl Validate for Step {
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError> {
        validate::header(&self.frame_id, &self.robot_id, limits)?;
        validate::items("inputs", self.inputs.len(), limits)?;
        for input in &self.inputs {
            validate::non_empty_id("inputs.topic", &input.topic, limits)?;
        }
        Ok(())
    }
}

impl_stamped!(Step);
