//! A TF buffer: the transforms a robot publishes on `/tf` and `/tf_static`
//! (tf2_msgs/TFMessage), kept as a tree of frames, and looked up between any two frames at a
//! time. Pure: no clock, no subscription; the shell inserts what it receives and asks at the
//! stamps of the messages it converts.
//!
//! ```
//! use firefield_ros2::tf::{StampedTransform, TfBuffer};
//! use nalgebra::Point3;
//! let mut tf = TfBuffer::default();
//! // The lidar is 0.2 m above the body, always.
//! let body_from_lidar = StampedTransform {
//!     parent: "body".into(),
//!     child: "lidar".into(),
//!     stamp_ns: 0,
//!     translation: [0.0, 0.0, 0.2],
//!     rotation: [0.0, 0.0, 0.0, 1.0],
//! };
//! tf.insert(&body_from_lidar, true)?;
//! // The body moves along x in the map: 0 m at t = 1 s, 1 m at t = 2 s.
//! for (stamp_ns, x) in [(1_000_000_000, 0.0), (2_000_000_000, 1.0)] {
//!     let map_from_body = StampedTransform {
//!         parent: "map".into(),
//!         child: "body".into(),
//!         stamp_ns,
//!         translation: [x, 0.0, 0.0],
//!         rotation: [0.0, 0.0, 0.0, 1.0],
//!     };
//!     tf.insert(&map_from_body, false)?;
//! }
//! let map_from_lidar = tf.lookup("map", "lidar", 1_500_000_000, 0)?;
//! let point_in_map = map_from_lidar * Point3::new(0.0, 0.0, 0.0);
//! assert!((point_in_map - Point3::new(0.5, 0.0, 0.2)).norm() < 1e-12);
//! # Ok::<(), firefield_ros2::tf::TfError>(())
//! ```
//!
//! Rules:
//! - A transform `parent -> child` (ROS's `header.frame_id` and `child_frame_id`) is
//!   `parent_from_child`: it takes points in `child` to `parent`.
//! - Every frame has at most one parent. A transform that gives a child a different parent
//!   replaces the child's edge, history and all (the newest insert decides, including a
//!   late-arriving old message). A transform that would close a cycle is rejected.
//! - A dynamic edge keeps its samples in stamp order, the newest `history_ns` of them (counted
//!   back from the edge's newest sample) and at most `max_samples_per_edge`; a sample older than
//!   that window is rejected. A static edge holds one transform, valid at any time; a static
//!   transform replaces the edge's samples, and a dynamic one replaces a static edge (the
//!   newest insert decides).
//! - Frame ids lose one leading '/' (tf2 does the same on insert), here on lookup too.
//! - Memory is bounded: at most `max_frames` frames of at most [`MAX_FRAME_ID_LEN`] bytes, each
//!   with one edge of at most `max_samples_per_edge` samples.
//! - A lookup walks both frames up to their common ancestor and binary-searches each edge's
//!   samples: O(depth · log n).

mod edge;
mod error;

pub use error::TfError;

use std::collections::{HashMap, VecDeque};

use nalgebra::{Isometry3, Quaternion, UnitQuaternion, Vector3};

use edge::{Edge, Sample, Samples, sample_at};

/// Default history kept per dynamic edge: 10 s (tf2's default cache time).
pub const DEFAULT_HISTORY_NS: u64 = 10_000_000_000;

/// Default bound on the samples of one dynamic edge (10 s at 409.6 Hz).
pub const DEFAULT_MAX_SAMPLES_PER_EDGE: usize = 4096;

/// Default bound on the number of frames.
pub const DEFAULT_MAX_FRAMES: usize = 1024;

/// Longest frame id accepted, in bytes.
pub const MAX_FRAME_ID_LEN: usize = 1024;

/// How far |q|² may be from 1 for a rotation to be normalised rather than rejected (tf2's
/// `QUATERNION_NORMALIZATION_TOLERANCE`).
const QUATERNION_NORM2_TOLERANCE: f64 = 0.01;

/// One transform of a tf2_msgs/TFMessage: `parent_from_child` at `stamp_ns`.
#[derive(Debug, Clone, PartialEq)]
pub struct StampedTransform {
    /// The parent frame (`header.frame_id`).
    pub parent: String,
    /// The child frame (`child_frame_id`).
    pub child: String,
    /// The stamp, ns (ROS time: `sec * 10⁹ + nanosec`).
    pub stamp_ns: i64,
    /// The child's origin in the parent frame, m: x, y, z.
    pub translation: [f64; 3],
    /// The child's orientation in the parent frame: quaternion x, y, z, w.
    pub rotation: [f64; 4],
}

