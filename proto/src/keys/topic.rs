//! Every topic with its payload type ([`Typed`]), named as [`Topic`]'s variants.

use super::{Topic, Typed};
use crate::msg::{
    DepthImage, FieldConfig, Fires, FleetFires, Goal, Grid, GridUpdate, HotClusters, OperatorFire,
    Path, PointCloud, Pose, Status, Step, Stop, ThermalImage,
};

/// `{group}/{name}` of [`Topic::Pose`]: [`Pose`].
pub const POSE: Typed<Pose> = Typed::new(Topic::Pose);
/// `{group}/{name}` of [`Topic::RobotStatus`]: [`Status`].
pub const ROBOT_STATUS: Typed<Status> = Typed::new(Topic::RobotStatus);
/// `{group}/{name}` of [`Topic::Thermal`]: [`ThermalImage`].
pub const THERMAL: Typed<ThermalImage> = Typed::new(Topic::Thermal);
/// `{group}/{name}` of [`Topic::Depth`]: [`DepthImage`].
pub const DEPTH: Typed<DepthImage> = Typed::new(Topic::Depth);
/// `{group}/{name}` of [`Topic::Lidar`]: [`PointCloud`].
pub const LIDAR: Typed<PointCloud> = Typed::new(Topic::Lidar);
/// `{group}/{name}` of [`Topic::HotClusters`]: [`HotClusters`].
pub const HOT_CLUSTERS: Typed<HotClusters> = Typed::new(Topic::HotClusters);
/// `{group}/{name}` of [`Topic::ThermalCloud`]: [`PointCloud`].
pub const THERMAL_CLOUD: Typed<PointCloud> = Typed::new(Topic::ThermalCloud);
/// `{group}/{name}` of [`Topic::Occupancy`]: [`Grid`].
pub const OCCUPANCY: Typed<Grid> = Typed::new(Topic::Occupancy);
/// `{group}/{name}` of [`Topic::HeatFlux`]: [`Grid`].
pub const HEAT_FLUX: Typed<Grid> = Typed::new(Topic::HeatFlux);
/// `{group}/{name}` of [`Topic::Obstacles`]: [`Grid`].
pub const OBSTACLES: Typed<Grid> = Typed::new(Topic::Obstacles);
/// `{group}/{name}` of [`Topic::OccupancyUpdate`]: [`GridUpdate`].
pub const OCCUPANCY_UPDATE: Typed<GridUpdate> = Typed::new(Topic::OccupancyUpdate);
/// `{group}/{name}` of [`Topic::HeatFluxUpdate`]: [`GridUpdate`].
pub const HEAT_FLUX_UPDATE: Typed<GridUpdate> = Typed::new(Topic::HeatFluxUpdate);
/// `{group}/{name}` of [`Topic::ObstaclesUpdate`]: [`GridUpdate`].
pub const OBSTACLES_UPDATE: Typed<GridUpdate> = Typed::new(Topic::ObstaclesUpdate);
/// `{group}/{name}` of [`Topic::Fires`]: [`Fires`].
pub const FIRES: Typed<Fires> = Typed::new(Topic::Fires);
/// `{group}/{name}` of [`Topic::OperatorFires`]: [`OperatorFire`].
pub const OPERATOR_FIRES: Typed<OperatorFire> = Typed::new(Topic::OperatorFires);
/// `{group}/{name}` of [`Topic::Goal`]: [`Goal`].
pub const GOAL: Typed<Goal> = Typed::new(Topic::Goal);
/// `{group}/{name}` of [`Topic::Path`]: [`Path`].
pub const PATH: Typed<Path> = Typed::new(Topic::Path);
/// `{group}/{name}` of [`Topic::Status`]: [`Status`].
pub const STATUS: Typed<Status> = Typed::new(Topic::Status);
/// `{group}/{name}` of [`Topic::Stop`]: [`Stop`].
pub const STOP: Typed<Stop> = Typed::new(Topic::Stop);
/// `{group}/{name}` of [`Topic::FieldConfig`]: [`FieldConfig`].
pub const FIELD_CONFIG: Typed<FieldConfig> = Typed::new(Topic::FieldConfig);
/// `{group}/{name}` of [`Topic::FieldSteps`]: [`Step`].
pub const FIELD_STEPS: Typed<Step> = Typed::new(Topic::FieldSteps);
/// `{group}/{name}` of [`Topic::PlanSteps`]: [`Step`].
pub const PLAN_STEPS: Typed<Step> = Typed::new(Topic::PlanSteps);
/// `{group}/{name}` of [`Topic::FleetFires`]: [`FleetFires`].
pub const FLEET_FIRES: Typed<FleetFires> = Typed::new(Topic::FleetFires);

#[cfg(test)]
mod tests {
    use super::*;

    fn payload<T>(_: Typed<T>) -> &'static str {
        std::any::type_name::<T>().rsplit("::").next().unwrap_or("")
    }

    #[test]
    fn each_typed_topic_carries_the_payload_its_topic_documents() {
        let all = [
            (payload(POSE), POSE.topic()),
            (payload(ROBOT_STATUS), ROBOT_STATUS.topic()),
            (payload(THERMAL), THERMAL.topic()),
            (payload(DEPTH), DEPTH.topic()),
            (payload(LIDAR), LIDAR.topic()),
            (payload(HOT_CLUSTERS), HOT_CLUSTERS.topic()),
            (payload(THERMAL_CLOUD), THERMAL_CLOUD.topic()),
            (payload(OCCUPANCY), OCCUPANCY.topic()),
            (payload(HEAT_FLUX), HEAT_FLUX.topic()),
            (payload(OBSTACLES), OBSTACLES.topic()),
            (payload(OCCUPANCY_UPDATE), OCCUPANCY_UPDATE.topic()),
            (payload(HEAT_FLUX_UPDATE), HEAT_FLUX_UPDATE.topic()),
            (payload(OBSTACLES_UPDATE), OBSTACLES_UPDATE.topic()),
            (payload(FIRES), FIRES.topic()),
            (payload(OPERATOR_FIRES), OPERATOR_FIRES.topic()),
            (payload(GOAL), GOAL.topic()),
            (payload(PATH), PATH.topic()),
            (payload(STATUS), STATUS.topic()),
            (payload(STOP), STOP.topic()),
            (payload(FIELD_CONFIG), FIELD_CONFIG.topic()),
            (payload(FIELD_STEPS), FIELD_STEPS.topic()),
            (payload(PLAN_STEPS), PLAN_STEPS.topic()),
            (payload(FLEET_FIRES), FLEET_FIRES.topic()),
        ];
        assert_eq!(all.len(), Topic::ALL.len());
        for (i, (name, topic)) in all.into_iter().enumerate() {
            assert_eq!(name, topic.payload(), "{topic:?}");
            assert_eq!(topic, Topic::ALL[i]);
        }
    }
}
