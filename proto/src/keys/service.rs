//! The services, each with its liveliness token `firefield/{robot_id}/alive/{service}`.

use std::fmt;
use std::str::FromStr;

use crate::ProtoError;

/// A firefield service (docs/protocol.md, "Key expressions"); each declares the liveliness token
/// [`alive`](super::alive).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Service {
    /// Thermal–depth fusion and fire detection, on the robot.
    Perception,
    /// Fire model, fire memory, occupancy and heat flux, on the edge.
    Field,
    /// A* planning, on the edge.
    Planner,
    /// Operator gateway.
    Gateway,
    /// The simulated robot.
    Sim,
    /// MCAP recorder.
    Recorder,
}

impl Service {
    /// Every service.
    pub const ALL: [Self; 6] = [
        Self::Perception,
        Self::Field,
        Self::Planner,
        Self::Gateway,
        Self::Sim,
        Self::Recorder,
    ];

    /// The key segment, e.g. `planner`.
    #[must_use]
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::Perception => "perception",
            Self::Field => "field",
            Self::Planner => "planner",
            Self::Gateway => "gateway",
            Self::Sim => "sim",
            Self::Recorder => "recorder",
        }
    }
}

impl fmt::Display for Service {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Service {
    type Err = ProtoError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|service| service.as_str() == s)
            .ok_or_else(|| ProtoError::Invalid {
                field: "service".to_owned(),
                reason: format!(
                    "unknown service {s:?} (perception, field, planner, gateway, sim, recorder)"
                ),
            })
    }
}
