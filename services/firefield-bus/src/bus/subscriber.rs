//! [`Subscriber`]: typed samples, decoded and checked against their key, with the latest values
//! of late-joined state topics fetched first.

#[allow(clippy::wildcard_imports)]
use super::*;

/// A typed, bounded subscriber.
///
/// Payloads that do not decode as a valid `T` (not CBOR, another message type, NaN, sizes
/// over the [`Limits`] of the sample's key (see [`KeyLimits`]), a `robot_id` other than the key's) are dropped: [`Subscriber::dropped`]
/// counts them, and a warning naming the key and the reason is logged, at most once per key
/// per second. Delete samples are ignored.
pub struct Subscriber<T> {
    pub(super) key: String,
    pub(super) capacity: usize,
    pub(super) limits: Arc<KeyLimits>,
    pub(super) inner: zenoh::pubsub::Subscriber<RingChannelHandler<Sample>>,
    /// Latest values obtained at declaration, delivered before the live samples.
    pub(super) history: VecDeque<T>,
    pub(super) dropped: u64,
    pub(super) warnings: WarnLimiter,
    pub(super) _type: PhantomData<fn() -> T>,
}

impl<T> fmt::Debug for Subscriber<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Subscriber")
            .field("key", &self.key)
            .field("capacity", &self.capacity)
            .field("dropped", &self.dropped)
            .finish_non_exhaustive()
    }
}

impl<T: Message> Subscriber<T> {
    /// The key expression it subscribes to.
    #[must_use]
    pub fn key(&self) -> &str {
        &self.key
    }

    /// Invalid payloads dropped so far.
    #[must_use]
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// The next valid message; `None` once the session is closed.
    ///
    /// Cancel-safe: a `recv` abandoned in a `select!` loses nothing.
    pub async fn recv(&mut self) -> Option<T> {
        // Zenoh's channel does not take part in tokio's cooperative scheduling: a service
        // whose inputs are always waiting would never give its worker thread to the others.
        // The budget is spent before anything is taken, so a recv dropped here loses nothing.
        tokio::task::coop::consume_budget().await;
        if let Some(msg) = self.history.pop_front() {
            return Some(msg);
        }
        loop {
            let sample = self.inner.recv_async().await.ok()?;
            if let Some(msg) = self.accept(&sample) {
                return Some(msg);
            }
        }
    }

    /// The next valid message if one is already there.
    pub fn try_recv(&mut self) -> Option<T> {
        if let Some(msg) = self.history.pop_front() {
            return Some(msg);
        }
        while let Ok(Some(sample)) = self.inner.try_recv() {
            if let Some(msg) = self.accept(&sample) {
                return Some(msg);
            }
        }
        None
    }

    /// The newest message already there, skipping older ones (`None` if there is none).
    pub fn try_recv_latest(&mut self) -> Option<T> {
        let mut latest = None;
        while let Some(msg) = self.try_recv() {
            latest = Some(msg);
        }
        latest
    }

    pub(super) fn accept(&mut self, sample: &Sample) -> Option<T> {
        let key = sample.key_expr().as_str();
        if sample.kind() == SampleKind::Delete {
            tracing::debug!(key, "ignoring a delete sample");
            return None;
        }
        match decode_for_key(key, &sample.payload().to_bytes(), self.limits.for_key(key)) {
            Ok(msg) => Some(msg),
            Err(reason) => {
                self.dropped += 1;
                if let Some(suppressed) = self.warnings.admit(key, Instant::now()) {
                    tracing::warn!(
                        key,
                        dropped = self.dropped,
                        suppressed,
                        "dropped an invalid payload: {reason}"
                    );
                }
                None
            }
        }
    }

    /// Asks the `latest` publishers for their current value; keeps, per key, the newest by
    /// `stamp_ns` (several publishers may answer for one key).
    pub(super) async fn fetch_history(&mut self, session: &zenoh::Session, timeout: Duration) {
        let values = self.fetch_latest(session, &self.key.clone(), timeout).await;
        let skip = values.len().saturating_sub(self.capacity);
        self.history.extend(values.into_iter().skip(skip));
    }

    /// The current values the `latest` publishers of `key` (this subscriber's key or one it
    /// covers) answer with: per key, the newest by `stamp_ns`, in the order of their stamps.
    /// Payloads are checked as live samples are.
    pub(crate) async fn fetch_latest(
        &mut self,
        session: &zenoh::Session,
        key: &str,
        timeout: Duration,
    ) -> Vec<T> {
        let samples = query_latest(session.clone(), key.to_owned(), timeout).await;
        self.accept_latest(&samples)
    }

    /// The valid messages of `samples` (the answers of [`query_latest`]): per key, the newest by
    /// `stamp_ns`, in the order of their stamps.
    pub(crate) fn accept_latest(&mut self, samples: &[Sample]) -> Vec<T> {
        let mut newest: BTreeMap<String, T> = BTreeMap::new();
        for sample in samples {
            if let Some(msg) = self.accept(sample) {
                let key = sample.key_expr().as_str().to_owned();
                let newer = newest
                    .get(&key)
                    .is_none_or(|kept| kept.stamp_ns() <= msg.stamp_ns());
                if newer {
                    newest.insert(key, msg);
                }
            }
        }
        let mut values: Vec<T> = newest.into_values().collect();
        values.sort_by_key(Stamped::stamp_ns);
        values
    }
}

/// Asks the `latest` publishers of `key` for their current value (a Zenoh `get`, bounded by
/// `timeout`); the samples they answer with, not yet decoded. Owns what it needs, so that it can
/// run as a task of its own.
pub(crate) async fn query_latest(
    session: zenoh::Session,
    key: String,
    timeout: Duration,
) -> Vec<Sample> {
    let replies = match session
        .get(key.clone())
        // The replies go at the query's priority: a full grid's below the small messages.
        .priority(priority_of(&key))
        .consolidation(ConsolidationMode::None)
        .timeout(timeout)
        .await
    {
        Ok(replies) => replies,
        Err(e) => {
            tracing::warn!(key, error = %one_line(e), "cannot ask for the latest value");
            return Vec::new();
        }
    };
    // Zenoh ends the reply stream at its own timeout; this deadline only guards against a
    // stream that would never end.
    let deadline = tokio::time::Instant::now() + timeout + Duration::from_secs(1);
    let mut samples = Vec::new();
    loop {
        let reply = match tokio::time::timeout_at(deadline, replies.recv_async()).await {
            Ok(Ok(reply)) => reply,
            Ok(Err(_)) => break, // every replier has answered
            Err(_) => {
                tracing::debug!(key, "history query outlived its timeout");
                break;
            }
        };
        match reply.into_result() {
            Ok(sample) => samples.push(sample),
            Err(e) => tracing::debug!(
                key,
                reason = %one_line(String::from_utf8_lossy(&e.payload().to_bytes())),
                "history query got an error reply"
            ),
        }
    }
    samples
}