impl StampedTransform {
    /// The transform `parent_from_child` at `stamp_ns` (the rotation written x, y, z, w).
    #[must_use]
    pub fn from_isometry(
        parent: impl Into<String>,
        child: impl Into<String>,
        stamp_ns: i64,
        parent_from_child: &Isometry3<f64>,
    ) -> Self {
        let t = parent_from_child.translation.vector;
        let q = parent_from_child.rotation;
        Self {
            parent: parent.into(),
            child: child.into(),
            stamp_ns,
            translation: [t.x, t.y, t.z],
            rotation: [q.i, q.j, q.k, q.w],
        }
    }
}

/// The bounds of a [`TfBuffer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TfConfig {
    /// How far back from its newest sample a dynamic edge keeps samples, ns.
    pub history_ns: u64,
    /// The most samples a dynamic edge keeps (the oldest go first).
    pub max_samples_per_edge: usize,
    /// The most frames the buffer knows; a transform that would add more is rejected.
    pub max_frames: usize,
}

impl Default for TfConfig {
    fn default() -> Self {
        Self {
            history_ns: DEFAULT_HISTORY_NS,
            max_samples_per_edge: DEFAULT_MAX_SAMPLES_PER_EDGE,
            max_frames: DEFAULT_MAX_FRAMES,
        }
    }
}

#[derive(Debug, Clone)]
struct Frame {
    name: String,
    edge: Option<Edge>,
}

/// What the buffer holds about the edge above a frame ([`TfBuffer::edge`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EdgeInfo<'a> {
    /// The parent frame.
    pub parent: &'a str,
    /// Whether the edge is static.
    pub is_static: bool,
    /// How many samples it holds (1 for a static edge).
    pub samples: usize,
    /// The oldest sample's stamp, ns (a static edge's only stamp).
    pub oldest_ns: i64,
    /// The newest sample's stamp, ns.
    pub newest_ns: i64,
}

/// The transforms between a robot's frames over the last seconds (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct TfBuffer {
    config: TfConfig,
    frames: Vec<Frame>,
    index: HashMap<String, usize>,
}

/// `frame` without one leading '/'.
fn strip_frame(frame: &str) -> &str {
    frame.strip_prefix('/').unwrap_or(frame)
}

impl TfBuffer {
    /// An empty buffer with these bounds.
    #[must_use]
    pub fn new(config: TfConfig) -> Self {
        Self {
            config,
            frames: Vec::new(),
            index: HashMap::new(),
        }
    }

    /// The buffer's bounds.
    #[must_use]
    pub fn config(&self) -> &TfConfig {
        &self.config
    }

    /// Adds one transform, `parent_from_child` at its stamp: to the edge's history if
    /// `is_static` is false (from `/tf`), as the edge's only transform, valid at any time, if it
    /// is true (from `/tf_static`). Non-finite values, rotations whose |q|² is more than 0.01
    /// from 1 (tf2's tolerance; closer ones are normalised), cycles and samples older than the
    /// edge's history are errors, and the buffer is then unchanged.
    pub fn insert(&mut self, transform: &StampedTransform, is_static: bool) -> Result<(), TfError> {
        let parent = strip_frame(&transform.parent);
        let child = strip_frame(&transform.child);
        if parent.is_empty() || child.is_empty() {
            return Err(TfError::EmptyFrame {
                parent: transform.parent.clone(),
                child: transform.child.clone(),
            });
        }
        for frame in [parent, child] {
            if frame.len() > MAX_FRAME_ID_LEN {
                return Err(TfError::FrameTooLong { len: frame.len() });
            }
        }
        if parent == child {
            return Err(TfError::SelfParent {
                frame: child.to_owned(),
            });
        }
        let sample = Self::sample(parent, child, transform)?;

        let parent_id = self.index.get(parent).copied();
        let child_id = self.index.get(child).copied();
        let new_frames = usize::from(parent_id.is_none()) + usize::from(child_id.is_none());
        if self.frames.len() + new_frames > self.config.max_frames {
            return Err(TfError::TooManyFrames {
                parent: parent.to_owned(),
                child: child.to_owned(),
                max: self.config.max_frames,
            });
        }
        if let (Some(p), Some(c)) = (parent_id, child_id) {
            if self.is_ancestor(c, p) {
                return Err(TfError::Cycle {
                    parent: parent.to_owned(),
                    child: child.to_owned(),
                });
            }
        }
        let current = child_id
            .and_then(|c| self.frames.get(c))
            .and_then(|f| f.edge.as_ref())
            .filter(|e| Some(e.parent) == parent_id);
        if let (
            false,
            Some(Edge {
                samples: Samples::Dynamic(samples),
                ..
            }),
        ) = (is_static, current)
        {
            if let Some(newest) = samples.back() {
                let history = i64::try_from(self.config.history_ns).unwrap_or(i64::MAX);
                if sample.stamp_ns < newest.stamp_ns.saturating_sub(history) {
                    return Err(TfError::TooOld {
                        parent: parent.to_owned(),
                        child: child.to_owned(),
                        stamp_ns: sample.stamp_ns,
                        newest_ns: newest.stamp_ns,
                        history_ns: self.config.history_ns,
                    });
                }
            }
        }

        // Checked: from here on nothing fails.
        let parent_id = self.intern(parent);
        let child_id = self.intern(child);
        let config = self.config;
        let Some(frame) = self.frames.get_mut(child_id) else {
            return Ok(()); // `intern` returned an index into `frames`.
        };
        match &mut frame.edge {
            Some(Edge {
                parent,
                samples: Samples::Dynamic(samples),
            }) if *parent == parent_id && !is_static => {
                let i = samples.partition_point(|s| s.stamp_ns < sample.stamp_ns);
                match samples.get_mut(i) {
                    Some(s) if s.stamp_ns == sample.stamp_ns => *s = sample,
                    _ => samples.insert(i, sample),
                }
                Self::prune(samples, &config);
            }
            edge => {
                let samples = if is_static {
                    Samples::Static(sample)
                } else {
                    Samples::Dynamic(VecDeque::from([sample]))
                };
                *edge = Some(Edge {
                    parent: parent_id,
                    samples,
                });
            }
        }
        Ok(())
    }

