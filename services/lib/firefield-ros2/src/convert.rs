//! firefield's messages as ROS 2 messages and back (docs/ros2.md, "Topics"): the maps as
//! `nav_msgs/OccupancyGrid`, the fire map as `visualization_msgs/MarkerArray`, the plan as
//! `nav_msgs/Path`, and RViz2's `/goal_pose` as a goal.

use firefield_proto::msg::{self as ff, GridEncoding, OCCUPANCY_LETHAL, OCCUPANCY_UNKNOWN};
use nalgebra::Point2;

use crate::msg::builtin_interfaces::{Duration, Time};
use crate::msg::geometry_msgs::{Point, Pose, PoseStamped, Quaternion, Vector3};
use crate::msg::nav_msgs::{MapMetaData, OccupancyGrid, Path};
use crate::msg::std_msgs::{ColorRGBA, Header};
use crate::msg::visualization_msgs::{Marker, MarkerArray};

/// Why a message could not be converted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConvertError {
    #[error("stamp {0} ns does not fit a ROS 2 time (int32 seconds since 1970)")]
    Stamp(u64),
    #[error("the stamp is before 1970 ({sec} s)")]
    NegativeStamp { sec: i32 },
    #[error("grid encoding {0} where {1} was expected")]
    Encoding(GridEncoding, GridEncoding),
    #[error("grid of {width} x {height} cells has {cells} values")]
    Cells {
        width: u32,
        height: u32,
        cells: usize,
    },
    #[error("{0}")]
    Invalid(String),
}

/// A ROS header at `stamp_ns` in `frame_id`.
pub fn header(stamp_ns: u64, frame_id: &str) -> Result<Header, ConvertError> {
    Ok(Header {
        stamp: Time::from_ns(stamp_ns).ok_or(ConvertError::Stamp(stamp_ns))?,
        frame_id: frame_id.to_owned(),
    })
}

/// A ROS time in nanoseconds since the epoch.
pub fn stamp_ns(t: Time) -> Result<u64, ConvertError> {
    t.to_ns().ok_or(ConvertError::NegativeStamp { sec: t.sec })
}

const IDENTITY: Quaternion = Quaternion {
    x: 0.0,
    y: 0.0,
    z: 0.0,
    w: 1.0,
};

fn point(x: f64, y: f64, z: f64) -> Point {
    Point { x, y, z }
}

fn map_info(grid: &ff::Grid, load_time: Time) -> MapMetaData {
    MapMetaData {
        map_load_time: load_time,
        resolution: grid.resolution_m as f32,
        width: grid.width,
        height: grid.height,
        origin: Pose {
            position: point(grid.origin_x_m, grid.origin_y_m, 0.0),
            orientation: IDENTITY,
        },
    }
}

fn check_cells(grid: &ff::Grid, per_cell: usize) -> Result<usize, ConvertError> {
    let cells = grid.width as usize * grid.height as usize;
    if grid.data.len() != cells * per_cell {
        return Err(ConvertError::Cells {
            width: grid.width,
            height: grid.height,
            cells: grid.data.len() / per_cell.max(1),
        });
    }
    Ok(cells)
}

/// The occupancy value of an `occupancy_u8` byte: `O × 100` rounded (`O = byte / 254`), −1
/// for unknown.
#[must_use]
pub fn occupancy_percent(byte: u8) -> i8 {
    if byte == OCCUPANCY_UNKNOWN {
        return -1;
    }
    let o = f64::from(byte.min(OCCUPANCY_LETHAL)) / f64::from(OCCUPANCY_LETHAL);
    (o * 100.0).round() as i8
}

/// `field/occupancy` as a `nav_msgs/OccupancyGrid` in `map_frame`: cells in the same order
/// (row-major from the origin corner, rows going up in y, as ROS has them).
pub fn occupancy_grid(grid: &ff::Grid, map_frame: &str) -> Result<OccupancyGrid, ConvertError> {
    if grid.encoding != GridEncoding::OccupancyU8 {
        return Err(ConvertError::Encoding(
            grid.encoding,
            GridEncoding::OccupancyU8,
        ));
    }
    check_cells(grid, 1)?;
    let header = header(grid.stamp_ns, map_frame)?;
    Ok(OccupancyGrid {
        info: map_info(grid, header.stamp),
        header,
        data: grid.data.iter().map(|&b| occupancy_percent(b)).collect(),
    })
}

/// The heat flux of a cell as a percentage of `q_danger`, capped at 100 (RViz2's costmap
/// colours show the danger: 100 is at or above the threshold).
#[must_use]
pub fn heat_percent(q_w_m2: f32, q_danger_w_m2: f64) -> i8 {
    if !q_w_m2.is_finite() {
        return -1;
    }
    let p = (f64::from(q_w_m2.max(0.0)) / q_danger_w_m2 * 100.0).round();
    p.min(100.0) as i8
}

