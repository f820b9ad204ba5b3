//! The attachment rmw_zenoh_cpp puts on every sample: sequence number, source timestamp and
//! publisher GID.

use super::{GID_LEN, Gid};

/// Length of a serialized [`Attachment`].
pub const ATTACHMENT_LEN: usize = 8 + 8 + 1 + GID_LEN;

/// Why an attachment was not read. Samples without a readable attachment are still valid
/// samples (the attachment only carries metadata), so a caller may ignore this error.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AttachmentError {
    /// The format of rmw_zenoh 0.2.0 to 0.2.3, with the field names serialized as strings.
    #[error("attachment in rmw_zenoh 0.2.0-0.2.3's format with field names (not read)")]
    Legacy,
    /// Not the 33 bytes of the current format.
    #[error("attachment is {0} bytes, expected {ATTACHMENT_LEN}")]
    Length(usize),
    /// The GID's sequence length is not 16.
    #[error("attachment GID sequence length is {0:#04x}, expected {GID_LEN:#04x}")]
    GidLength(u8),
}

/// The attachment of every sample rmw_zenoh_cpp publishes (and of every request and reply):
/// zenoh-ext serialization, without field names, of the publisher's sequence number, the
/// source timestamp and the publisher's GID.
///
/// Layout (33 bytes): sequence number as i64 little-endian; source timestamp (ns since the Unix
/// epoch) as i64 little-endian; the GID as a zenoh-ext sequence, its LEB128 length (0x10) then
/// its 16 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Attachment {
    /// Per publisher, from 1, one more per sample.
    pub sequence_number: i64,
    /// When the publisher published the sample, ns since the Unix epoch (system clock).
    pub source_timestamp_ns: i64,
    /// The publisher's GID ([`Entity::gid`]).
    ///
    /// [`Entity::gid`]: super::Entity::gid
    pub gid: Gid,
}

/// The first bytes of a 0.2.0–0.2.3 attachment: the string "sequence_number" with its LEB128
/// length.
const LEGACY_PREFIX: &[u8] = b"\x0fsequence_number";

impl Attachment {
    /// The 33 bytes of the attachment.
    #[must_use]
    pub fn to_bytes(&self) -> [u8; ATTACHMENT_LEN] {
        let mut out = [0_u8; ATTACHMENT_LEN];
        let (seq, rest) = out.split_at_mut(8);
        seq.copy_from_slice(&self.sequence_number.to_le_bytes());
        let (stamp, rest) = rest.split_at_mut(8);
        stamp.copy_from_slice(&self.source_timestamp_ns.to_le_bytes());
        let (len, gid) = rest.split_at_mut(1);
        // GID_LEN (16) fits a one-byte LEB128.
        len.copy_from_slice(&[GID_LEN as u8]);
        gid.copy_from_slice(&self.gid);
        out
    }

    /// Reads an attachment of the current format. Anything else — the field-named format of
    /// rmw_zenoh 0.2.0 to 0.2.3, truncated or padded bytes, a GID that is not 16 bytes — is an
    /// error that the caller may ignore (the sample is valid without its attachment).
    pub fn parse(bytes: &[u8]) -> Result<Self, AttachmentError> {
        if bytes.starts_with(LEGACY_PREFIX) {
            return Err(AttachmentError::Legacy);
        }
        let wrong_length = AttachmentError::Length(bytes.len());
        if bytes.len() != ATTACHMENT_LEN {
            return Err(wrong_length);
        }
        // With 33 bytes, none of these can fail; each still says so rather than panicking.
        let Some((seq, rest)) = bytes.split_first_chunk::<8>() else {
            return Err(wrong_length);
        };
        let Some((stamp, rest)) = rest.split_first_chunk::<8>() else {
            return Err(wrong_length);
        };
        let Some((&len, gid)) = rest.split_first() else {
            return Err(wrong_length);
        };
        if usize::from(len) != GID_LEN {
            return Err(AttachmentError::GidLength(len));
        }
        let Ok(gid) = Gid::try_from(gid) else {
            return Err(wrong_length);
        };
        Ok(Self {
            sequence_number: i64::from_le_bytes(*seq),
            source_timestamp_ns: i64::from_le_bytes(*stamp),
            gid,
        })
    }
}

/// A publisher's attachments, one per sample, numbered from 1 as rmw_zenoh_cpp numbers them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AttachmentSequence {
    gid: Gid,
    next: i64,
}

impl AttachmentSequence {
    /// The attachments of the publisher with GID `gid`, the first numbered 1.
    #[must_use]
    pub fn new(gid: Gid) -> Self {
        Self { gid, next: 1 }
    }

    /// The attachment of the next sample, published at `source_timestamp_ns` (ns since the
    /// Unix epoch).
    pub fn next_attachment(&mut self, source_timestamp_ns: i64) -> Attachment {
        let attachment = Attachment {
            sequence_number: self.next,
            source_timestamp_ns,
            gid: self.gid,
        };
        // i64::MAX samples are never reached (292 years at 1 GHz); wrapping avoids a panic.
        self.next = self.next.wrapping_add(1);
        attachment
    }
}
