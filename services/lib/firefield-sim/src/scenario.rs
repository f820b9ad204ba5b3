//! Scenarios: what the simulated world holds and what the mission is, read from a TOML file
//! (`deploy/scenarios/NAME.toml`, each documented inline) or taken from the built-ins, which
//! are those same files compiled in.
//!
//! Parse, don't validate: [`Scenario::from_toml`] refuses unknown keys (a typo is an error, not
//! a silently ignored setting) and runs [`Scenario::validate`], so a `Scenario` obtained from it
//! describes a world the simulator can run.

use firefield_core::field::FieldParams;
use firefield_core::fire::Caution;
use firefield_core::grid::GridSpec;
use firefield_proto::RobotId;
use firefield_proto::msg::{FieldConfig, Goal, Header};
use nalgebra::Point2;
use serde::{Deserialize, Serialize};

/// Why a scenario was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// The text is not TOML of the scenario's shape (the message names the line and the key).
    #[error("scenario is not valid TOML of the expected shape: {0}")]
    Parse(String),
    /// A value is out of its range.
    #[error("scenario {field}: {reason}")]
    Invalid { field: String, reason: String },
    /// A position the robot must stand on lies outside the map.
    #[error(
        "scenario {what} ({x_m}, {y_m}) lies outside the map (x in [{min_x_m}, {max_x_m}), y in [{min_y_m}, {max_y_m}))"
    )]
    OutsideMap {
        what: &'static str,
        x_m: f64,
        y_m: f64,
        min_x_m: f64,
        max_x_m: f64,
        min_y_m: f64,
        max_y_m: f64,
    },
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        field: field.into(),
        reason: reason.into(),
    }
}

fn finite(field: &str, value: f64) -> Result<f64, ScenarioError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(invalid(field, format!("{value} is not a finite number")))
    }
}

fn positive(field: &str, value: f64) -> Result<f64, ScenarioError> {
    if finite(field, value)? > 0.0 {
        Ok(value)
    } else {
        Err(invalid(field, format!("{value} must be > 0")))
    }
}

fn non_negative(field: &str, value: f64) -> Result<f64, ScenarioError> {
    if finite(field, value)? >= 0.0 {
        Ok(value)
    } else {
        Err(invalid(field, format!("{value} must be ≥ 0")))
    }
}

fn finite_xy(field: &str, xy: [f64; 2]) -> Result<(), ScenarioError> {
    finite(&format!("{field}[0]"), xy[0])?;
    finite(&format!("{field}[1]"), xy[1])?;
    Ok(())
}

/// The parameters of the field and planner for this mission (sent as `config/field`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FieldSettings {
    /// Caution `φ` (≥ 0): `q_danger = 2500 W/m² / max(0.1, φ)`. Default 1.
    pub caution: f64,
    /// Weight `β` of the occupancy in the planning cost `C = 1 + β·O` (≥ 0). Default 10.
    pub beta: f64,
    /// Anything taller than this above the local ground is an obstacle, m. Default 0.5.
    pub h_robot_m: f64,
    /// Obstacles are inflated by this radius, m (0 reproduces the paper). Default 0.
    pub robot_radius_m: f64,
}

impl Default for FieldSettings {
    fn default() -> Self {
        Self {
            caution: 1.0,
            beta: 10.0,
            h_robot_m: 0.5,
            robot_radius_m: 0.0,
        }
    }
}

impl FieldSettings {
    /// The core's field parameters (caution, robot height, radius).
    pub fn params(&self) -> Result<FieldParams, ScenarioError> {
        let caution =
            Caution::new(self.caution).map_err(|e| invalid("field.caution", e.to_string()))?;
        FieldParams::new(caution, self.h_robot_m, self.robot_radius_m)
            .map_err(|e| invalid("field", e.to_string()))
    }
}

/// The map the field service builds (docs/method.md, "Grid conventions").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapSettings {
    /// Side of the square map, m. Default 20 (the paper's).
    pub size_m: f64,
    /// Cell size, m. Default 0.1 (the paper's).
    pub resolution_m: f64,
    /// Map coordinates of the outer corner of cell (0, 0); `None` centres the map on (0, 0).
    pub origin: Option<[f64; 2]>,
}