/// `field/heat_flux` as a `nav_msgs/OccupancyGrid` of percentages of `q_danger_w_m2`.
pub fn heat_flux_grid(
    grid: &ff::Grid,
    q_danger_w_m2: f64,
    map_frame: &str,
) -> Result<OccupancyGrid, ConvertError> {
    if grid.encoding != GridEncoding::F32Le {
        return Err(ConvertError::Encoding(grid.encoding, GridEncoding::F32Le));
    }
    if !(q_danger_w_m2 > 0.0 && q_danger_w_m2.is_finite()) {
        return Err(ConvertError::Invalid(format!(
            "q_danger {q_danger_w_m2} W/m²: give a positive threshold"
        )));
    }
    check_cells(grid, 4)?;
    let header = header(grid.stamp_ns, map_frame)?;
    let data = grid
        .data
        .chunks_exact(4)
        .map(|b| heat_percent(f32::from_le_bytes([b[0], b[1], b[2], b[3]]), q_danger_w_m2))
        .collect();
    Ok(OccupancyGrid {
        info: map_info(grid, header.stamp),
        header,
        data,
    })
}

/// Segments of the safe-distance ring.
const RING_SEGMENTS: usize = 64;

fn color(r: f32, g: f32, b: f32, a: f32) -> ColorRGBA {
    ColorRGBA { r, g, b, a }
}

fn marker(header: &Header, ns: &str, id: u32, type_: i32) -> Marker {
    Marker {
        header: header.clone(),
        ns: ns.to_owned(),
        id: id as i32,
        type_,
        action: Marker::ADD,
        pose: Pose {
            position: point(0.0, 0.0, 0.0),
            orientation: IDENTITY,
        },
        // A lifetime of zero: until replaced or deleted.
        lifetime: Duration::default(),
        ..Marker::default()
    }
}

/// The fire map as markers: first a DELETEALL (fires forgotten since the last map go), then
/// per fire a cylinder of its radius (`fires`), a ring at its safe distance for the
/// `q_danger` in force (`safe_distance`) and its power in kW (`power`), each with the fire's
/// id.
pub fn fire_markers(fires: &ff::Fires, map_frame: &str) -> Result<MarkerArray, ConvertError> {
    let header = header(fires.stamp_ns, map_frame)?;
    let mut markers = vec![Marker {
        action: Marker::DELETEALL,
        ..marker(&header, "", 0, Marker::CYLINDER)
    }];
    for fire in &fires.fires {
        let r = fire.radius_m.max(0.05);
        let mut body = marker(&header, "fires", fire.id, Marker::CYLINDER);
        body.pose.position = point(fire.x_m, fire.y_m, r / 2.0);
        body.scale = Vector3 {
            x: 2.0 * r,
            y: 2.0 * r,
            z: r,
        };
        body.color = color(1.0, 0.35, 0.0, 0.8);
        markers.push(body);

        let safe = firefield_core::fire::safe_distance_m(fire.power_w, fires.q_danger_w_m2);
        let mut ring = marker(&header, "safe_distance", fire.id, Marker::LINE_STRIP);
        ring.pose.position = point(fire.x_m, fire.y_m, 0.05);
        ring.scale = Vector3 {
            x: 0.05,
            y: 0.0,
            z: 0.0,
        };
        ring.color = color(1.0, 0.0, 0.0, 1.0);
        if safe.is_finite() && safe > 0.0 {
            ring.points = (0..=RING_SEGMENTS)
                .map(|i| {
                    let a = std::f64::consts::TAU * i as f64 / RING_SEGMENTS as f64;
                    point(safe * a.cos(), safe * a.sin(), 0.0)
                })
                .collect();
        }
        markers.push(ring);

        let mut text = marker(&header, "power", fire.id, Marker::TEXT_VIEW_FACING);
        text.pose.position = point(fire.x_m, fire.y_m, r + 0.5);
        text.scale = Vector3 {
            x: 0.0,
            y: 0.0,
            z: 0.4,
        };
        text.color = color(1.0, 1.0, 1.0, 1.0);
        text.text = format!("{:.1} kW", fire.power_w / 1000.0);
        markers.push(text);
    }
    Ok(MarkerArray { markers })
}

