//! Every Zenoh key expression of firefield, built in one place (docs/protocol.md, "Key
//! expressions").
//!
//! Layout: `firefield/{robot_id}/{group}/{name}`. Each function below documents the payload
//! published on its key; payloads are CBOR maps encoded with [`crate::codec`]
//! (Zenoh encoding [`crate::codec::ENCODING`]). [`RobotId`] guarantees that no key can be
//! reshaped by a robot name.
//!
//! ```
//! use firefield_proto::{keys, RobotId};
//! let spot = RobotId::new("spot1")?;
//! assert_eq!(keys::occupancy(&spot), "firefield/spot1/field/occupancy");
//! assert_eq!(keys::alive(&spot, keys::Service::Planner), "firefield/spot1/alive/planner");
//! let parsed = keys::parse("firefield/spot1/field/occupancy").unwrap();
//! assert_eq!(parsed.topic(), Some(keys::Topic::Occupancy));
//! # Ok::<(), firefield_proto::ProtoError>(())
//! ```

use std::fmt;

use crate::RobotId;

mod fleet;
mod parse;
mod service;
pub mod topic;
mod typed;

pub use fleet::*;
pub use parse::{ParsedKey, parse};
pub use service::Service;
pub use typed::Typed;

/// First segment of every key.
pub const ROOT: &str = "firefield";

/// Second segment of the keys that belong to the whole fleet rather than to one robot
/// (`firefield/fleet/...`); no robot may take it as its id.
pub const FLEET: &str = "fleet";

/// Group of the liveliness tokens, `firefield/{robot_id}/alive/{service}`.
pub const ALIVE_GROUP: &str = "alive";

/// A data key of docs/protocol.md (everything but the liveliness tokens), with the payload it
/// carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// `state/pose`: [`crate::msg::Pose`].
    Pose,
    /// `state/status`: [`crate::msg::Status`], the robot's own reports (`link_lost` when its
    /// plans stop coming, `following` when they come back), which it may publish where the
    /// edge's access control keeps `plan/status` for the planner.
    RobotStatus,
    /// `sensors/thermal`: [`crate::msg::ThermalImage`].
    Thermal,
    /// `sensors/depth`: [`crate::msg::DepthImage`].
    Depth,
    /// `sensors/lidar`: [`crate::msg::PointCloud`] without temperature, map frame.
    Lidar,
    /// `perception/hot_clusters`: [`crate::msg::HotClusters`].
    HotClusters,
    /// `perception/thermal_cloud`: [`crate::msg::PointCloud`] with temperature, map frame.
    ThermalCloud,
    /// `field/occupancy`: [`crate::msg::Grid`], encoding `occupancy_u8`.
    Occupancy,
    /// `field/heat_flux`: [`crate::msg::Grid`], encoding `f32_le`, W/m².
    HeatFlux,
    /// `field/obstacles`: [`crate::msg::Grid`], encoding `occupancy_u8`: 254 where a cell is a
    /// geometric obstacle (not inflated), 0 elsewhere. What an escape from a hazard must never
    /// enter: in the occupancy a wall and a hot cell are both lethal.
    Obstacles,
    /// `field/occupancy_update`: [`crate::msg::GridUpdate`] of `field/occupancy`.
    OccupancyUpdate,
    /// `field/heat_flux_update`: [`crate::msg::GridUpdate`] of `field/heat_flux`.
    HeatFluxUpdate,
    /// `field/obstacles_update`: [`crate::msg::GridUpdate`] of `field/obstacles`.
    ObstaclesUpdate,
    /// `field/fires`: [`crate::msg::Fires`].
    Fires,
    /// `field/operator_fires`: [`crate::msg::OperatorFire`].
    OperatorFires,
    /// `plan/goal`: [`crate::msg::Goal`].
    Goal,
    /// `plan/path`: [`crate::msg::Path`].
    Path,
    /// `plan/status`: [`crate::msg::Status`].
    Status,
    /// `plan/stop`: [`crate::msg::Stop`].
    Stop,
    /// `config/field`: [`crate::msg::FieldConfig`].
    FieldConfig,
    /// `field/steps`: [`crate::msg::Step`], the field service's calls into its state machine.
    FieldSteps,
    /// `plan/steps`: [`crate::msg::Step`], the planner's calls into its state machine.
    PlanSteps,
    /// `field/fleet_fires`: [`crate::msg::FleetFires`], the fires of the fleet's map
    /// ([`fleet_fires`]) that the robot's field models besides its own fire map.
    FleetFires,
}