impl Default for MapSettings {
    fn default() -> Self {
        Self {
            size_m: 20.0,
            resolution_m: 0.1,
            origin: None,
        }
    }
}

impl MapSettings {
    /// The grid geometry, as the core builds it ([`GridSpec::square`]).
    pub fn spec(&self) -> Result<GridSpec, ScenarioError> {
        GridSpec::square(
            self.size_m,
            self.resolution_m,
            self.origin.map(Point2::from),
        )
        .map_err(|e| invalid("map", e.to_string()))
    }
}

/// A propane fire-training device: a burner tray (0.5 m × 0.4 m × 0.1 m, axis-aligned, centred
/// on `(x_m, y_m)`; low enough for Spot to walk over) and, while lit, flames above it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Device {
    /// Centre of the tray, map frame, m.
    pub x_m: f64,
    /// Centre of the tray, map frame, m.
    pub y_m: f64,
    /// Mission time (s since the simulation's start) at which the fire is lit; absent = never.
    #[serde(default)]
    pub lit_from_s: Option<f64>,
    /// Mission time at which the fire goes out; absent = it burns to the end.
    #[serde(default)]
    pub lit_until_s: Option<f64>,
    /// The true radiative heat flux at 0.45 m from the centre while lit, W/m² (default 6400:
    /// the paper's calorimetry). The simulator's truth falls off with the inverse square.
    #[serde(default = "default_flux")]
    pub flux_w_m2_at_0_45_m: f64,
    /// A burning object instead of the burner tray: `[length_x, width_y, height]` of an
    /// axis-aligned box centred on the device, m. Its surfaces burn while the device is lit
    /// (they read as hot as flames), its flames rise 0.45 m above its top, and it is an
    /// obstacle to the robot; the truth's flux is still the device's, from its centre.
    #[serde(default)]
    pub object_m: Option<[f64; 3]>,
}

fn default_flux() -> f64 {
    6400.0
}

impl Device {
    /// Whether the device burns at mission time `t_s`: `lit_from_s ≤ t_s < lit_until_s`.
    #[must_use]
    pub fn is_lit(&self, t_s: f64) -> bool {
        match self.lit_from_s {
            None => false,
            Some(from) => t_s >= from && self.lit_until_s.is_none_or(|until| t_s < until),
        }
    }
}

/// A wall: a box standing on the ground along the segment `from → to` (its centre line), as
/// thick as `thickness_m` and as tall as `height_m`. Walls block LiDAR, depth, the thermal
/// camera and (when taller than 0.3 m) the fire's radiation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wall {
    /// One end of the centre line, map frame, m.
    pub from: [f64; 2],
    /// The other end, m.
    pub to: [f64; 2],
    /// Height above the ground, m.
    pub height_m: f64,
    /// Thickness, m (default 0.1).
    #[serde(default = "default_thickness")]
    pub thickness_m: f64,
}

fn default_thickness() -> f64 {
    0.1
}

fn default_robot_id() -> String {
    "spot1".to_owned()
}

fn default_speed() -> f64 {
    1.0
}

fn default_max_time() -> f64 {
    90.0
}

