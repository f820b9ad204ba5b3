//! Whether a goal may be sent, given the current map: the one check the gateway's goal command
//! and the ROS 2 face's `/goal_pose` both make.

use firefield_proto::msg::{Grid, GridEncoding, OCCUPANCY_LETHAL, OCCUPANCY_UNKNOWN};

/// Why a goal is refused. The messages name the place and the numbers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GoalRefused {
    /// No occupancy grid has been received yet.
    #[error("no map yet: the field service has not published field/occupancy for this robot")]
    NoMap,
    /// The goal is off the map.
    #[error("goal ({x:.2}, {y:.2}) is outside the map: {beyond}")]
    OutsideMap { x: f64, y: f64, beyond: String },
    /// The goal's cell receives more than `q_danger`.
    #[error(
        "goal receives {:.1} kW/m², above the {:.1} kW/m² limit at caution {caution:.1}",
        flux_w_m2 / 1000.0,
        q_danger_w_m2 / 1000.0
    )]
    InHazard {
        flux_w_m2: f64,
        q_danger_w_m2: f64,
        caution: f64,
    },
    /// The goal's cell is lethal.
    #[error("goal ({x:.2}, {y:.2}) is inside an obstacle (cell row {row}, col {col} is lethal)")]
    InObstacle { x: f64, y: f64, row: u64, col: u64 },
    /// The coordinates are not finite.
    #[error("goal ({x}, {y}) is not a finite position")]
    NotFinite { x: f64, y: f64 },
}

/// Checks the goal `(x, y)` (map frame, metres) against the occupancy grid, the heat flux grid
/// (used when it has the occupancy grid's geometry) and the danger threshold in force.
pub fn check_goal(
    occupancy: Option<&Grid>,
    heat_flux: Option<&Grid>,
    caution: f64,
    q_danger_w_m2: f64,
    x: f64,
    y: f64,
) -> Result<(), GoalRefused> {
    if !(x.is_finite() && y.is_finite()) {
        return Err(GoalRefused::NotFinite { x, y });
    }
    let g = occupancy.ok_or(GoalRefused::NoMap)?;
    let res = g.resolution_m;
    let (x0, y0) = (g.origin_x_m, g.origin_y_m);
    let (x1, y1) = (
        x0 + f64::from(g.width) * res,
        y0 + f64::from(g.height) * res,
    );
    let mut beyond = Vec::new();
    if x < x0 {
        beyond.push(format!("{:.2} m west of its edge x = {x0:.2}", x0 - x));
    } else if x >= x1 {
        beyond.push(format!("{:.2} m east of its edge x = {x1:.2}", x - x1));
    }
    if y < y0 {
        beyond.push(format!("{:.2} m south of its edge y = {y0:.2}", y0 - y));
    } else if y >= y1 {
        beyond.push(format!("{:.2} m north of its edge y = {y1:.2}", y - y1));
    }
    if !beyond.is_empty() || g.width == 0 || g.height == 0 {
        return Err(GoalRefused::OutsideMap {
            x,
            y,
            beyond: beyond.join(" and "),
        });
    }
    let col = (((x - x0) / res).floor() as u64).min(u64::from(g.width) - 1);
    let row = (((y - y0) / res).floor() as u64).min(u64::from(g.height) - 1);
    let index = (row * u64::from(g.width) + col) as usize;
    let flux = heat_flux
        .filter(|h| h.encoding == GridEncoding::F32Le && h.spec() == g.spec())
        .and_then(|h| h.data.get(index * 4..index * 4 + 4))
        .map_or(0.0, |b| {
            f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        });
    if flux > q_danger_w_m2 {
        return Err(GoalRefused::InHazard {
            flux_w_m2: flux,
            q_danger_w_m2,
            caution,
        });
    }
    let lethal = g.encoding == GridEncoding::OccupancyU8
        && g.data
            .get(index)
            .is_some_and(|&o| o >= OCCUPANCY_LETHAL && o != OCCUPANCY_UNKNOWN);
    if lethal {
        return Err(GoalRefused::InObstacle { x, y, row, col });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use firefield_proto::msg::{GridSpec, Header};

    #[test]
    fn goals_off_the_map_in_walls_or_in_the_heat_are_refused_with_the_reason() {
        let spec = GridSpec {
            width: 4,
            height: 2,
            resolution_m: 0.5,
            origin_x_m: 0.0,
            origin_y_m: 0.0,
        };
        let header = Header::map(1, &firefield_proto::RobotId::new("spot1").unwrap());
        let occ = Grid::occupancy_from_u8(header.clone(), spec, vec![0, 254, 255, 0, 0, 0, 0, 0])
            .unwrap();
        let flux =
            Grid::heat_flux_from_f32(header, spec, &[0.0, 0.0, 0.0, 9000.0, 0.0, 0.0, 0.0, 0.0])
                .unwrap();
        let check = |x, y| check_goal(Some(&occ), Some(&flux), 1.0, 2500.0, x, y);
        assert_eq!(check(0.1, 0.1), Ok(()));
        assert_eq!(check(1.1, 0.1), Ok(()), "unknown is not lethal");
        assert!(matches!(
            check(0.6, 0.1),
            Err(GoalRefused::InObstacle { row: 0, col: 1, .. })
        ));
        assert!(matches!(check(1.6, 0.1), Err(GoalRefused::InHazard { .. })));
        let off = check(2.5, -0.5).unwrap_err().to_string();
        assert!(
            off.contains("0.50 m east") && off.contains("0.50 m south"),
            "{off}"
        );
        assert!(matches!(
            check(f64::NAN, 0.0),
            Err(GoalRefused::NotFinite { .. })
        ));
        assert_eq!(
            check_goal(None, None, 1.0, 2500.0, 0.0, 0.0),
            Err(GoalRefused::NoMap)
        );
    }
}