impl Topic {
    /// Every topic, in the order docs/protocol.md lists them.
    pub const ALL: [Self; 23] = [
        Self::Pose,
        Self::RobotStatus,
        Self::Thermal,
        Self::Depth,
        Self::Lidar,
        Self::HotClusters,
        Self::ThermalCloud,
        Self::Occupancy,
        Self::HeatFlux,
        Self::Obstacles,
        Self::OccupancyUpdate,
        Self::HeatFluxUpdate,
        Self::ObstaclesUpdate,
        Self::Fires,
        Self::OperatorFires,
        Self::Goal,
        Self::Path,
        Self::Status,
        Self::Stop,
        Self::FieldConfig,
        Self::FieldSteps,
        Self::PlanSteps,
        Self::FleetFires,
    ];

    /// `(group, name)` of the key.
    #[must_use]
    pub const fn parts(self) -> (&'static str, &'static str) {
        match self {
            Self::Pose => ("state", "pose"),
            Self::RobotStatus => ("state", "status"),
            Self::Thermal => ("sensors", "thermal"),
            Self::Depth => ("sensors", "depth"),
            Self::Lidar => ("sensors", "lidar"),
            Self::HotClusters => ("perception", "hot_clusters"),
            Self::ThermalCloud => ("perception", "thermal_cloud"),
            Self::Occupancy => ("field", "occupancy"),
            Self::HeatFlux => ("field", "heat_flux"),
            Self::OccupancyUpdate => ("field", "occupancy_update"),
            Self::HeatFluxUpdate => ("field", "heat_flux_update"),
            Self::Obstacles => ("field", "obstacles"),
            Self::ObstaclesUpdate => ("field", "obstacles_update"),
            Self::Fires => ("field", "fires"),
            Self::OperatorFires => ("field", "operator_fires"),
            Self::Goal => ("plan", "goal"),
            Self::Path => ("plan", "path"),
            Self::Status => ("plan", "status"),
            Self::Stop => ("plan", "stop"),
            Self::FieldConfig => ("config", "field"),
            Self::FieldSteps => ("field", "steps"),
            Self::PlanSteps => ("plan", "steps"),
            Self::FleetFires => ("field", "fleet_fires"),
        }
    }

