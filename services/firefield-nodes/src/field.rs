//! The field service's logic (edge): accumulates LiDAR into the height grid, keeps the fire
//! map (observations, clearing when seen cold, operator fires), and recomputes the fire-aware
//! occupancy and heat flux (Algorithm 1) when an input changed. Outputs are produced only when
//! they differ from the last ones.

use firefield_core::field::{Field, FieldParams, HeightGrid, InsertStats, LineOfSight};
use firefield_core::fire::{self, Caution, Fire};
use firefield_core::firemap::{
    FireMap, FireMapChange, FireMapParams, FireSource, Observation, Sees, ThermalView,
};
use firefield_core::grid::GridSpec;
use firefield_core::los;
use firefield_proto::RobotId;
use firefield_proto::msg::{
    self, FieldConfig, Fires, Grid, Header, HotClusters, OperatorFire, OperatorFireAction,
    PointCloud, Pose,
};
use nalgebra::{Point3, Vector3};

use crate::NodeError;
use crate::convert::{camera, isometry, wire_spec};

/// A hot cluster with fewer points is not taken as a fire: stereo outliers and mismatched
/// edges come in groups of a few points, a flame in view gives hundreds.
pub const DEFAULT_MIN_FIRE_POINTS: u32 = 20;

/// What the field node publishes after an update; `None` where nothing changed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FieldOutput {
    pub occupancy: Option<Grid>,
    pub heat_flux: Option<Grid>,
    pub fires: Option<Fires>,
}

/// The field node.
#[derive(Debug)]
pub struct FieldNode {
    robot: RobotId,
    spec: GridSpec,
    params: FieldParams,
    mode: LineOfSight,
    min_fire_points: u32,
    heights: HeightGrid,
    robot_xy: (f64, f64),
    fire_map: FireMap,
    /// The last field computed (for the obstacle grid used in clearing).
    field: Option<Field>,
    dirty: bool,
    last_occupancy: Option<Vec<u8>>,
    last_flux: Option<Vec<u8>>,
    last_fires: Option<(Vec<msg::Fire>, f64)>,
}

impl FieldNode {
    #[must_use]
    pub fn new(robot: RobotId, spec: GridSpec, params: FieldParams) -> Self {
        Self {
            robot,
            spec,
            params,
            // The paper's Bresenham cells, found in time linear in the map.
            mode: LineOfSight::Linear,
            min_fire_points: DEFAULT_MIN_FIRE_POINTS,
            heights: HeightGrid::new(spec),
            robot_xy: (
                spec.origin_x_m() + 0.5 * spec.width() as f64 * spec.resolution_m(),
                spec.origin_y_m() + 0.5 * spec.height() as f64 * spec.resolution_m(),
            ),
            fire_map: FireMap::new(FireMapParams::default()),
            field: None,
            dirty: true,
            last_occupancy: None,
            last_flux: None,
            last_fires: None,
        }
    }

    #[must_use]
    pub fn spec(&self) -> &GridSpec {
        &self.spec
    }

    #[must_use]
    pub fn params(&self) -> FieldParams {
        self.params
    }

    #[must_use]
    pub fn fire_map(&self) -> &FireMap {
        &self.fire_map
    }

    /// Replaces the fire map: the edge's saved state, after a restart.
    pub fn restore_fire_map(&mut self, map: FireMap) {
        self.fire_map = map;
        self.dirty = true;
    }

    /// The last field computed.
    #[must_use]
    pub fn field(&self) -> Option<&Field> {
        self.field.as_ref()
    }

    /// A LiDAR scan in the map frame.
    pub fn on_lidar(&mut self, scan: &PointCloud) -> Result<InsertStats, NodeError> {
        let points: Vec<Point3<f64>> = scan
            .xyz()?
            .iter()
            .map(|p| Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
            .collect();
        let stats = self.heights.insert(&points);
        self.dirty = true;
        Ok(stats)
    }

    /// The robot's pose: the local ground is taken around it.
    pub fn on_pose(&mut self, pose: &Pose) {
        self.robot_xy = (pose.x_m, pose.y_m);
    }

    /// Live parameters from `config/field`.
    pub fn on_config(&mut self, config: &FieldConfig) -> Result<(), NodeError> {
        let params = FieldParams::new(
            Caution::new(config.caution)?,
            config.h_robot_m,
            config.robot_radius_m,
        )?;
        if params != self.params {
            self.params = params;
            self.dirty = true;
        }
        Ok(())
    }

    /// Hot clusters of one frame (map frame): every cluster with enough points is observed as a
    /// fire; tracked fires the camera saw cold, unoccluded, are cleared.
    pub fn on_hot_clusters(
        &mut self,
        now_ns: u64,
        msg: &HotClusters,
    ) -> Result<FireMapChange, NodeError> {
        let observations: Vec<Observation> = msg
            .clusters
            .iter()
            .filter(|c| c.n_points >= self.min_fire_points)
            .filter_map(|c| {
                let extents = [
                    c.max[0] - c.min[0],
                    c.max[1] - c.min[1],
                    c.max[2] - c.min[2],
                ];
                let radius = fire::radius_from_extents_m(extents)
                    .max(firefield_core::detect::MIN_FIRE_RADIUS_M);
                let fire = Fire::from_radius(
                    0.5 * (c.min[0] + c.max[0]),
                    0.5 * (c.min[1] + c.max[1]),
                    radius,
                )
                .ok()?;
                Some(Observation {
                    fire,
                    z_m: c.centroid[2],
                })
            })
            .collect();
        let view = match &msg.view {
            Some(v) => Some(EdgeView {
                view: ThermalView::frustum(
                    isometry(&v.map_from_thermal),
                    camera(&v.intrinsics, v.width, v.height)?,
                    v.max_range_m,
                ),
                obstacles: self.field.as_ref().map(|f| (f.spec, f.obstacle.as_slice())),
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

    /// Recomputes the field if an input changed; returns what changed since the last output.
    pub fn update(&mut self, now_ns: u64) -> Result<FieldOutput, NodeError> {
        let mut out = FieldOutput::default();
        if !self.dirty {
            return Ok(out);
        }
        self.dirty = false;
        let fires = self.fire_map.active();
        let field = Field::compute(&self.heights, self.robot_xy, &fires, self.params, self.mode);
        let header = Header::map(now_ns, &self.robot);
        let spec = wire_spec(&self.spec);
        let occupancy = Grid::occupancy_from_f32(header.clone(), spec, &field.occupancy)?;
        if self.last_occupancy.as_ref() != Some(&occupancy.data) {
            self.last_occupancy = Some(occupancy.data.clone());
            out.occupancy = Some(occupancy);
        }
        let flux = Grid::heat_flux_from_f32(header.clone(), spec, &field.heat_flux_w_m2)?;
        if self.last_flux.as_ref() != Some(&flux.data) {
            self.last_flux = Some(flux.data.clone());
            out.heat_flux = Some(flux);
        }
        let fires_msg = self.fires_message(header);
        let key = (fires_msg.fires.clone(), fires_msg.caution);
        if self.last_fires.as_ref() != Some(&key) {
            self.last_fires = Some(key);
            out.fires = Some(fires_msg);
        }
        self.field = Some(field);
        Ok(out)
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
