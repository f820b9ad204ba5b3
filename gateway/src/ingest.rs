//! The Zenoh side: every robot's state keys and liveliness tokens, and the fleet's fire map,
//! into the [`Fleet`].

use std::sync::Arc;

use firefield_bus::{Bus, BusError, GridSubscriber, Subscriber};
use firefield_proto::keys::{self, topic};
use firefield_proto::msg::{
    FieldConfig, Fires, FleetFires, Goal, GridEncoding, Path, Pose, Status,
};
use zenoh::sample::SampleKind;

use crate::state::{Fleet, Kind, Layer, Timed};

/// The subscribers of the fleet's keys.
pub(crate) struct Inputs {
    pose: Subscriber<Pose>,
    goal: Subscriber<Goal>,
    path: Subscriber<Path>,
    status: Subscriber<Status>,
    /// The robot's own reports (`state/status`).
    robot_status: Subscriber<Status>,
    fires: Subscriber<Fires>,
    config: Subscriber<FieldConfig>,
    /// Full grids and their windowed updates, assembled per robot.
    occupancy: GridSubscriber,
    heat_flux: GridSubscriber,
    /// `firefield/fleet/fires`, the edge's fleet map (latched: the latest comes at once).
    fleet_fires: Subscriber<FleetFires>,
    alive: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
}

impl Inputs {
    /// Subscribes `firefield/*/...` for every key an operator watches, the fleet's fire map,
    /// and the liveliness of every service (with the tokens already there).
    pub async fn open(bus: &Bus) -> Result<Self, BusError> {
        let alive_keys = format!("{}/*/{}/*", keys::ROOT, keys::ALIVE_GROUP);
        let alive = bus
            .session()
            .liveliness()
            .declare_subscriber(alive_keys.clone())
            .history(true)
            .await
            .map_err(|e| BusError::Declare {
                what: "liveliness subscriber",
                key: alive_keys,
                reason: e.to_string(),
            })?;
        Ok(Self {
            pose: bus.subscribe_fleet(topic::POSE, 64).await?,
            goal: bus.subscribe_fleet(topic::GOAL, 16).await?,
            path: bus.subscribe_fleet(topic::PATH, 16).await?,
            status: bus.subscribe_fleet(topic::STATUS, 64).await?,
            robot_status: bus.subscribe_fleet(topic::ROBOT_STATUS, 16).await?,
            fires: bus.subscribe_fleet(topic::FIRES, 16).await?,
            config: bus.subscribe_fleet(topic::FIELD_CONFIG, 16).await?,
            occupancy: bus.subscribe_grid_fleet(topic::OCCUPANCY, 2).await?,
            heat_flux: bus.subscribe_grid_fleet(topic::HEAT_FLUX, 2).await?,
            fleet_fires: bus.subscribe_key(keys::fleet_fires(), 4).await?,
            alive,
        })
    }

    /// Feeds `fleet` until the session closes.
    pub async fn run(mut self, fleet: Arc<Fleet>) {
        loop {
            tokio::select! {
                Some(m) = self.pose.recv() => {
                    let id = m.robot_id.clone();
                    fleet.update(&id, Kind::Pose, |r| r.pose = Some(Timed::now(m)));
                }
                Some(m) = self.goal.recv() => {
                    let id = m.robot_id.clone();
                    fleet.update(&id, Kind::Goal, |r| r.goal = Some(Timed::now(m)));
                }
                Some(m) = self.path.recv() => {
                    let id = m.robot_id.clone();
                    fleet.update(&id, Kind::Path, |r| r.path = Some(Timed::now(m)));
                }
                Some(m) = self.status.recv() => {
                    let id = m.robot_id.clone();
                    fleet.update(&id, Kind::Status, |r| r.status = Some(Timed::now(m)));
                }
                Some(m) = self.robot_status.recv() => {
                    let id = m.robot_id.clone();
                    fleet.update(&id, Kind::RobotStatus, |r| r.own_status = Some(Timed::now(m)));
                }
                Some(m) = self.fires.recv() => {
                    let id = m.robot_id.clone();
                    fleet.update(&id, Kind::Fires, |r| r.fires = Some(Timed::now(m)));
                }
                Some(m) = self.config.recv() => {
                    let id = m.robot_id.clone();
                    fleet.update(&id, Kind::Config, |r| r.config = Some(Timed::now(m)));
                }
                Some(g) = self.occupancy.recv() => {
                    if g.encoding == GridEncoding::OccupancyU8 {
                        let id = g.robot_id.clone();
                        fleet.update_grid(&id, Layer::Occupancy, g);
                    } else {
                        tracing::warn!(robot = %g.robot_id, encoding = %g.encoding, "field/occupancy must be occupancy_u8: dropped");
                    }
                }
                Some(g) = self.heat_flux.recv() => {
                    if g.encoding == GridEncoding::F32Le {
                        let id = g.robot_id.clone();
                        fleet.update_grid(&id, Layer::HeatFlux, g);
                    } else {
                        tracing::warn!(robot = %g.robot_id, encoding = %g.encoding, "field/heat_flux must be f32_le: dropped");
                    }
                }
                Some(m) = self.fleet_fires.recv() => {
                    if m.robot_id.is_empty() {
                        fleet.update_fleet_fires(m);
                    } else {
                        tracing::warn!(robot = %m.robot_id, "firefield/fleet/fires must have an empty robot_id (it is no robot's view): dropped");
                    }
                }
                Ok(sample) = self.alive.recv_async() => {
                    let Some(parsed) = keys::parse(sample.key_expr().as_str()) else { continue };
                    let Some(service) = parsed.service() else { continue };
                    let alive = sample.kind() == SampleKind::Put;
                    fleet.update(parsed.robot_id.as_str(), Kind::Services, |r| {
                        r.services.insert(service, alive);
                    });
                }
                else => break,
            }
        }
        tracing::debug!("gateway inputs closed");
    }
}
