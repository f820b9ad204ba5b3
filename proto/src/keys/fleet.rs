//! The keys of a whole fleet: patterns over every robot, the fleet's own keys
//! (`firefield/fleet/...`) and the command posts' claims (docs/protocol.md, "Fleets").

use super::{ALIVE_GROUP, FLEET, ROOT, Service};
use crate::{ProtoError, RobotId};

/// Group of the command posts' liveliness tokens for a robot: `claim/{edge_id}` while an edge
/// can serve it, `serving/{edge_id}` while one does (docs/protocol.md, "Several command posts").
pub const CLAIM_GROUP: &str = "claim";
/// See [`CLAIM_GROUP`].
pub const SERVING_GROUP: &str = "serving";

/// `firefield/{robot}/claim/{edge}`: edge `edge` can serve `robot` (a liveliness token). Of the
/// live claims, the lowest edge id serves. `edge` is checked as a robot id is.
pub fn claim(robot: &RobotId, edge: &str) -> Result<String, ProtoError> {
    RobotId::check(edge)?;
    Ok(format!("{ROOT}/{robot}/{CLAIM_GROUP}/{edge}"))
}

/// `firefield/{robot}/serving/{edge}`: edge `edge` serves `robot` (a liveliness token).
pub fn serving(robot: &RobotId, edge: &str) -> Result<String, ProtoError> {
    RobotId::check(edge)?;
    Ok(format!("{ROOT}/{robot}/{SERVING_GROUP}/{edge}"))
}

/// `firefield/*/claim/*`: every claim of every command post.
#[must_use]
pub fn fleet_claims() -> String {
    format!("{ROOT}/*/{CLAIM_GROUP}/*")
}

/// `firefield/*/serving/*`: which command post serves each robot.
#[must_use]
pub fn fleet_serving() -> String {
    format!("{ROOT}/*/{SERVING_GROUP}/*")
}

/// `firefield/**`: everything of every robot, and the fleet's own keys (the recorder).
#[must_use]
pub fn fleet_all() -> String {
    format!("{ROOT}/**")
}

/// `firefield/fleet/fires`: [`crate::msg::FleetFires`], the fleet's fire map, every fire any
/// robot of the edge saw or an operator injected (latched: late joiners get the latest).
#[must_use]
pub fn fleet_fires() -> String {
    format!("{ROOT}/{FLEET}/fires")
}

/// `firefield/*/{group}/**`: one group of keys (`sensors`, `state`) of every robot.
#[must_use]
pub fn fleet_group(group: &str) -> String {
    format!("{ROOT}/*/{group}/**")
}

/// `firefield/*/alive/{service}`: one service's liveliness token on every robot.
#[must_use]
pub fn fleet_alive_of(service: Service) -> String {
    format!("{ROOT}/*/{ALIVE_GROUP}/{service}")
}

/// `firefield/*/field/**`: the field outputs of a whole fleet.
#[must_use]
pub fn fleet_field() -> String {
    format!("{ROOT}/*/field/**")
}

/// `firefield/*/alive/*`: every liveliness token of a whole fleet.
#[must_use]
pub fn fleet_alive() -> String {
    format!("{ROOT}/*/{ALIVE_GROUP}/*")
}