    /// The group segment (`field` for [`Topic::Occupancy`]).
    #[must_use]
    pub const fn group(self) -> &'static str {
        self.parts().0
    }

    /// The name segment (`occupancy` for [`Topic::Occupancy`]).
    #[must_use]
    pub const fn name(self) -> &'static str {
        self.parts().1
    }

    /// `group/name`, the key relative to `firefield/{robot_id}/`.
    #[must_use]
    pub fn suffix(self) -> String {
        let (group, name) = self.parts();
        format!("{group}/{name}")
    }

    /// The full key for `robot`.
    #[must_use]
    pub fn key(self, robot: &RobotId) -> String {
        let (group, name) = self.parts();
        format!("{ROOT}/{robot}/{group}/{name}")
    }

    /// The key of every robot: `firefield/*/{group}/{name}`.
    #[must_use]
    pub fn fleet_key(self) -> String {
        let (group, name) = self.parts();
        format!("{ROOT}/*/{group}/{name}")
    }

    /// Name of the payload type in [`crate::msg`] (`"Grid"` for [`Topic::Occupancy`]).
    #[must_use]
    pub const fn payload(self) -> &'static str {
        match self {
            Self::Pose => "Pose",
            Self::Thermal => "ThermalImage",
            Self::Depth => "DepthImage",
            Self::Lidar | Self::ThermalCloud => "PointCloud",
            Self::HotClusters => "HotClusters",
            Self::Occupancy | Self::HeatFlux | Self::Obstacles => "Grid",
            Self::OccupancyUpdate | Self::HeatFluxUpdate | Self::ObstaclesUpdate => "GridUpdate",
            Self::Fires => "Fires",
            Self::OperatorFires => "OperatorFire",
            Self::Goal => "Goal",
            Self::Path => "Path",
            Self::Status | Self::RobotStatus => "Status",
            Self::Stop => "Stop",
            Self::FieldConfig => "FieldConfig",
            Self::FieldSteps | Self::PlanSteps => "Step",
            Self::FleetFires => "FleetFires",
        }
    }

    /// The key of the windowed updates of a grid topic (`field/occupancy_update` for
    /// [`Topic::Occupancy`]; see [`crate::updates`]).
    #[must_use]
    pub const fn update_topic(self) -> Option<Self> {
        match self {
            Self::Occupancy => Some(Self::OccupancyUpdate),
            Self::HeatFlux => Some(Self::HeatFluxUpdate),
            Self::Obstacles => Some(Self::ObstaclesUpdate),
            _ => None,
        }
    }

    /// The grid topic whose windowed updates this topic carries ([`Topic::Occupancy`] for
    /// `field/occupancy_update`).
    #[must_use]
    pub const fn updated_grid(self) -> Option<Self> {
        match self {
            Self::OccupancyUpdate => Some(Self::Occupancy),
            Self::HeatFluxUpdate => Some(Self::HeatFlux),
            Self::ObstaclesUpdate => Some(Self::Obstacles),
            _ => None,
        }
    }

    /// Whether this topic carries bulk: large messages, each superseded by the next (the sensor
    /// streams, the thermal cloud, the full grids; a full grid lost is restored by the field's
    /// periodic republish or a subscriber's resync). Bulk goes at a lower Zenoh priority than
    /// every other message, which is small and holds state a later message does not restore, or
    /// restores only at a cost (a grid update lost costs every subscriber a resync of the whole
    /// grid, megabytes at 2000 × 2000; a stop, a goal or a path lost is a command lost). A link
    /// that bulk fills still carries those first, and drops bulk instead of them.
    #[must_use]
    pub const fn bulk(self) -> bool {
        matches!(
            self,
            Self::Thermal
                | Self::Depth
                | Self::Lidar
                | Self::ThermalCloud
                | Self::Occupancy
                | Self::HeatFlux
                | Self::Obstacles
        )
    }

    /// The topic with this group and name, if any.
    #[must_use]
    pub fn from_parts(group: &str, name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.parts() == (group, name))
    }
}

impl fmt::Display for Topic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (group, name) = self.parts();
        write!(f, "{group}/{name}")
    }
}

/// `firefield/{robot_id}/{group}/{name}` for a robot id already read off a key (a subscriber of
/// a fleet's keys knows each robot by the id in its keys).
#[must_use]
pub fn key_of(robot_id: &str, topic: Topic) -> String {
    format!("{ROOT}/{robot_id}/{}", topic.suffix())
}

/// `firefield/{robot}/state/pose`. Payload: [`crate::msg::Pose`].
#[must_use]
pub fn pose(robot: &RobotId) -> String {
    Topic::Pose.key(robot)
}

/// `firefield/{robot}/state/status`. Payload: [`crate::msg::Status`], the robot's own
/// reports (`link_lost`, `following` again), beside the planner's on `plan/status`.
#[must_use]
pub fn robot_status(robot: &RobotId) -> String {
    Topic::RobotStatus.key(robot)
}

/// `firefield/{robot}/sensors/thermal`. Payload: [`crate::msg::ThermalImage`].
#[must_use]
pub fn thermal(robot: &RobotId) -> String {
    Topic::Thermal.key(robot)
}

/// `firefield/{robot}/sensors/depth`. Payload: [`crate::msg::DepthImage`].
#[must_use]
pub fn depth(robot: &RobotId) -> String {
    Topic::Depth.key(robot)
}

/// `firefield/{robot}/sensors/lidar`. Payload: [`crate::msg::PointCloud`] (map frame,
/// `has_temperature = false`).
#[must_use]
pub fn lidar(robot: &RobotId) -> String {
    Topic::Lidar.key(robot)
}

/// `firefield/{robot}/perception/hot_clusters`. Payload: [`crate::msg::HotClusters`].
#[must_use]
pub fn hot_clusters(robot: &RobotId) -> String {
    Topic::HotClusters.key(robot)
}

/// `firefield/{robot}/perception/thermal_cloud`. Payload: [`crate::msg::PointCloud`] (map
/// frame, downsampled, `has_temperature = true`).
#[must_use]
pub fn thermal_cloud(robot: &RobotId) -> String {
    Topic::ThermalCloud.key(robot)
}

