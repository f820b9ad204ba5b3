//! Concrete keys read back into their parts.

use super::{ALIVE_GROUP, ROOT, Service, Topic};
use crate::RobotId;
use crate::robot_id::is_segment_byte;

/// A concrete key split into its parts (see [`parse`]).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ParsedKey {
    /// The robot segment.
    pub robot_id: RobotId,
    /// The group segment (`field`, `alive`, ...).
    pub group: String,
    /// The name segment (`occupancy`, `planner`, ...).
    pub name: String,
}

impl ParsedKey {
    /// The data topic of this key, if it is one of docs/protocol.md's.
    #[must_use]
    pub fn topic(&self) -> Option<Topic> {
        Topic::from_parts(&self.group, &self.name)
    }

    /// The service of a liveliness key (`firefield/{robot}/alive/{service}`).
    #[must_use]
    pub fn service(&self) -> Option<Service> {
        if self.group == ALIVE_GROUP {
            self.name.parse().ok()
        } else {
            None
        }
    }

    /// Rebuilds the key.
    #[must_use]
    pub fn key(&self) -> String {
        format!("{ROOT}/{}/{}/{}", self.robot_id, self.group, self.name)
    }
}

/// Splits a concrete key `firefield/{robot_id}/{group}/{name}`.
///
/// Returns `None` for anything else: another root, wildcards, a different number of
/// segments, an invalid robot id, or segments with characters other than `A-Z a-z 0-9 _ -`.
/// Unknown groups and names are accepted (see [`ParsedKey::topic`]), so that a newer
/// service's keys can still be recorded and routed.
#[must_use]
pub fn parse(key: &str) -> Option<ParsedKey> {
    let mut segments = key.split('/');
    let (Some(root), Some(robot), Some(group), Some(name), None) = (
        segments.next(),
        segments.next(),
        segments.next(),
        segments.next(),
        segments.next(),
    ) else {
        return None;
    };
    let segment_ok = |s: &str| !s.is_empty() && s.bytes().all(is_segment_byte);
    if root != ROOT || !segment_ok(group) || !segment_ok(name) {
        return None;
    }
    Some(ParsedKey {
        robot_id: RobotId::new(robot).ok()?,
        group: group.to_owned(),
        name: name.to_owned(),
    })
}
