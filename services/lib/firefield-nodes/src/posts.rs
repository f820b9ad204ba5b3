//! Several command posts (docs/protocol.md, "Several command posts"): which edge serves which
//! robot. Each edge claims every robot it can serve (a liveliness token,
//! `firefield/{robot}/claim/{edge_id}`); of the live claims of a robot the lowest edge id serves
//! it. An edge that dies takes its claims with it, and the next one takes its robots over; an
//! edge that joins with a lower id takes them from the one serving them. Pure: the claims come in
//! as their tokens appear and vanish.

use std::collections::{BTreeMap, BTreeSet};

use firefield_proto::RobotId;

/// What an edge is to do about a robot.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Duty {
    /// Start its field and planner: it is this edge's now.
    Serve(RobotId),
    /// Stop them: another edge serves it now.
    Release(RobotId),
}

/// One edge's view of the claims, and the robots it serves.
#[derive(Debug, Clone)]
pub struct Posts {
    me: String,
    claims: BTreeMap<RobotId, BTreeSet<String>>,
    serving: BTreeSet<RobotId>,
}

impl Posts {
    /// The posts as edge `me` sees them: no claim yet.
    #[must_use]
    pub fn new(me: &str) -> Self {
        Self {
            me: me.to_owned(),
            claims: BTreeMap::new(),
            serving: BTreeSet::new(),
        }
    }

    /// This edge's id.
    #[must_use]
    pub fn me(&self) -> &str {
        &self.me
    }

    /// The robots this edge serves.
    pub fn serving(&self) -> impl Iterator<Item = &RobotId> {
        self.serving.iter()
    }

    /// Whether this edge serves `robot`.
    #[must_use]
    pub fn serves(&self, robot: &RobotId) -> bool {
        self.serving.contains(robot)
    }

    /// The edge that serves `robot`, as far as the claims tell: the lowest live claim.
    #[must_use]
    pub fn server_of(&self, robot: &RobotId) -> Option<&str> {
        self.claims.get(robot)?.first().map(String::as_str)
    }

    /// Edge `edge`'s claim on `robot` appeared (`alive`) or vanished; what this edge is to do.
    pub fn on_claim(&mut self, robot: &RobotId, edge: &str, alive: bool) -> Option<Duty> {
        let claims = self.claims.entry(robot.clone()).or_default();
        if alive {
            claims.insert(edge.to_owned());
        } else {
            claims.remove(edge);
        }
        let mine = claims.first().is_some_and(|first| *first == self.me);
        match (mine, self.serving.contains(robot)) {
            (true, false) => {
                self.serving.insert(robot.clone());
                Some(Duty::Serve(robot.clone()))
            }
            (false, true) => {
                self.serving.remove(robot);
                Some(Duty::Release(robot.clone()))
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spot(n: u32) -> RobotId {
        RobotId::new(&format!("spot{n}")).expect("valid")
    }

    #[test]
    fn the_lowest_live_claim_serves_and_the_next_takes_over() {
        let mut b = Posts::new("b");
        // b knows spot1 first: it serves it.
        assert_eq!(b.on_claim(&spot(1), "b", true), Some(Duty::Serve(spot(1))));
        // a (lower) claims it too: b lets it go.
        assert_eq!(
            b.on_claim(&spot(1), "a", true),
            Some(Duty::Release(spot(1)))
        );
        assert_eq!(b.server_of(&spot(1)), Some("a"));
        assert!(!b.serves(&spot(1)));
        // A third, higher, changes nothing.
        assert_eq!(b.on_claim(&spot(1), "c", true), None);
        // a dies: b takes over.
        assert_eq!(b.on_claim(&spot(1), "a", false), Some(Duty::Serve(spot(1))));
        assert_eq!(b.serving().collect::<Vec<_>>(), [&spot(1)]);
        // c going changes nothing; nor does a claim of a robot b never claimed.
        assert_eq!(b.on_claim(&spot(1), "c", false), None);
        assert_eq!(b.on_claim(&spot(2), "a", true), None);
        assert_eq!(b.server_of(&spot(2)), Some("a"));
    }

    #[test]
    fn the_edge_serving_sees_others_come_and_go() {
        let mut a = Posts::new("a");
        assert_eq!(a.on_claim(&spot(1), "b", true), None);
        assert_eq!(a.on_claim(&spot(1), "a", true), Some(Duty::Serve(spot(1))));
        assert_eq!(a.on_claim(&spot(1), "b", false), None);
        assert!(a.serves(&spot(1)));
        // Its own claim withdrawn (the edge is stopping): it lets the robot go.
        assert_eq!(
            a.on_claim(&spot(1), "a", false),
            Some(Duty::Release(spot(1)))
        );
    }
}
