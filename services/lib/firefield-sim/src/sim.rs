//! [`Sim`]: the simulated Spot as a pure state machine. Commands ([`Sim::follow`],
//! [`Sim::hold`]) change what it does, [`Sim::step`] advances it to a given time, and the
//! sensor methods render what it perceives at a given time. Nothing reads a clock or the OS's
//! randomness: the same scenario, start time and calls give the same messages, byte for byte.

use firefield_proto::RobotId;
use firefield_proto::bulk;
use firefield_proto::msg::{
    DepthImage, Header, Path, PointCloud, Pose, ThermalEncoding, ThermalImage, Transform,
};
use nalgebra::Point2;

use crate::frames;
use crate::motion::{self, ARRIVAL_TOLERANCE_M, LOOKAHEAD_M, MAX_YAW_RATE_RAD_S, Polyline};
use crate::noise::{FrameNoise, Stream};
use crate::scenario::{Scenario, ScenarioError};
use crate::scene::Scene;
use crate::sensors::{self, Rig};

/// Distance from a device's centre at which its calibrated flux is given, m.
pub const FLUX_REFERENCE_DISTANCE_M: f64 = 0.45;
/// The truth's inverse-square law is clamped at this distance from the centre, m.
pub const FLUX_MIN_DISTANCE_M: f64 = 0.2;

/// The simulated robot and its world.
#[derive(Debug, Clone)]
pub struct Sim {
    scenario: Scenario,
    robot: RobotId,
    scene: Scene,
    rig: Rig,
    start_ns: u64,
    last_step_ns: u64,
    x_m: f64,
    y_m: f64,
    yaw_rad: f64,
    path: Option<Polyline>,
    progress_m: f64,
    distance_walked_m: f64,
    blocked: bool,
}

impl Sim {
    /// A simulation of `scenario` whose mission clock starts at `start_ns` (ns since the Unix
    /// epoch, from the caller's clock): the device schedules (`lit_from_s`, ...) and
    /// `max_time_s` count from it, and the first [`Sim::step`] moves the robot for the time
    /// elapsed since it. The robot stands at the scenario's start.
    pub fn new(scenario: &Scenario, start_ns: u64) -> Result<Self, ScenarioError> {
        scenario.validate()?;
        Ok(Self {
            robot: scenario.robot()?,
            scene: Scene::new(scenario),
            rig: Rig::new(),
            start_ns,
            last_step_ns: start_ns,
            x_m: scenario.start[0],
            y_m: scenario.start[1],
            yaw_rad: motion::wrap_angle(scenario.start_yaw_rad),
            path: None,
            progress_m: 0.0,
            distance_walked_m: 0.0,
            blocked: false,
            scenario: scenario.clone(),
        })
    }

    /// The scenario being simulated.
    #[must_use]
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The robot's id.
    #[must_use]
    pub fn robot_id(&self) -> &RobotId {
        &self.robot
    }