/// The planned path as a `nav_msgs/Path` in `map_frame`: each waypoint a pose, facing the next
/// one (the last faces as the one before it).
pub fn path(path: &ff::Path, map_frame: &str) -> Result<Path, ConvertError> {
    let header = header(path.stamp_ns, map_frame)?;
    let n = path.poses.len();
    let poses = (0..n)
        .map(|i| {
            let [x, y] = path.poses[i];
            let (from, to) = if i + 1 < n {
                (path.poses[i], path.poses[i + 1])
            } else if i > 0 {
                (path.poses[i - 1], path.poses[i])
            } else {
                ([0.0, 0.0], [1.0, 0.0])
            };
            let yaw = (to[1] - from[1]).atan2(to[0] - from[0]);
            PoseStamped {
                header: header.clone(),
                pose: Pose {
                    position: point(x, y, 0.0),
                    orientation: yaw_quaternion(yaw),
                },
            }
        })
        .collect();
    Ok(Path { header, poses })
}

/// The rotation by `yaw` about z.
#[must_use]
pub fn yaw_quaternion(yaw: f64) -> Quaternion {
    let half = yaw / 2.0;
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: half.sin(),
        w: half.cos(),
    }
}

/// The yaw of a rotation (about z, after the rotation is normalised); `None` for a quaternion
/// that is not finite or has no length.
#[must_use]
pub fn yaw_of(q: &Quaternion) -> Option<f64> {
    let n = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
    if !(n.is_finite() && n > 1e-9) {
        return None;
    }
    let (x, y, z, w) = (q.x / n, q.y / n, q.z / n, q.w / n);
    Some((2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z)))
}

/// Where an RViz2 "2D Goal Pose" points, if it is in `map_frame`, in metres.
pub fn goal_position(goal: &PoseStamped, map_frame: &str) -> Result<Point2<f64>, ConvertError> {
    if goal.header.frame_id.trim_start_matches('/') != map_frame {
        return Err(ConvertError::Invalid(format!(
            "goal in frame {:?}: goals are taken in the map frame {map_frame:?}",
            goal.header.frame_id
        )));
    }
    let p = &goal.pose.position;
    if !(p.x.is_finite() && p.y.is_finite()) {
        return Err(ConvertError::Invalid(format!(
            "goal ({}, {}) is not a finite position",
            p.x, p.y
        )));
    }
    Ok(Point2::new(p.x, p.y))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn occupancy_and_heat_become_percentages_with_unknown_as_minus_one() {
        assert_eq!(occupancy_percent(0), 0);
        assert_eq!(occupancy_percent(127), 50);
        assert_eq!(occupancy_percent(OCCUPANCY_LETHAL), 100);
        assert_eq!(occupancy_percent(OCCUPANCY_UNKNOWN), -1);
        assert_eq!(heat_percent(0.0, 2500.0), 0);
        assert_eq!(heat_percent(1250.0, 2500.0), 50);
        assert_eq!(heat_percent(2500.0, 2500.0), 100);
        assert_eq!(heat_percent(1.0e6, 2500.0), 100, "capped");
        assert_eq!(heat_percent(f32::NAN, 2500.0), -1);
    }

    #[test]
    fn yaw_survives_the_quaternion_and_goals_must_be_in_the_map_frame() {
        for yaw in [-3.0, -1.0, 0.0, 0.5, 3.1] {
            let back = yaw_of(&yaw_quaternion(yaw)).unwrap();
            assert!((back - yaw).abs() < 1e-12, "{yaw} -> {back}");
        }
        let zero = Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
        assert_eq!(yaw_of(&zero), None);
        let mut goal = PoseStamped::default();
        goal.header.frame_id = "/map".into();
        goal.pose.position.x = 2.0;
        assert_eq!(goal_position(&goal, "map"), Ok(Point2::new(2.0, 0.0)));
        goal.header.frame_id = "odom".into();
        assert!(
            goal_position(&goal, "map")
                .unwrap_err()
                .to_string()
                .contains("odom")
        );
        goal.header.frame_id = "map".into();
        goal.pose.position.y = f64::INFINITY;
        assert!(goal_position(&goal, "map").is_err());
    }

    #[test]
    fn a_grid_whose_cells_lie_or_whose_stamp_is_past_2038_is_refused() {
        let robot = firefield_proto::RobotId::new("spot1").unwrap();
        let spec = ff::GridSpec {
            width: 2,
            height: 2,
            resolution_m: 1.0,
            origin_x_m: 0.0,
            origin_y_m: 0.0,
        };
        let mut grid =
            ff::Grid::occupancy_from_u8(ff::Header::map(5, &robot), spec, vec![0, 1, 2, 3])
                .unwrap();
        assert_eq!(occupancy_grid(&grid, "map").unwrap().data.len(), 4);
        assert!(
            heat_flux_grid(&grid, 2500.0, "map").is_err(),
            "wrong encoding"
        );
        grid.data.pop();
        assert!(occupancy_grid(&grid, "map").is_err());
        grid.data.push(0);
        grid.stamp_ns = u64::MAX;
        assert_eq!(
            occupancy_grid(&grid, "map").unwrap_err(),
            ConvertError::Stamp(u64::MAX)
        );
    }
}
