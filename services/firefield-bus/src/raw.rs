//! The bus below the typed layer, for the tools that move recorded bytes as they are: the
//! recorder (every sample of a key expression, whatever its payload) and replay (the recorded
//! payloads put back on their keys). No service uses it: they speak typed topics.

use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

use crate::bus::{Bus, CBOR, priority_of};
use crate::error::{BusError, one_line};

/// A sample as it came: its key and the exact payload bytes (`None` for a delete).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawSample {
    pub key: String,
    pub payload: Option<Vec<u8>>,
}

/// A subscription handing every sample to a callback; it ends with [`RawSubscriber::close`]
/// (or when dropped).
pub struct RawSubscriber {
    inner: zenoh::pubsub::Subscriber<()>,
}

impl std::fmt::Debug for RawSubscriber {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RawSubscriber")
            .field("key", &self.inner.key_expr().as_str())
            .finish()
    }
}

impl RawSubscriber {
    /// The key expression subscribed.
    #[must_use]
    pub fn key(&self) -> &str {
        self.inner.key_expr().as_str()
    }

    /// Undeclares the subscription: no callback runs after this returns.
    pub async fn close(self) -> Result<(), BusError> {
        let key = self.key().to_owned();
        self.inner.undeclare().await.map_err(|e| BusError::Declare {
            what: "subscriber undeclare",
            key,
            reason: one_line(e),
        })
    }
}

/// A publisher of payloads already encoded (a recording's), at the priority of its key; a
/// full link makes it wait rather than drop: a replay loses nothing.
pub struct RawPublisher {
    key: String,
    inner: zenoh::pubsub::Publisher<'static>,
}

impl std::fmt::Debug for RawPublisher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RawPublisher")
            .field("key", &self.key)
            .finish_non_exhaustive()
    }
}

impl RawPublisher {
    /// Puts `payload` as it is, with encoding `application/cbor`.
    pub async fn put(&self, payload: Vec<u8>) -> Result<(), BusError> {
        self.inner.put(payload).await.map_err(|e| BusError::Put {
            key: self.key.clone(),
            reason: one_line(e),
        })
    }
}

impl Bus {
    /// Every sample on `key` (a key expression, wildcards allowed), handed to `callback` as it
    /// arrives, on Zenoh's thread: keep the callback short.
    pub async fn subscribe_raw(
        &self,
        key: impl Into<String>,
        callback: impl Fn(RawSample) + Send + Sync + 'static,
    ) -> Result<RawSubscriber, BusError> {
        let key = key.into();
        let inner = self
            .session()
            .declare_subscriber(key.clone())
            .callback(move |sample| {
                let payload = (sample.kind() != SampleKind::Delete)
                    .then(|| sample.payload().to_bytes().into_owned());
                callback(RawSample {
                    key: sample.key_expr().as_str().to_owned(),
                    payload,
                });
            })
            .await
            .map_err(|e| BusError::Declare {
                what: "subscriber",
                key,
                reason: one_line(e),
            })?;
        Ok(RawSubscriber { inner })
    }

    /// A [`RawPublisher`] on the concrete key `key`.
    pub async fn raw_publisher(&self, key: impl Into<String>) -> Result<RawPublisher, BusError> {
        let key = key.into();
        let inner = self
            .session()
            .declare_publisher(key.clone())
            .encoding(CBOR)
            .priority(priority_of(&key))
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(|e| BusError::Declare {
                what: "publisher",
                key: key.clone(),
                reason: one_line(e),
            })?;
        Ok(RawPublisher { key, inner })
    }
}
