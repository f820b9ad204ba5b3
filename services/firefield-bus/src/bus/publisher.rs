//! [`Publisher`]: typed puts, validated and encoded once, with the latest value kept for late
//! joiners.

#[allow(clippy::wildcard_imports)]
use super::*;

/// A message validated and encoded by [`Publisher::encode`], to put with
/// [`Publisher::put_payload`].
#[derive(Debug, Clone)]
pub struct Payload(pub(super) ZBytes);

impl Payload {
    /// Its size on the wire, bytes.
    #[must_use]
    pub fn len(&self) -> usize {
        self.0.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// A typed publisher on one key. Cheap to clone; the key is undeclared when the last clone is
/// dropped.
pub struct Publisher<T> {
    pub(super) inner: Arc<PublisherInner>,
    pub(super) _type: PhantomData<fn(&T)>,
}

pub(super) struct PublisherInner {
    pub(super) key: String,
    /// The robot segment of the key, which every message's `robot_id` must match.
    pub(super) robot: Option<RobotId>,
    pub(super) limits: Limits,
    pub(super) publisher: zenoh::pubsub::Publisher<'static>,
    /// The last payload put (or how to encode it), when the publisher keeps one for late
    /// joiners.
    pub(super) cache: Option<LatestCache>,
    pub(super) _queryable: Option<Queryable<()>>,
}

impl<T> Clone for Publisher<T> {
    fn clone(&self) -> Self {
        Self {
            inner: Arc::clone(&self.inner),
            _type: PhantomData,
        }
    }
}

impl<T> fmt::Debug for Publisher<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Publisher")
            .field("key", &self.inner.key)
            .field("latest", &self.inner.cache.is_some())
            .finish_non_exhaustive()
    }
}

impl<T: Message> Publisher<T> {
    /// The key it publishes on.
    #[must_use]
    pub fn key(&self) -> &str {
        &self.inner.key
    }

    /// Validates `msg` (against the bus [`Limits`], and its `robot_id` against the key),
    /// encodes it with the proto codec and puts it with encoding `application/cbor`; a
    /// `latest` publisher also keeps it for late joiners.
    pub async fn put(&self, msg: &T) -> Result<(), BusError> {
        let inner = &*self.inner;
        let payload = self.keep(msg)?;
        inner
            .publisher
            .put(payload)
            .await
            .map_err(|e| BusError::Put {
                key: inner.key.clone(),
                reason: one_line(e),
            })
    }

    /// Validates and encodes `msg` as [`Publisher::put`] does, for [`Publisher::put_payload`]:
    /// a message behind a lock is encoded in place (no copy of it to hold across the put).
    pub fn encode(&self, msg: &T) -> Result<Payload, BusError> {
        let inner = &*self.inner;
        encode_checked(&inner.key, inner.robot.as_ref(), &inner.limits, msg).map(Payload)
    }

    /// Puts a payload of [`Publisher::encode`]. It is not kept for late joiners: the publisher
    /// answers them as it did before (with [`Publisher::set_latest_lazy`], the current state).
    pub async fn put_payload(&self, payload: Payload) -> Result<(), BusError> {
        let inner = &*self.inner;
        inner
            .publisher
            .put(payload.0)
            .await
            .map_err(|e| BusError::Put {
                key: inner.key.clone(),
                reason: one_line(e),
            })
    }

    /// Validates and encodes `msg` as [`Publisher::put`] does and keeps it as the late-joiner
    /// answer, without putting it: the state subscribers already have another way (a grid
    /// sent as a windowed update on another key). Without `latest` it only validates.
    pub fn set_latest(&self, msg: &T) -> Result<(), BusError> {
        self.keep(msg).map(drop)
    }

    /// Keeps `latest` as the late-joiner answer, called (validated and encoded as
    /// [`Publisher::put`] does) only when a late joiner asks: for a large state that changes
    /// often and goes out as updates on another key (a grid patched in place), so that each
    /// change does not cost the encoding of the whole state. `latest` returns the current
    /// state, `None` for no answer; a state that does not validate is logged and not sent.
    /// Without `latest` on the publisher it does nothing.
    pub fn set_latest_lazy(&self, latest: impl Fn() -> Option<T> + Send + Sync + 'static)
    where
        T: 'static,
    {
        let Some(cache) = &self.inner.cache else {
            return;
        };
        let (key, robot, limits) = (
            self.inner.key.clone(),
            self.inner.robot.clone(),
            self.inner.limits,
        );
        let encode = move || {
            let msg = latest()?;
            match encode_checked(&key, robot.as_ref(), &limits, &msg) {
                Ok(payload) => Some(payload),
                Err(e) => {
                    tracing::warn!(error = %e, "latest value not served");
                    None
                }
            }
        };
        *cache.lock().unwrap_or_else(PoisonError::into_inner) =
            Some(Latest::Lazy(Arc::new(encode)));
    }

    /// The payload of `msg`, validated and encoded; kept for late joiners with `latest`.
    pub(super) fn keep(&self, msg: &T) -> Result<ZBytes, BusError> {
        let inner = &*self.inner;
        let payload = encode_checked(&inner.key, inner.robot.as_ref(), &inner.limits, msg)?;
        if let Some(cache) = &inner.cache {
            *cache.lock().unwrap_or_else(PoisonError::into_inner) =
                Some(Latest::Payload(payload.clone()));
        }
        Ok(payload)
    }

    /// Whether some subscriber currently matches the key (as far as this session knows).
    pub async fn has_subscribers(&self) -> Result<bool, BusError> {
        self.inner
            .publisher
            .matching_status()
            .await
            .map(|status| status.matching())
            .map_err(|e| self.matching_error(&e))
    }

    /// Waits until some subscriber matches the key (returns at once if one does). Wrap it in a
    /// timeout: it waits for as long as nobody subscribes.
    pub async fn wait_for_subscribers(&self) -> Result<(), BusError> {
        let listener = self
            .inner
            .publisher
            .matching_listener()
            .await
            .map_err(|e| self.matching_error(&e))?;
        loop {
            match listener.recv_async().await {
                Ok(status) if status.matching() => return Ok(()),
                Ok(_) => {}
                Err(e) => return Err(self.matching_error(&e)),
            }
        }
    }

    pub(super) fn matching_error(&self, e: &dyn fmt::Display) -> BusError {
        BusError::Declare {
            what: "matching listener",
            key: self.inner.key.clone(),
            reason: one_line(e),
        }
    }
}