    /// The transform that takes points in `source` to `target` (`target_from_source`) at
    /// `stamp_ns`, through the frames' common ancestor. Each dynamic edge on the way is
    /// interpolated between its two samples around the stamp (linearly for the translation, by
    /// slerp for the rotation); a stamp outside an edge's samples is accepted within
    /// `tolerance_ns` of the nearest one, which is then used. Static edges hold at any time.
    pub fn lookup(
        &self,
        target: &str,
        source: &str,
        stamp_ns: i64,
        tolerance_ns: u64,
    ) -> Result<Isometry3<f64>, TfError> {
        let target_id = self.id(target)?;
        let source_id = self.id(source)?;
        if target_id == source_id {
            return Ok(Isometry3::identity());
        }
        let source_chain = self.chain(source_id);
        let position: HashMap<usize, usize> = source_chain
            .iter()
            .enumerate()
            .map(|(i, &f)| (f, i))
            .collect();
        let mut target_chain = Vec::new();
        let mut ancestor = None;
        for f in self.chain(target_id) {
            if let Some(&i) = position.get(&f) {
                ancestor = Some(i);
                break;
            }
            target_chain.push(f);
        }
        let Some(ancestor) = ancestor else {
            return Err(TfError::Disconnected {
                target_frame: strip_frame(target).to_owned(),
                source_frame: strip_frame(source).to_owned(),
            });
        };
        let source_below = source_chain.get(..ancestor).unwrap_or_default();
        let ancestor_from_source = self.up(source_below, stamp_ns, tolerance_ns)?;
        let ancestor_from_target = self.up(&target_chain, stamp_ns, tolerance_ns)?;
        Ok(ancestor_from_target.inverse() * ancestor_from_source)
    }

    /// The parent of `frame`, if it has one.
    #[must_use]
    pub fn parent(&self, frame: &str) -> Option<&str> {
        let edge = self.frame(frame)?.edge.as_ref()?;
        self.frames.get(edge.parent).map(|p| p.name.as_str())
    }

