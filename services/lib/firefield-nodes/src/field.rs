//! The field service's logic (edge): accumulates LiDAR into the height grid, keeps the fire
//! map (observations, clearing when seen cold, operator fires), and keeps the fire-aware
//! occupancy and heat flux (Algorithm 1) up to date when an input changed, with an
//! [`IncrementalField`]: a LiDAR scan or a fire change costs what it changes, and the result
//! is [`Field::compute`]'s on the same inputs, bit for bit. Outputs are produced only when they
//! differ from the last ones; the wire grids are patched in place where the field may have
//! changed (see [`crate::wire_grid`]), each output with the window of its changed cells.

use firefield_core::detect::{Cluster, FireRule};
use firefield_core::field::{
    Field, FieldParams, HeightGrid, InsertStats, InsertWorkspace, LineOfSight,
};
use firefield_core::fire::Caution;
use firefield_core::firemap::{
    FireMap, FireMapChange, FireMapParams, FireSource, Observation, Sees, ThermalView,
};
use firefield_core::grid::GridSpec;
use firefield_core::ground::GroundMode;
use firefield_core::incremental::{Changed, IncrementalField};
use firefield_core::los;
use firefield_proto::RobotId;
use firefield_proto::msg::{
    self, FieldConfig, Fires, FleetFire, FleetFires, GridEncoding, Header, HotClusters,
    OperatorFire, OperatorFireAction, PointCloud, Pose,
};
use nalgebra::{Point2, Point3, Vector3};

use crate::NodeError;
use crate::convert::{CameraCache, isometry, wire_spec};
use crate::sequence::Sequenced;
use crate::wire_grid::WireGrid;

/// The field node's default minimum cluster size of a fire: [`FireRule::default`]'s (see
/// [`firefield_core::detect::DEFAULT_MIN_FIRE_POINTS`] for why).
pub use firefield_core::detect::DEFAULT_MIN_FIRE_POINTS;

mod messages;

pub use messages::{FieldInput, FieldOutput};

/// The field node's ground step ([`FieldParams::with_ground_step_m`]): its local ground is rounded
/// to the centimetre, so that the micrometres by which the floor's 20th percentile moves with
/// nearly every LiDAR scan do not recompute the whole map each time.
pub const GROUND_STEP_M: f64 = 0.01;

/// The field node's ground mode unless [`FieldNode::with_ground`] says otherwise: local ground
/// with the default obstacle height (free-space clearing, floors under ceilings, each region's
/// own ground; see [`firefield_core::ground`]), what a real building needs. The paper's
/// Algorithm 1 is [`GroundMode::Paper`].
pub const DEFAULT_GROUND: GroundMode = GroundMode::Local {
    max_obstacle_height_m: firefield_core::ground::DEFAULT_MAX_OBSTACLE_HEIGHT_M,
};

/// `params` with the node's [`GROUND_STEP_M`] (a valid step: finite and positive) and its
/// ground mode (validated when it was set).
fn with_node_ground(params: FieldParams, ground: GroundMode) -> FieldParams {
    let params = params.with_ground_step_m(GROUND_STEP_M).unwrap_or(params);
    params.with_ground(ground).unwrap_or(params)
}

/// One LiDAR scan waiting for the next update: its points inside the map, and the sensor's
/// origin when the message gave it (then the scan clears the free space along its beams).
#[derive(Debug)]
struct PendingScan {
    origin: Option<Point3<f64>>,
    points: Vec<Point3<f64>>,
}

/// The field node.
#[derive(Debug)]
pub struct FieldNode {
    robot: RobotId,
    spec: GridSpec,
    params: FieldParams,
    mode: LineOfSight,
    /// Which hot clusters are observed as fires: every one that passes.
    fire_rule: FireRule,
    /// LiDAR scans taken since the last update, folded into the field by the next
    /// [`FieldNode::update`] in the order they came (until then, clearing fires judges
    /// occlusion on the last field, as the field published says).
    pending: Vec<PendingScan>,
    robot_xy_m: Point2<f64>,
    fire_map: FireMap,
    /// The fleet's fires this robot does not report itself, modelled besides `fire_map`
    /// ([`crate::fleet::modelled_fires`]).
    fleet: Vec<FleetFire>,
    /// The field of the last update and what it was computed from (`None` before the first):
    /// its obstacles judge occlusion in clearing.
    field: Option<IncrementalField>,
    /// Whether a config has been taken (see [`FieldNode::on_config`]).
    configured: bool,
    dirty: bool,
    /// The wire grids of the last output.
    occupancy: WireGrid,
    obstacles: WireGrid,
    heat_flux: WireGrid,
    last_fires: Option<(Vec<msg::Fire>, f64)>,
    /// The model of the thermal camera whose view comes with the hot clusters, kept while it
    /// stays the same.
    view_camera: CameraCache,
}

