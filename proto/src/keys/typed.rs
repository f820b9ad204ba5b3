//! [`Typed`]: a topic tied to its payload type.

use std::fmt;
use std::marker::PhantomData;

use super::Topic;
use crate::RobotId;

/// A [`Topic`] tied to the type of its payload, so that a publisher or a subscriber of the wrong
/// type does not compile: `bus.subscribe(topic::LIDAR, 8)` receives
/// [`crate::msg::PointCloud`]s, and `bus.subscribe::<Pose>(topic::LIDAR, 8)` is a type error.
/// The typed topics are the constants of [`topic`](super::topic).
///
/// ```
/// use firefield_proto::keys::{Typed, topic};
/// use firefield_proto::msg::PointCloud;
/// fn subscribe<T>(topic: Typed<T>) -> Typed<T> {
///     topic
/// }
/// let lidar: Typed<PointCloud> = subscribe(topic::LIDAR);
/// assert_eq!(lidar.topic().suffix(), "sensors/lidar");
/// ```
///
/// ```compile_fail
/// use firefield_proto::keys::{Typed, topic};
/// use firefield_proto::msg::Pose;
/// fn subscribe<T>(topic: Typed<T>) -> Typed<T> {
///     topic
/// }
/// // The LiDAR carries point clouds, not poses: a type error.
/// subscribe::<Pose>(topic::LIDAR);
/// ```
pub struct Typed<T> {
    topic: Topic,
    payload: PhantomData<fn() -> T>,
}

impl<T> Typed<T> {
    pub(super) const fn new(topic: Topic) -> Self {
        Self {
            topic,
            payload: PhantomData,
        }
    }

    /// The topic, untyped.
    #[must_use]
    pub const fn topic(self) -> Topic {
        self.topic
    }

    /// The full key for `robot` ([`Topic::key`]).
    #[must_use]
    pub fn key(self, robot: &RobotId) -> String {
        self.topic.key(robot)
    }

    /// The key of every robot: `firefield/*/{group}/{name}` ([`Topic::fleet_key`]).
    #[must_use]
    pub fn fleet_key(self) -> String {
        self.topic.fleet_key()
    }
}

impl<T> Clone for Typed<T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<T> Copy for Typed<T> {}

impl<T> PartialEq for Typed<T> {
    fn eq(&self, other: &Self) -> bool {
        self.topic == other.topic
    }
}

impl<T> Eq for Typed<T> {}

impl<T> fmt::Debug for Typed<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}: {}", self.topic, self.topic.payload())
    }
}

impl<T> fmt::Display for Typed<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(&self.topic, f)
    }
}