/// A simulated mission: the world (devices, walls), the robot's start, the goal and the
/// settings the field and planner should use.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name (the file name without `.toml` for the built-ins); also the goal id.
    pub name: String,
    /// What the scenario shows.
    #[serde(default)]
    pub description: String,
    /// The robot's id in every key and message (default `spot1`).
    #[serde(default = "default_robot_id")]
    pub robot_id: String,
    /// Start position `[x_m, y_m]`, map frame.
    pub start: [f64; 2],
    /// Start heading, rad, counter-clockwise from +x (default 0: facing +x).
    #[serde(default)]
    pub start_yaw_rad: f64,
    /// The goal an operator sends, `[x_m, y_m]`; absent = no goal (the robot stands).
    #[serde(default)]
    pub goal: Option<[f64; 2]>,
    /// Walking speed, m/s (default 1.0, about Spot's).
    #[serde(default = "default_speed")]
    pub speed_m_s: f64,
    /// The robot stands at its start until this mission time, s (default 0): the operator
    /// releases it (the paper's wall experiment plans, lights the fire, then walks).
    #[serde(default)]
    pub walk_from_s: f64,
    /// The mission is over after this long, s (default 90).
    #[serde(default = "default_max_time")]
    pub max_time_s: f64,
    /// Field and planner settings.
    #[serde(default)]
    pub field: FieldSettings,
    /// The map geometry.
    #[serde(default)]
    pub map: MapSettings,
    /// Fire-training devices.
    #[serde(default)]
    pub devices: Vec<Device>,
    /// Walls.
    #[serde(default)]
    pub walls: Vec<Wall>,
    /// Seed of the sensor noise (default 0). Same seed and times: the same messages.
    #[serde(default)]
    pub seed: u64,
    /// Whether the robot carries a thermal camera (default true). Without one it sees no fire
    /// itself: only the fleet's fire map protects it.
    #[serde(default = "default_true")]
    pub thermal_camera: bool,
    /// A fleet: the robots of the mission, in one shared world and map frame (empty: the one
    /// robot above). Each robot's own fields replace the top level's for it.
    #[serde(default)]
    pub robots: Vec<FleetRobot>,
}

fn default_true() -> bool {
    true
}

/// One robot of a fleet scenario ([`Scenario::robots`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetRobot {
    /// Its id in every key and message.
    pub robot_id: String,
    /// Start position `[x_m, y_m]`, map frame.
    pub start: [f64; 2],
    /// Start heading, rad (default 0).
    #[serde(default)]
    pub start_yaw_rad: f64,
    /// Its goal, if it has one.
    #[serde(default)]
    pub goal: Option<[f64; 2]>,
    /// When it is released, s (default: the scenario's `walk_from_s`).
    #[serde(default)]
    pub walk_from_s: Option<f64>,
    /// Whether it carries a thermal camera (default true).
    #[serde(default = "default_true")]
    pub thermal_camera: bool,
}

/// The built-in scenarios: name and TOML text.
const BUILTINS: [(&str, &str); 8] = [
    (
        "fire-off",
        include_str!("../../../../deploy/scenarios/fire-off.toml"),
    ),
    (
        "wide-margin",
        include_str!("../../../../deploy/scenarios/wide-margin.toml"),
    ),
    (
        "narrow-margin",
        include_str!("../../../../deploy/scenarios/narrow-margin.toml"),
    ),
    (
        "wall",
        include_str!("../../../../deploy/scenarios/wall.toml"),
    ),
    (
        "wall-approach",
        include_str!("../../../../deploy/scenarios/wall-approach.toml"),
    ),
    (
        "two-fires",
        include_str!("../../../../deploy/scenarios/two-fires.toml"),
    ),
    (
        "burning-box",
        include_str!("../../../../deploy/scenarios/burning-box.toml"),
    ),
    (
        "fleet",
        include_str!("../../../../deploy/scenarios/fleet.toml"),
    ),
];

const BUILTIN_NAMES: [&str; 8] = [
    BUILTINS[0].0,
    BUILTINS[1].0,
    BUILTINS[2].0,
    BUILTINS[3].0,
    BUILTINS[4].0,
    BUILTINS[5].0,
    BUILTINS[6].0,
    BUILTINS[7].0,
];

impl Scenario {
    /// Parses and validates a scenario file.
    pub fn from_toml(text: &str) -> Result<Self, ScenarioError> {
        let scenario: Self = toml::from_str(text)
            .map_err(|e| ScenarioError::Parse(e.to_string().trim().to_owned()))?;
        scenario.validate()?;
        Ok(scenario)
    }

    /// The built-in scenario `name` (one of [`Scenario::builtin_names`]).
    #[must_use]
    pub fn builtin(name: &str) -> Option<Self> {
        let (_, text) = BUILTINS.iter().find(|(n, _)| *n == name)?;
        // The built-in files are parsed and validated by this crate's tests; a failure here is
        // a defect of the shipped file and is reported as "no such scenario".
        Self::from_toml(text).ok()
    }