    /// What the buffer holds about the edge from `frame` to its parent.
    #[must_use]
    pub fn edge(&self, frame: &str) -> Option<EdgeInfo<'_>> {
        let edge = self.frame(frame)?.edge.as_ref()?;
        let parent = self.frames.get(edge.parent)?.name.as_str();
        Some(match &edge.samples {
            Samples::Static(s) => EdgeInfo {
                parent,
                is_static: true,
                samples: 1,
                oldest_ns: s.stamp_ns,
                newest_ns: s.stamp_ns,
            },
            Samples::Dynamic(samples) => EdgeInfo {
                parent,
                is_static: false,
                samples: samples.len(),
                oldest_ns: samples.front()?.stamp_ns,
                newest_ns: samples.back()?.stamp_ns,
            },
        })
    }

    /// Whether the buffer knows `frame`.
    #[must_use]
    pub fn has_frame(&self, frame: &str) -> bool {
        self.frame(frame).is_some()
    }

    /// How many frames the buffer knows.
    #[must_use]
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    /// How many samples the buffer holds over all edges (a static edge holds one).
    #[must_use]
    pub fn sample_count(&self) -> usize {
        self.frames
            .iter()
            .filter_map(|f| f.edge.as_ref())
            .map(|e| match &e.samples {
                Samples::Static(_) => 1,
                Samples::Dynamic(s) => s.len(),
            })
            .sum()
    }

    /// The checked sample of a transform.
    fn sample(parent: &str, child: &str, t: &StampedTransform) -> Result<Sample, TfError> {
        let non_finite = |what, values: &[f64]| TfError::NonFinite {
            parent: parent.to_owned(),
            child: child.to_owned(),
            what,
            values: values.to_vec(),
        };
        if !t.translation.iter().all(|v| v.is_finite()) {
            return Err(non_finite("translation", &t.translation));
        }
        if !t.rotation.iter().all(|v| v.is_finite()) {
            return Err(non_finite("rotation", &t.rotation));
        }
        let [x, y, z, w] = t.rotation;
        let q = Quaternion::new(w, x, y, z);
        let norm2 = q.norm_squared();
        if !((norm2 - 1.0).abs() <= QUATERNION_NORM2_TOLERANCE) {
            return Err(TfError::NotAUnitQuaternion {
                parent: parent.to_owned(),
                child: child.to_owned(),
                rotation: t.rotation,
                norm2,
            });
        }
        let [tx, ty, tz] = t.translation;
        Ok(Sample {
            stamp_ns: t.stamp_ns,
            translation: Vector3::new(tx, ty, tz),
            rotation: UnitQuaternion::from_quaternion(q),
        })
    }

    /// Drops the samples older than the history before the newest, then the oldest past the
    /// bound on their number.
    fn prune(samples: &mut VecDeque<Sample>, config: &TfConfig) {
        let history = i64::try_from(config.history_ns).unwrap_or(i64::MAX);
        if let Some(newest) = samples.back().map(|s| s.stamp_ns) {
            let oldest_kept = newest.saturating_sub(history);
            let drop = samples.partition_point(|s| s.stamp_ns < oldest_kept);
            samples.drain(..drop);
        }
        let max = config.max_samples_per_edge.max(1);
        if samples.len() > max {
            let excess = samples.len() - max;
            samples.drain(..excess);
        }
    }

    fn intern(&mut self, frame: &str) -> usize {
        if let Some(&id) = self.index.get(frame) {
            return id;
        }
        let id = self.frames.len();
        self.frames.push(Frame {
            name: frame.to_owned(),
            edge: None,
        });
        self.index.insert(frame.to_owned(), id);
        id
    }

    fn frame(&self, frame: &str) -> Option<&Frame> {
        let id = *self.index.get(strip_frame(frame))?;
        self.frames.get(id)
    }

    fn id(&self, frame: &str) -> Result<usize, TfError> {
        self.index
            .get(strip_frame(frame))
            .copied()
            .ok_or_else(|| TfError::UnknownFrame(frame.to_owned()))
    }

    /// `frame` and its ancestors, up to the root. Cycles are rejected on insert; the walk is
    /// bounded by the number of frames all the same.
    fn chain(&self, frame: usize) -> Vec<usize> {
        let mut chain = vec![frame];
        let mut current = frame;
        while let Some(edge) = self.frames.get(current).and_then(|f| f.edge.as_ref()) {
            if chain.len() > self.frames.len() {
                break;
            }
            chain.push(edge.parent);
            current = edge.parent;
        }
        chain
    }

    /// Whether `ancestor` is `frame` or above it.
    fn is_ancestor(&self, ancestor: usize, frame: usize) -> bool {
        self.chain(frame).contains(&ancestor)
    }

    /// `top_from_bottom` along `frames` (each frame's edge to its parent, from the bottom
    /// frame up), at `stamp_ns`.
    fn up(
        &self,
        frames: &[usize],
        stamp_ns: i64,
        tolerance_ns: u64,
    ) -> Result<Isometry3<f64>, TfError> {
        let mut top_from_bottom = Isometry3::identity();
        for &f in frames {
            let Some((frame, edge)) = self
                .frames
                .get(f)
                .and_then(|frame| Some((frame, frame.edge.as_ref()?)))
            else {
                continue; // Only frames with an edge are passed.
            };
            let sample = match &edge.samples {
                Samples::Static(s) => *s,
                Samples::Dynamic(samples) => sample_at(samples, stamp_ns, tolerance_ns).map_err(
                    |(gap_ns, before_samples)| TfError::OutOfTolerance {
                        parent: self
                            .frames
                            .get(edge.parent)
                            .map(|p| p.name.clone())
                            .unwrap_or_default(),
                        child: frame.name.clone(),
                        stamp_ns,
                        gap_ns,
                        before_samples,
                        tolerance_ns,
                    },
                )?,
            };
            top_from_bottom = sample.isometry() * top_from_bottom;
        }
        Ok(top_from_bottom)
    }
}
