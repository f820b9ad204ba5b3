//! The fleet's fire map (docs/protocol.md, "Fleets"): every fire any robot of an edge saw or an
//! operator injected, in the shared map frame, with who saw it and when.

use serde::{Deserialize, Serialize};

use super::FireSource;
use crate::lenient;
use crate::validate::{self, Limits, Validate, finite, items, non_negative, unique_ids};
use crate::{ProtoError, RobotId};

/// One fire of the fleet's map: the latest estimate among the robots that report it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FleetFire {
    /// The fleet map's id of the fire, unique within the message and kept while any of the
    /// robots that report it still does.
    pub id: u32,
    /// Centre x, metres, map frame.
    #[serde(deserialize_with = "lenient::f64")]
    pub x_m: f64,
    /// Centre y, metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub y_m: f64,
    /// Hemisphere radius `R`, metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub radius_m: f64,
    /// Radiated power `P`, watts.
    #[serde(deserialize_with = "lenient::f64")]
    pub power_w: f64,
    /// Observed or operator-injected, as in the fire map it comes from.
    pub source: FireSource,
    /// The robot whose estimate this is: the one that saw the fire last.
    pub robot_id: String,
    /// That robot's id of the fire in its own `field/fires`.
    pub fire_id: u32,
    /// When that robot last saw the fire (or an operator injected it), ns since the Unix epoch.
    pub last_seen_ns: u64,
    /// Every robot whose fire map holds this fire, in id order.
    pub seen_by: Vec<String>,
}

impl Validate for FleetFire {
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError> {
        finite("x_m", self.x_m)?;
        finite("y_m", self.y_m)?;
        non_negative("radius_m", self.radius_m)?;
        non_negative("power_w", self.power_w)?;
        RobotId::check(&self.robot_id)?;
        items("seen_by", self.seen_by.len(), limits)?;
        for robot in &self.seen_by {
            RobotId::check(robot)?;
        }
        Ok(())
    }
}

/// `firefield/fleet/fires`: the fleet's fire map; and `firefield/{robot_id}/field/fleet_fires`:
/// the part of it a robot's field models besides its own fire map (the fires no fire of its own
/// `field/fires` stands for).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FleetFires {
    /// When the map last changed, ns since the Unix epoch.
    pub stamp_ns: u64,
    /// `map`: the fleet shares one map frame.
    pub frame_id: String,
    /// The robot this view is for on `field/fleet_fires`; empty on `firefield/fleet/fires`.
    #[serde(default)]
    pub robot_id: String,
    /// The fires, in id order.
    pub fires: Vec<FleetFire>,
}

impl Validate for FleetFires {
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError> {
        if self.robot_id.is_empty() {
            validate::id("frame_id", &self.frame_id, limits)?;
        } else {
            validate::header(&self.frame_id, &self.robot_id, limits)?;
        }
        items("fires", self.fires.len(), limits)?;
        for (i, fire) in self.fires.iter().enumerate() {
            fire.validate_with(limits)
                .map_err(|e| e.at(&format!("fires[{i}]")))?;
        }
        unique_ids("fires", self.fires.iter().map(|f| f.id))
    }
}

super::impl_stamped!(FleetFires);

#[cfg(test)]
mod tests {
    use super::*;

    fn fire(id: u32, robot: &str) -> FleetFire {
        FleetFire {
            id,
            x_m: 1.0,
            y_m: -2.0,
            radius_m: 0.5,
            power_w: 78_539.8,
            source: FireSource::Observed,
            robot_id: robot.to_owned(),
            fire_id: 3,
            last_seen_ns: 7,
            seen_by: vec![robot.to_owned()],
        }
    }

    #[test]
    fn the_fleet_map_round_trips_and_is_checked() {
        let map = FleetFires {
            stamp_ns: 9,
            frame_id: "map".into(),
            robot_id: String::new(),
            fires: vec![fire(0, "spot1"), fire(1, "spot2")],
        };
        map.validate().expect("valid");
        let back: FleetFires = crate::decode(&crate::encode(&map).expect("encodes")).expect("ok");
        assert_eq!(back, map);
        let mut twice = map.clone();
        twice.fires[1].id = 0;
        assert!(twice.validate().is_err(), "ids are unique");
        let mut bad = map.clone();
        bad.fires[0].seen_by.push("spot1/**".into());
        assert!(bad.validate().is_err(), "robot ids are checked");
        let mut nan = map;
        assert!(
            RobotId::new("fleet").is_err(),
            "no robot takes the fleet's segment"
        );
        assert_eq!(crate::keys::fleet_fires(), "firefield/fleet/fires");
        nan.fires[0].x_m = f64::NAN;
        assert!(nan.validate().is_err());
    }
}