    /// Names of the built-in scenarios, in the paper's order, then the product's.
    #[must_use]
    pub fn builtin_names() -> &'static [&'static str] {
        &BUILTIN_NAMES
    }

    /// The TOML text of a built-in scenario (to show a user how to write their own).
    #[must_use]
    pub fn builtin_toml(name: &str) -> Option<&'static str> {
        BUILTINS.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
    }

    /// Whether the scenario is a fleet's ([`Scenario::robots`] not empty).
    #[must_use]
    pub fn is_fleet(&self) -> bool {
        !self.robots.is_empty()
    }

    /// The mission of each robot: the scenario itself for one robot; for a fleet, one scenario
    /// per robot of [`Scenario::robots`], in their order, with the same world, map and settings
    /// and that robot's id, start, goal, release time and camera (and no `robots`).
    #[must_use]
    pub fn per_robot(&self) -> Vec<Self> {
        if self.robots.is_empty() {
            return vec![self.clone()];
        }
        self.robots
            .iter()
            .map(|r| Self {
                robot_id: r.robot_id.clone(),
                start: r.start,
                start_yaw_rad: r.start_yaw_rad,
                goal: r.goal,
                walk_from_s: r.walk_from_s.unwrap_or(self.walk_from_s),
                thermal_camera: r.thermal_camera,
                robots: Vec::new(),
                ..self.clone()
            })
            .collect()
    }

    /// The mission of robot `id`: for a fleet, that robot's of [`Scenario::per_robot`] (an
    /// error if the fleet has no such robot); for one robot, the scenario with that id.
    pub fn for_robot(&self, id: &str) -> Result<Self, ScenarioError> {
        if self.robots.is_empty() {
            let robot = Self {
                robot_id: id.to_owned(),
                ..self.clone()
            };
            robot.robot()?;
            return Ok(robot);
        }
        self.per_robot()
            .into_iter()
            .find(|r| r.robot_id == id)
            .ok_or_else(|| {
                let ids: Vec<&str> = self.robots.iter().map(|r| r.robot_id.as_str()).collect();
                invalid(
                    "robot_id",
                    format!("{id:?} is not a robot of the fleet ({})", ids.join(", ")),
                )
            })
    }

    /// Checks every number: finite, speeds and sizes positive, schedules ordered, robot id
    /// valid, start and goal inside the map; for a fleet, each robot's too, and their ids
    /// distinct.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        if !self.robots.is_empty() {
            let mut ids: Vec<&str> = self.robots.iter().map(|r| r.robot_id.as_str()).collect();
            ids.sort_unstable();
            if let Some(twice) = ids.windows(2).find(|w| w[0] == w[1]).map(|w| w[0]) {
                return Err(invalid(
                    "robots",
                    format!("robot {twice:?} is listed twice"),
                ));
            }
            for (i, robot) in self.per_robot().iter().enumerate() {
                robot
                    .validate()
                    .map_err(|e| invalid(format!("robots[{i}]"), e.to_string()))?;
            }
        }
        if self.name.trim().is_empty() {
            return Err(invalid("name", "must not be empty"));
        }
        RobotId::check(&self.robot_id).map_err(|e| invalid("robot_id", e.to_string()))?;
        finite_xy("start", self.start)?;
        finite("start_yaw_rad", self.start_yaw_rad)?;
        if let Some(goal) = self.goal {
            finite_xy("goal", goal)?;
        }
        positive("speed_m_s", self.speed_m_s)?;
        if !(self.walk_from_s.is_finite() && self.walk_from_s >= 0.0) {
            return Err(invalid(
                "walk_from_s",
                format!(
                    "must be a non-negative number of seconds, got {}",
                    self.walk_from_s
                ),
            ));
        }
        positive("max_time_s", self.max_time_s)?;
        non_negative("field.caution", self.field.caution)?;
        non_negative("field.beta", self.field.beta)?;
        non_negative("field.h_robot_m", self.field.h_robot_m)?;
        non_negative("field.robot_radius_m", self.field.robot_radius_m)?;
        self.field.params()?;
        positive("map.size_m", self.map.size_m)?;
        positive("map.resolution_m", self.map.resolution_m)?;
        if let Some(origin) = self.map.origin {
            finite_xy("map.origin", origin)?;
        }
        let spec = self.map.spec()?;
        for (i, d) in self.devices.iter().enumerate() {
            let at = |f: &str| format!("devices[{i}].{f}");
            finite(&at("x_m"), d.x_m)?;
            finite(&at("y_m"), d.y_m)?;
            if let Some(from) = d.lit_from_s {
                non_negative(&at("lit_from_s"), from)?;
            }
            if let Some(until) = d.lit_until_s {
                non_negative(&at("lit_until_s"), until)?;
                if d.lit_from_s.is_some_and(|from| until <= from) {
                    return Err(invalid(at("lit_until_s"), "must be later than lit_from_s"));
                }
            }
            positive(&at("flux_w_m2_at_0_45_m"), d.flux_w_m2_at_0_45_m)?;
            if let Some([l, w, h]) = d.object_m {
                positive(&at("object_m[0]"), l)?;
                positive(&at("object_m[1]"), w)?;
                positive(&at("object_m[2]"), h)?;
            }
        }
        for (i, w) in self.walls.iter().enumerate() {
            let at = |f: &str| format!("walls[{i}].{f}");
            finite_xy(&at("from"), w.from)?;
            finite_xy(&at("to"), w.to)?;
            positive(&at("height_m"), w.height_m)?;
            positive(&at("thickness_m"), w.thickness_m)?;
            if (w.to[0] - w.from[0]).hypot(w.to[1] - w.from[1]) < 1e-6 {
                return Err(invalid(
                    at("to"),
                    "must differ from `from` (a wall has a length)",
                ));
            }
        }
        inside(&spec, "start", self.start)?;
        if let Some(goal) = self.goal {
            inside(&spec, "goal", goal)?;
        }
        Ok(())
    }

    /// The validated robot id.
    pub fn robot(&self) -> Result<RobotId, ScenarioError> {
        RobotId::new(&self.robot_id).map_err(|e| invalid("robot_id", e.to_string()))
    }

    /// The `config/field` message of this mission.
    pub fn field_config(&self, stamp_ns: u64) -> Result<FieldConfig, ScenarioError> {
        let header = Header::map(stamp_ns, &self.robot()?);
        Ok(FieldConfig {
            stamp_ns: header.stamp_ns,
            frame_id: header.frame_id,
            robot_id: header.robot_id,
            caution: self.field.caution,
            beta: self.field.beta,
            h_robot_m: self.field.h_robot_m,
            robot_radius_m: self.field.robot_radius_m,
        })
    }

    /// The `plan/goal` message of this mission (goal id = scenario name), if it has a goal.
    pub fn goal_message(&self, stamp_ns: u64) -> Result<Option<Goal>, ScenarioError> {
        let Some([x_m, y_m]) = self.goal else {
            return Ok(None);
        };
        let header = Header::map(stamp_ns, &self.robot()?);
        Ok(Some(Goal {
            stamp_ns: header.stamp_ns,
            frame_id: header.frame_id,
            robot_id: header.robot_id,
            goal_id: self.name.clone(),
            x_m,
            y_m,
        }))
    }
}

fn inside(spec: &GridSpec, what: &'static str, [x_m, y_m]: [f64; 2]) -> Result<(), ScenarioError> {
    if spec.cell_of(x_m, y_m).is_some() {
        return Ok(());
    }
    let res = spec.resolution_m();
    Err(ScenarioError::OutsideMap {
        what,
        x_m,
        y_m,
        min_x_m: spec.origin_x_m(),
        max_x_m: spec.origin_x_m() + spec.width() as f64 * res,
        min_y_m: spec.origin_y_m(),
        max_y_m: spec.origin_y_m() + spec.height() as f64 * res,
    })
}