impl FieldNode {
    #[must_use]
    pub fn new(robot: RobotId, spec: GridSpec, params: FieldParams) -> Self {
        Self {
            robot,
            spec,
            params: with_node_ground(params, DEFAULT_GROUND),
            // The paper's Bresenham cells, found in time linear in the map.
            mode: LineOfSight::Linear,
            fire_rule: FireRule::default(),
            pending: Vec::new(),
            robot_xy_m: Point2::new(
                spec.origin_x_m() + 0.5 * spec.width() as f64 * spec.resolution_m(),
                spec.origin_y_m() + 0.5 * spec.height() as f64 * spec.resolution_m(),
            ),
            // The modelled fires follow their estimates in steps of half a cell.
            fire_map: FireMap::new(FireMapParams {
                follow_m: 0.5 * spec.resolution_m(),
                ..FireMapParams::default()
            }),
            fleet: Vec::new(),
            field: None,
            configured: false,
            // Nothing to publish before the first input that changes the map: the first map does
            // not depend on which input a late-starting service happens to see first.
            dirty: false,
            occupancy: WireGrid::default(),
            obstacles: WireGrid::default(),
            heat_flux: WireGrid::default(),
            last_fires: None,
            view_camera: CameraCache::default(),
        }
    }

    /// The robot this node serves.
    #[must_use]
    pub fn robot_id(&self) -> &RobotId {
        &self.robot
    }

    #[must_use]
    pub fn spec(&self) -> &GridSpec {
        &self.spec
    }

    #[must_use]
    pub fn params(&self) -> FieldParams {
        self.params
    }

    /// The node with another ground mode than [`DEFAULT_GROUND`] (its height validated);
    /// [`GroundMode::Paper`] is the paper's Algorithm 1, as `firefield field` computes by
    /// default. Set before the first map.
    pub fn with_ground(mut self, ground: GroundMode) -> Result<Self, NodeError> {
        self.params = self
            .params
            .with_ground(ground)
            .map_err(|e| NodeError::Invalid(e.to_string()))?;
        Ok(self)
    }

    /// The node with another rule for which hot clusters are fires (by default
    /// [`FireRule::default`], as `firefield field --all-clusters`).
    #[must_use]
    pub fn with_fire_rule(mut self, rule: FireRule) -> Self {
        self.fire_rule = rule;
        self
    }

    /// Which hot clusters the node observes as fires.
    #[must_use]
    pub fn fire_rule(&self) -> FireRule {
        self.fire_rule
    }

    #[must_use]
    pub fn fire_map(&self) -> &FireMap {
        &self.fire_map
    }

    /// Takes the fire map another edge published for this robot (its last `field/fires`), when
    /// this edge takes the robot over: the fires as that edge modelled them, with their ids and
    /// sources. Their height is not on the wire: 0.3 m, a flame's centroid above the floor.
    pub fn seed_fire_map(&mut self, fires: &Fires) {
        let tracked = fires
            .fires
            .iter()
            .filter_map(|f| {
                let fire = if f.power_w > 0.0 {
                    firefield_core::fire::Fire::from_power(f.x_m, f.y_m, f.power_w)
                } else {
                    firefield_core::fire::Fire::from_radius(f.x_m, f.y_m, f.radius_m)
                }
                .ok()?;
                Some(firefield_core::firemap::TrackedFire {
                    id: f.id,
                    fire,
                    estimate: None,
                    z_m: 0.3,
                    source: match f.source {
                        msg::FireSource::Observed => FireSource::Observed,
                        msg::FireSource::Operator => FireSource::Operator,
                    },
                    first_seen_ns: f.last_seen_ns,
                    last_seen_ns: f.last_seen_ns,
                    n_observations: 1,
                    cold_frames: 0,
                })
            })
            .collect();
        self.fire_map = FireMap::with_fires(self.fire_map.params(), tracked);
        self.dirty = true;
    }

