//! [`RobotId`]: the one piece of a key expression that comes from configuration.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::ProtoError;

/// A robot's name as it appears in every key, `firefield/{robot_id}/...`.
///
/// Non-empty, at most [`RobotId::MAX_LEN`] characters, only `A-Z a-z 0-9 _ -`. A `RobotId` can
/// therefore never inject `/`, `*`, `$`, `?`, `#` or whitespace into a Zenoh key expression: the
/// keys built by [`crate::keys`] always have exactly the layout of docs/protocol.md, "Key
/// expressions".
///
/// ```
/// use firefield_proto::RobotId;
/// let spot = RobotId::new("spot1")?;
/// assert_eq!(spot.as_str(), "spot1");
/// assert!(RobotId::new("spot1/**").is_err());
/// # Ok::<(), firefield_proto::ProtoError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RobotId(String);

impl RobotId {
    /// Longest accepted id, in characters.
    pub const MAX_LEN: usize = 64;

    /// Validates `id` and wraps it.
    pub fn new(id: &str) -> Result<Self, ProtoError> {
        Self::check(id)?;
        Ok(Self(id.to_owned()))
    }

    /// Checks `id` against the rules of [`RobotId`] without allocating.
    pub fn check(id: &str) -> Result<(), ProtoError> {
        let refuse = |reason| {
            Err(ProtoError::InvalidRobotId {
                id: id.chars().take(80).collect(),
                reason,
            })
        };
        if id.is_empty() {
            return refuse("it is empty");
        }
        if id.len() > Self::MAX_LEN {
            return refuse("it is longer than 64 characters");
        }
        if !id.bytes().all(is_segment_byte) {
            return refuse("only ASCII letters, digits, '_' and '-' are allowed");
        }
        if id == crate::keys::FLEET {
            return refuse("\"fleet\" is reserved for the fleet's keys (firefield/fleet/...)");
        }
        Ok(())
    }

    /// The id as a string slice.
    #[must_use]
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

/// `true` for the bytes allowed in a robot id and in the other key segments we build.
pub(crate) fn is_segment_byte(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_' || b == b'-'
}

impl fmt::Display for RobotId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl AsRef<str> for RobotId {
    fn as_ref(&self) -> &str {
        &self.0
    }
}

impl FromStr for RobotId {
    type Err = ProtoError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

impl TryFrom<&str> for RobotId {
    type Error = ProtoError;
    fn try_from(s: &str) -> Result<Self, Self::Error> {
        Self::new(s)
    }
}

impl TryFrom<String> for RobotId {
    type Error = ProtoError;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        Self::check(&s)?;
        Ok(Self(s))
    }
}

impl From<RobotId> for String {
    fn from(id: RobotId) -> Self {
        id.0
    }
}

impl Serialize for RobotId {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(&self.0)
    }
}

impl<'de> Deserialize<'de> for RobotId {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let s = String::deserialize(deserializer)?;
        Self::try_from(s).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_plain_names() {
        for id in ["spot1", "Spot_2", "a", "x-y-z", &"a".repeat(64)] {
            assert_eq!(RobotId::new(id).map(|r| r.to_string()), Ok(id.to_owned()));
        }
    }

    #[test]
    fn refuses_anything_that_could_reshape_a_key() {
        for id in [
            "",
            "spot/1",
            "*",
            "**",
            "spot$",
            "spot 1",
            "spot?",
            "spot#",
            "sp\u{e9}t",
            "a\n",
        ] {
            assert!(
                matches!(RobotId::new(id), Err(ProtoError::InvalidRobotId { .. })),
                "{id:?} accepted"
            );
        }
        assert!(RobotId::new(&"a".repeat(65)).is_err());
    }

    #[test]
    fn serde_refuses_invalid_ids() {
        let mut bytes = Vec::new();
        ciborium::into_writer("spot/1", &mut bytes).unwrap();
        assert!(ciborium::from_reader::<RobotId, _>(bytes.as_slice()).is_err());
        bytes.clear();
        ciborium::into_writer("spot1", &mut bytes).unwrap();
        let id: RobotId = ciborium::from_reader(bytes.as_slice()).unwrap();
        assert_eq!(id.as_str(), "spot1");
    }
}
