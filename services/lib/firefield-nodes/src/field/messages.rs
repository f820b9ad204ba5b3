//! The field node's inputs and outputs.

use firefield_proto::msg::{
    FieldConfig, Fires, FleetFires, HotClusters, OperatorFire, PointCloud, Pose,
};

#[cfg(doc)]
use crate::sequence::Sequencer;
use crate::sequence::{Cadence, Sequenced};
use crate::wire_grid::GridChange;

/// What the field node publishes after an update; `None` where nothing changed. The grids are
/// the node's own, patched by its next update (snapshot one to keep it).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FieldOutput {
    pub occupancy: Option<GridChange>,
    pub heat_flux: Option<GridChange>,
    /// The geometric obstacles (`field/obstacles`): what an escape must never enter.
    pub obstacles: Option<GridChange>,
    pub fires: Option<Fires>,
}

/// An input of the field node. The field service and `firefield replay --run-edge` hand the
/// node its inputs one at a time in the order of a [`Sequencer`] (see [`Sequenced::sequencer`]),
/// each at its own stamp, so that the same inputs give the same outputs however they arrived.
#[derive(Debug, Clone)]
pub enum FieldInput {
    Config(FieldConfig),
    OperatorFire(OperatorFire),
    Pose(Pose),
    Lidar(PointCloud),
    HotClusters(HotClusters),
    /// The fleet's fires this robot does not report itself (`field/fleet_fires`).
    FleetFires(FleetFires),
}

impl Sequenced for FieldInput {
    /// The streams in rank order (at equal stamps: config, operator fires, pose, LiDAR, hot
    /// clusters, the fleet's fires): the robot's pose and sensors and perception's clusters are
    /// periodic, the operator's commands and the fleet's map sporadic.
    const CADENCE: &'static [Cadence] = &[
        Cadence::Sporadic,
        Cadence::Sporadic,
        Cadence::Periodic,
        Cadence::Periodic,
        Cadence::Periodic,
        Cadence::Sporadic,
    ];
    const CAPACITY: usize = 512;

    fn stream(&self) -> usize {
        match self {
            Self::Config(_) => 0,
            Self::OperatorFire(_) => 1,
            Self::Pose(_) => 2,
            Self::Lidar(_) => 3,
            Self::HotClusters(_) => 4,
            Self::FleetFires(_) => 5,
        }
    }

    fn stamp_ns(&self) -> u64 {
        match self {
            Self::Config(m) => m.stamp_ns,
            Self::OperatorFire(m) => m.stamp_ns,
            Self::Pose(m) => m.stamp_ns,
            Self::Lidar(m) => m.stamp_ns,
            Self::HotClusters(m) => m.stamp_ns,
            Self::FleetFires(m) => m.stamp_ns,
        }
    }
}