    /// Replaces the fire map: the edge's saved state, after a restart.
    pub fn restore_fire_map(&mut self, map: FireMap) {
        self.fire_map = map;
        self.dirty = true;
    }

    /// The last field computed.
    #[must_use]
    pub fn field(&self) -> Option<&Field> {
        self.field.as_ref().map(IncrementalField::field)
    }

    /// A LiDAR scan in the map frame; its points go into the height grid at the next
    /// [`FieldNode::update`]. With the sensor's origin (`sensor_origin_m`) and the node in
    /// local ground mode, the scan first clears the free space its beams pass through.
    pub fn on_lidar(&mut self, scan: &PointCloud) -> Result<InsertStats, NodeError> {
        let mut stats = InsertStats::default();
        let xyz = scan.xyz()?;
        let origin = match scan.sensor_origin_m {
            Some([x, y, z]) if x.is_finite() && y.is_finite() && z.is_finite() => {
                Some(Point3::new(x, y, z))
            }
            Some(_) => {
                return Err(NodeError::Invalid(
                    "sensor_origin_m must be finite".to_owned(),
                ));
            }
            None => None,
        };
        let mut points = Vec::with_capacity(xyz.len());
        for p in xyz {
            let point = Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            // Filtered and counted as `HeightGrid::insert` filters and counts them.
            if stats.admit(&self.spec, &point).is_some() {
                points.push(point);
            }
        }
        self.pending.push(PendingScan { origin, points });
        self.dirty = true;
        Ok(stats)
    }

    /// The robot's pose: the local ground is taken around it.
    pub fn on_pose(&mut self, pose: &Pose) {
        self.robot_xy_m = Point2::new(pose.x_m, pose.y_m);
    }

    /// Live parameters from `config/field`.
    pub fn on_config(&mut self, config: &FieldConfig) -> Result<(), NodeError> {
        let params = with_node_ground(
            FieldParams::new(
                Caution::new(config.caution)?,
                config.h_robot_m,
                config.robot_radius_m,
            )?,
            self.params.ground_mode(),
        );
        // The first config, before any map, sets the parameters without computing a map: the
        // first map comes with the first input that changes it, whatever the parameters
        // started as (the live service's start-up ones, or a re-run's defaults).
        let first = !self.configured && self.field.is_none();
        self.configured = true;
        if params != self.params {
            self.params = params;
            self.dirty |= !first;
        }
        Ok(())
    }

    /// Hot clusters of one frame (map frame): every cluster that passes the node's
    /// [`FireRule`] is observed as a fire, fitted as detection fits it ([`Cluster::from_box`]);
    /// tracked fires the camera saw cold, unoccluded, are cleared.
    pub fn on_hot_clusters(
        &mut self,
        now_ns: u64,
        msg: &HotClusters,
    ) -> Result<FireMapChange, NodeError> {
        let observations: Vec<Observation> = msg
            .clusters
            .iter()
            .map(|c| {
                Cluster::from_box(
                    c.id,
                    c.n_points as usize,
                    c.centroid,
                    c.min,
                    c.max,
                    c.max_temperature_k,
                )
            })
            .filter(|c| self.fire_rule.is_fire(c))
            .map(|c| Observation {
                fire: c.fire(),
                z_m: c.centroid[2],
            })
            .collect();
        let view = match &msg.view {
            Some(v) => Some(EdgeView {
                view: ThermalView::frustum(
                    isometry(&v.map_from_thermal),
                    self.view_camera
                        .get(&v.intrinsics, v.width, v.height)?
                        .clone(),
                    v.max_range_m,
                ),
                obstacles: self
                    .field
                    .as_ref()
                    .map(|f| (f.field().spec, f.field().obstacle.as_slice())),
            }),
            None => None,
        };
        let change =
            self.fire_map
                .observe(now_ns, &observations, view.as_ref().map(|v| v as &dyn Sees));
        if !change.is_empty() {
            self.dirty = true;
        }
        Ok(change)
    }