    /// Start of the mission clock, ns.
    #[must_use]
    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }

    /// Mission time at `now_ns`, s (0 before the start).
    #[must_use]
    pub fn elapsed_s(&self, now_ns: u64) -> f64 {
        now_ns.saturating_sub(self.start_ns) as f64 * 1e-9
    }

    /// Whether the scenario's `max_time_s` has run out at `now_ns`.
    #[must_use]
    pub fn is_over(&self, now_ns: u64) -> bool {
        self.elapsed_s(now_ns) >= self.scenario.max_time_s
    }

    /// Follows `path` (its `poses`, map frame), replacing any current path; the robot joins it at
    /// the point nearest to where it stands. A path without a finite pose makes it hold.
    pub fn follow(&mut self, path: &Path) {
        self.blocked = false;
        self.path = Polyline::new(&path.poses);
        self.progress_m = self
            .path
            .as_ref()
            .map_or(0.0, |p| p.project([self.x_m, self.y_m], 0.0, p.length_m()));
    }

    /// Stops where it is (an operator stop, or the link to the planner lost).
    pub fn hold(&mut self) {
        self.path = None;
        self.progress_m = 0.0;
    }

    /// Advances the robot to `now_ns`: it walks along its path at `speed_m_s` for the time since
    /// the previous step (or the start), and stops when within 0.15 m of the path's last pose. A
    /// `now_ns` not later than the previous step's does nothing (time never runs backwards). The
    /// robot does not walk into walls: a step that would enter one stops it
    /// ([`Sim::is_blocked`]).
    pub fn step(&mut self, now_ns: u64) {
        if now_ns <= self.last_step_ns {
            return;
        }
        let mut remaining_s = (now_ns - self.last_step_ns) as f64 * 1e-9;
        // Standing at the start until released: that time is not walked.
        let held_s = (self.scenario.walk_from_s - self.elapsed_s(self.last_step_ns)).max(0.0);
        remaining_s = (remaining_s - held_s).max(0.0);
        self.last_step_ns = now_ns;
        while remaining_s > 0.0 && self.path.is_some() {
            let h = remaining_s.min(motion::SUBSTEP_S);
            remaining_s -= h;
            self.advance(h);
        }
    }

    /// One integration step of `h` seconds.
    fn advance(&mut self, h: f64) {
        let Some(path) = &self.path else {
            return;
        };
        let ds = self.scenario.speed_m_s * h;
        let length = path.length_m();
        let here = [self.x_m, self.y_m];
        let progress = path.project(
            here,
            self.progress_m,
            self.progress_m + LOOKAHEAD_M + ds + 0.5,
        );
        let carrot_s = (progress + LOOKAHEAD_M).min(length);
        let at_end = carrot_s >= length - 1e-9;
        let end = path.last();
        let carrot = path.at(carrot_s);
        self.progress_m = progress;
        if at_end && (end[0] - here[0]).hypot(end[1] - here[1]) <= ARRIVAL_TOLERANCE_M {
            self.hold();
            return;
        }
        let (dx, dy) = (carrot[0] - here[0], carrot[1] - here[1]);
        let dist = dx.hypot(dy);
        if dist <= 1e-9 {
            // On the carrot but not at the end (cannot happen with a positive look-ahead).
            self.hold();
            return;
        }
        let stride = ds.min(dist);
        let (nx, ny) = (here[0] + dx / dist * stride, here[1] + dy / dist * stride);
        if self.scene.in_wall(nx, ny) {
            self.blocked = true;
            self.hold();
            return;
        }
        self.x_m = nx;
        self.y_m = ny;
        self.distance_walked_m += stride;
        let turn = motion::wrap_angle(dy.atan2(dx) - self.yaw_rad);
        let max_turn = MAX_YAW_RATE_RAD_S * h;
        self.yaw_rad = motion::wrap_angle(self.yaw_rad + turn.clamp(-max_turn, max_turn));
        if at_end && (end[0] - nx).hypot(end[1] - ny) <= ARRIVAL_TOLERANCE_M {
            self.hold();
        }
    }

    /// Whether the robot is walking a path.
    #[must_use]
    pub fn is_following(&self) -> bool {
        self.path.is_some()
    }

    /// Whether the last path was abandoned because it led into a wall.
    #[must_use]
    pub fn is_blocked(&self) -> bool {
        self.blocked
    }

    /// Position, map frame, m.
    #[must_use]
    pub fn xy(&self) -> Point2<f64> {
        Point2::new(self.x_m, self.y_m)
    }

    /// Heading, rad, in `(−π, π]`.
    #[must_use]
    pub fn yaw_rad(&self) -> f64 {
        self.yaw_rad
    }

    /// Distance walked since the start, m.
    #[must_use]
    pub fn distance_walked_m(&self) -> f64 {
        self.distance_walked_m
    }

    fn header(&self, now_ns: u64, frame_id: &str) -> Header {
        Header::new(now_ns, frame_id, &self.robot)
    }

    /// The robot body's pose in the map (the state of the last [`Sim::step`]), as the sensor
    /// messages carry it.
    #[must_use]
    pub fn map_from_robot(&self) -> Transform {
        Transform::from_translation_yaw([self.x_m, self.y_m, 0.0], self.yaw_rad)
    }

    fn lit(&self, now_ns: u64) -> Vec<bool> {
        self.scene.lit(self.elapsed_s(now_ns))
    }

    /// `state/pose` at `now_ns` (the state of the last [`Sim::step`]).
    #[must_use]
    pub fn pose(&self, now_ns: u64) -> Pose {
        Pose::new(
            self.header(now_ns, firefield_proto::msg::MAP_FRAME),
            self.x_m,
            self.y_m,
            0.0,
            self.yaw_rad,
        )
    }

    /// `sensors/thermal` at `now_ns`: 160 × 120 `counts_u16` decikelvin, saturating at
    /// 465.65 K, with intrinsics, `robot_from_thermal` and `map_from_robot`.
    #[must_use]
    pub fn thermal(&self, now_ns: u64) -> ThermalImage {
        let header = self.header(now_ns, sensors::THERMAL_FRAME);
        let map_from_robot = self.map_from_robot();
        let noise = FrameNoise::new(self.scenario.seed, Stream::Thermal, now_ns);
        let kelvin = self.rig.thermal_k(
            &self.scene,
            &frames::isometry(&map_from_robot),
            &self.lit(now_ns),
            noise,
        );
        ThermalImage {
            stamp_ns: header.stamp_ns,
            frame_id: header.frame_id,
            robot_id: header.robot_id,
            width: sensors::THERMAL_WIDTH,
            height: sensors::THERMAL_HEIGHT,
            encoding: ThermalEncoding::CountsU16,
            scale_k_per_count: sensors::THERMAL_SCALE_K_PER_COUNT,
            data: sensors::thermal_counts(&kelvin),
            intrinsics: sensors::thermal_intrinsics(),
            robot_from_thermal: frames::transform(&sensors::robot_from_thermal()),
            map_from_robot,
        }
    }

    /// `sensors/depth` at `now_ns`: 212 × 120 rectified millimetres (0 = no depth), with
    /// intrinsics, `thermal_from_depth`, `robot_from_depth` and `map_from_robot`.
    #[must_use]
    pub fn depth(&self, now_ns: u64) -> DepthImage {
        let header = self.header(now_ns, sensors::DEPTH_FRAME);
        let map_from_robot = self.map_from_robot();
        let noise = FrameNoise::new(self.scenario.seed, Stream::Depth, now_ns);
        let mm = self.rig.depth_mm(
            &self.scene,
            &frames::isometry(&map_from_robot),
            &self.lit(now_ns),
            noise,
        );
        DepthImage {
            stamp_ns: header.stamp_ns,
            frame_id: header.frame_id,
            robot_id: header.robot_id,
            width: sensors::DEPTH_WIDTH,
            height: sensors::DEPTH_HEIGHT,
            depth_scale_m: sensors::DEPTH_SCALE_M,
            data: bulk::u16_to_le_bytes(&mm),
            intrinsics: sensors::depth_intrinsics(),
            thermal_from_depth: frames::transform(&sensors::thermal_from_depth()),
            robot_from_depth: frames::transform(&sensors::robot_from_depth()),
            map_from_robot,
        }
    }

    /// `sensors/lidar` at `now_ns`: one revolution (16 channels × 1800 azimuths, at most
    /// 28 800 points) in the map frame, `frame_id = "map"`, with the LiDAR's origin in the map
    /// (`sensor_origin_m`). Flames are transparent to it.
    #[must_use]
    pub fn lidar(&self, now_ns: u64) -> PointCloud {
        let header = self.header(now_ns, firefield_proto::msg::MAP_FRAME);
        let noise = FrameNoise::new(self.scenario.seed, Stream::Lidar, now_ns);
        let map_from_robot = frames::isometry(&self.map_from_robot());
        let points = self.rig.lidar_points(&self.scene, &map_from_robot, noise);
        let origin = self.rig.lidar_origin(&map_from_robot);
        match PointCloud::from_xyz(header.clone(), &points)
            .and_then(|c| c.with_sensor_origin([origin.x, origin.y, origin.z]))
        {
            Ok(cloud) => cloud,
            // Unreachable (the points are finite and fewer than u32::MAX); an empty scan is
            // the honest answer should it ever happen.
            Err(_) => PointCloud {
                stamp_ns: header.stamp_ns,
                frame_id: header.frame_id,
                robot_id: header.robot_id,
                n_points: 0,
                has_temperature: false,
                data: Vec::new(),
                sensor_origin_m: None,
            },
        }
    }

    /// The simulator's truth: the radiative heat flux at a map point, W/m². Each lit device
    /// gives `flux_at_0.45 · (0.45 / r)²` (`r` the 2D distance to its centre, clamped at 0.2 m),
    /// or nothing where a wall taller than 0.3 m lies across the straight line from its centre;
    /// the devices add up.
    #[must_use]
    pub fn true_heat_flux_w_m2(&self, x_m: f64, y_m: f64, now_ns: u64) -> f64 {
        let t_s = self.elapsed_s(now_ns);
        self.scene
            .devices
            .iter()
            .filter(|d| d.device.is_lit(t_s))
            .filter(|d| {
                let device = Point2::new(d.device.x_m, d.device.y_m);
                !self.scene.heat_blocked(device, Point2::new(x_m, y_m))
            })
            .map(|d| {
                let r = (x_m - d.device.x_m)
                    .hypot(y_m - d.device.y_m)
                    .max(FLUX_MIN_DISTANCE_M);
                d.device.flux_w_m2_at_0_45_m * (FLUX_REFERENCE_DISTANCE_M / r).powi(2)
            })
            .sum()
    }

    /// Centres of the devices burning at `now_ns`.
    #[must_use]
    pub fn lit_devices(&self, now_ns: u64) -> Vec<Point2<f64>> {
        let t_s = self.elapsed_s(now_ns);
        self.scene
            .devices
            .iter()
            .filter(|d| d.device.is_lit(t_s))
            .map(|d| Point2::new(d.device.x_m, d.device.y_m))
            .collect()
    }
}