/// `firefield/{robot}/field/occupancy`. Payload: [`crate::msg::Grid`] with encoding
/// `occupancy_u8` (`round(O·254)`, 254 lethal, 255 unknown).
#[must_use]
pub fn occupancy(robot: &RobotId) -> String {
    Topic::Occupancy.key(robot)
}

/// `firefield/{robot}/field/heat_flux`. Payload: [`crate::msg::Grid`] with encoding `f32_le`
/// (W/m² per cell).
#[must_use]
pub fn heat_flux(robot: &RobotId) -> String {
    Topic::HeatFlux.key(robot)
}

/// `firefield/{robot}/field/obstacles`. Payload: [`crate::msg::Grid`] with encoding
/// `occupancy_u8`, 254 on every geometric obstacle cell and 0 elsewhere.
#[must_use]
pub fn obstacles(robot: &RobotId) -> String {
    Topic::Obstacles.key(robot)
}

/// `firefield/{robot}/field/occupancy_update`. Payload: [`crate::msg::GridUpdate`], the
/// changed window of the occupancy grid when it is much smaller than the grid (see
/// [`crate::updates`]); `field/occupancy` still carries every full grid that is not sent so.
#[must_use]
pub fn occupancy_update(robot: &RobotId) -> String {
    Topic::OccupancyUpdate.key(robot)
}

/// `firefield/{robot}/field/heat_flux_update`. Payload: [`crate::msg::GridUpdate`] of the
/// heat-flux grid (encoding `f32_le`), as [`occupancy_update`].
#[must_use]
pub fn heat_flux_update(robot: &RobotId) -> String {
    Topic::HeatFluxUpdate.key(robot)
}

/// `firefield/{robot}/field/obstacles_update`. Payload: [`crate::msg::GridUpdate`] of the
/// obstacle grid, as [`occupancy_update`].
#[must_use]
pub fn obstacles_update(robot: &RobotId) -> String {
    Topic::ObstaclesUpdate.key(robot)
}

/// `firefield/{robot}/field/fires`. Payload: [`crate::msg::Fires`] (the edge's fire map).
#[must_use]
pub fn fires(robot: &RobotId) -> String {
    Topic::Fires.key(robot)
}

/// `firefield/{robot}/field/operator_fires`. Payload: [`crate::msg::OperatorFire`] (an
/// operator adds or clears a fire).
#[must_use]
pub fn operator_fires(robot: &RobotId) -> String {
    Topic::OperatorFires.key(robot)
}

/// `firefield/{robot}/plan/goal`. Payload: [`crate::msg::Goal`].
#[must_use]
pub fn goal(robot: &RobotId) -> String {
    Topic::Goal.key(robot)
}

/// `firefield/{robot}/plan/path`. Payload: [`crate::msg::Path`].
#[must_use]
pub fn path(robot: &RobotId) -> String {
    Topic::Path.key(robot)
}

/// `firefield/{robot}/plan/status`. Payload: [`crate::msg::Status`].
#[must_use]
pub fn status(robot: &RobotId) -> String {
    Topic::Status.key(robot)
}

/// `firefield/{robot}/plan/stop`. Payload: [`crate::msg::Stop`] (operator stop command).
#[must_use]
pub fn stop(robot: &RobotId) -> String {
    Topic::Stop.key(robot)
}

/// `firefield/{robot}/config/field`. Payload: [`crate::msg::FieldConfig`].
#[must_use]
pub fn field_config(robot: &RobotId) -> String {
    Topic::FieldConfig.key(robot)
}

/// `firefield/{robot}/alive/{service}`: a liveliness token, no payload.
#[must_use]
pub fn alive(robot: &RobotId, service: Service) -> String {
    format!("{ROOT}/{robot}/{ALIVE_GROUP}/{service}")
}

/// `firefield/{robot}/**`: everything about one robot.
#[must_use]
pub fn all(robot: &RobotId) -> String {
    format!("{ROOT}/{robot}/**")
}

/// `firefield/{robot}/alive/*`: the liveliness tokens of one robot's services.
#[must_use]
pub fn robot_alive(robot: &RobotId) -> String {
    format!("{ROOT}/{robot}/{ALIVE_GROUP}/*")
}