    /// An operator adds or clears a fire.
    pub fn on_operator_fire(
        &mut self,
        now_ns: u64,
        msg: &OperatorFire,
    ) -> Result<Option<u32>, NodeError> {
        let id = match msg.action {
            OperatorFireAction::Add {
                fire_id,
                x_m,
                y_m,
                power_w,
            } => {
                if let Some(old) = fire_id {
                    self.fire_map.clear(old);
                }
                Some(self.fire_map.add_operator(now_ns, x_m, y_m, power_w)?)
            }
            OperatorFireAction::Clear { fire_id } => {
                if !self.fire_map.clear(fire_id) {
                    return Err(NodeError::Invalid(format!("no fire {fire_id} to clear")));
                }
                None
            }
        };
        self.dirty = true;
        Ok(id)
    }

    /// The fleet's fires this robot does not report itself (its `field/fleet_fires`): modelled
    /// besides its own fire map from the next update on. They are not in its `field/fires`, which
    /// stays its own map, and only the fleet's map adds or clears them.
    pub fn on_fleet_fires(&mut self, msg: &FleetFires) {
        if self.fleet != msg.fires {
            self.fleet.clone_from(&msg.fires);
            self.dirty = true;
        }
    }

    /// The fleet's fires the node holds.
    #[must_use]
    pub fn fleet_fires(&self) -> &[FleetFire] {
        &self.fleet
    }

    /// Takes one input at its own stamp (the fire map's times are the inputs' stamps, never a
    /// clock); the field is recomputed by the next [`FieldNode::update`].
    pub fn apply(&mut self, input: &FieldInput) -> Result<(), NodeError> {
        let stamp = input.stamp_ns();
        match input {
            FieldInput::Config(m) => self.on_config(m),
            FieldInput::OperatorFire(m) => self.on_operator_fire(stamp, m).map(|_| ()),
            FieldInput::Pose(m) => {
                self.on_pose(m);
                Ok(())
            }
            FieldInput::Lidar(m) => self.on_lidar(m).map(|_| ()),
            FieldInput::HotClusters(m) => self.on_hot_clusters(stamp, m).map(|_| ()),
            FieldInput::FleetFires(m) => {
                self.on_fleet_fires(m);
                Ok(())
            }
        }
    }

    /// [`FieldNode::apply`], then [`FieldNode::update`] stamped with the input's stamp: the
    /// outputs of one input. A refused input changes nothing and gives nothing.
    pub fn step(&mut self, input: &FieldInput) -> Result<FieldOutput, NodeError> {
        self.apply(input)?;
        self.update(input.stamp_ns())
    }

    /// Whether an input since the last update changed what the field depends on.
    #[must_use]
    pub fn is_dirty(&self) -> bool {
        self.dirty
    }

    /// Recomputes the field if an input changed; returns what changed since the last output.
    pub fn update(&mut self, now_ns: u64) -> Result<FieldOutput, NodeError> {
        let mut out = FieldOutput::default();
        if !self.dirty {
            return Ok(out);
        }
        self.dirty = false;
        let header = Header::map(now_ns, &self.robot);
        let spec = wire_spec(&self.spec);
        let changed = self.refresh_field();
        if let Some(field) = self.field.as_ref().map(IncrementalField::field) {
            // The heat flux first: it is the one that can be refused (a value not finite), and
            // then neither grid has taken the change.
            let grids = self
                .heat_flux
                .update(
                    &header,
                    spec,
                    GridEncoding::F32Le,
                    &field.heat_flux_w_m2,
                    changed,
                )
                .and_then(|flux| {
                    let occupancy = self.occupancy.update(
                        &header,
                        spec,
                        GridEncoding::OccupancyU8,
                        &field.occupancy,
                        changed,
                    )?;
                    let obstacles =
                        self.obstacles
                            .update_mask(&header, spec, &field.obstacle, changed)?;
                    Ok((flux, occupancy, obstacles))
                });
            match grids {
                Ok((flux, occupancy, obstacles)) => {
                    (out.heat_flux, out.occupancy, out.obstacles) = (flux, occupancy, obstacles);
                }
                Err(e) => {
                    // A grid may hold changes that were not published: the next update builds
                    // them all again in full.
                    self.heat_flux.reset();
                    self.occupancy.reset();
                    self.obstacles.reset();
                    return Err(e.into());
                }
            }
        }
        let fires_msg = self.fires_message(header);
        let key = (fires_msg.fires.clone(), fires_msg.caution);
        if self.last_fires.as_ref() != Some(&key) {
            self.last_fires = Some(key);
            out.fires = Some(fires_msg);
        }
        Ok(out)
    }

