//! `tf2_msgs`: what `/tf` and `/tf_static` carry.

use super::geometry_msgs::TransformStamped;
use super::{RosMessage, TypeDescription, read_sequence, write_sequence};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// `tf2_msgs/msg/TFMessage`: a batch of transforms.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TFMessage {
    /// The transforms, each `parent_from_child` at its stamp.
    pub transforms: Vec<TransformStamped>,
}

impl RosMessage for TFMessage {
    const NAME: &'static str = "tf2_msgs/msg/TFMessage";

    fn write(&self, w: &mut CdrWriter) {
        write_sequence(w, &self.transforms);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            transforms: read_sequence(r)?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .nested_sequence::<TransformStamped>("transforms")
            .build()
    }

    fn encoded_len_hint(&self) -> usize {
        8 + 128 * self.transforms.len()
    }
}