    /// The field of the current inputs: the pending scans, the robot and the fires folded
    /// into the incremental field (built in full the first time; new parameters recompute it
    /// in its buffers); returns the cells whose flux or occupancy may have changed.
    fn refresh_field(&mut self) -> Changed {
        let fires = crate::fleet::modelled_fires(
            &self.fire_map.active(),
            &self.fleet,
            crate::fleet::DEFAULT_GATE_M,
        );
        let scans = std::mem::take(&mut self.pending);
        let local = self.params.ground_mode() != GroundMode::Paper;
        let state = if let Some(mut state) = self.field.take() {
            state.set_params(self.params);
            state.set_robot(self.robot_xy_m);
            for scan in &scans {
                match scan.origin {
                    Some(origin) if local => state.insert_scan_from(origin, &scan.points),
                    _ => state.insert_scan(&scan.points),
                };
            }
            state.set_fires(&fires);
            state
        } else {
            let mut heights = if local {
                HeightGrid::with_returns(self.spec)
            } else {
                HeightGrid::new(self.spec)
            };
            let max_obstacle_height_m = self
                .params
                .ground_mode()
                .max_obstacle_height_m()
                .unwrap_or(firefield_core::ground::DEFAULT_MAX_OBSTACLE_HEIGHT_M);
            // One partition for every large scan of the first build.
            let mut inserts = InsertWorkspace::new();
            for scan in &scans {
                match scan.origin {
                    Some(origin) if local => {
                        heights.insert_scan_from(origin, &scan.points, max_obstacle_height_m);
                    }
                    _ => {
                        heights.insert_in(&mut inserts, &scan.points);
                    }
                }
            }
            IncrementalField::new(heights, self.robot_xy_m, &fires, self.params, self.mode)
        };
        self.field.insert(state).take_changed()
    }

    fn fires_message(&self, header: Header) -> Fires {
        Fires {
            stamp_ns: header.stamp_ns,
            frame_id: header.frame_id,
            robot_id: header.robot_id,
            fires: self
                .fire_map
                .fires()
                .iter()
                .map(|t| msg::Fire {
                    id: t.id,
                    x_m: t.fire.x_m,
                    y_m: t.fire.y_m,
                    radius_m: t.fire.radius_m,
                    power_w: t.fire.power_w,
                    source: match t.source {
                        FireSource::Observed => msg::FireSource::Observed,
                        FireSource::Operator => msg::FireSource::Operator,
                    },
                    last_seen_ns: t.last_seen_ns,
                })
                .collect(),
            caution: self.params.caution().value(),
            q_danger_w_m2: self.params.q_danger_w_m2(),
        }
    }
}

/// The thermal camera of a frame, as the edge judges it: the frustum, and occlusion by the
/// obstacles of the last field (a wall between the camera and the fire hides it).
struct EdgeView<'a> {
    view: ThermalView,
    obstacles: Option<(GridSpec, &'a [bool])>,
}

impl Sees for EdgeView<'_> {
    fn sees(&self, point: &Point3<f64>) -> bool {
        if !self.view.sees(point) {
            return false;
        }
        let Some((spec, obstacle)) = self.obstacles else {
            return true;
        };
        let eye: Vector3<f64> = self.view.map_from_thermal.translation.vector;
        let (Some(from), Some(to)) = (spec.cell_of(eye.x, eye.y), spec.cell_of(point.x, point.y))
        else {
            return false;
        };
        los::clear(&spec, obstacle, from, to)
    }
}

#[cfg(test)]
mod tests;
