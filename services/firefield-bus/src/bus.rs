//! [`Bus`]: a Zenoh session bound to one robot's keys, with typed publishers and subscribers.

use std::collections::{BTreeMap, VecDeque};
use std::fmt;
use std::marker::PhantomData;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use firefield_proto::keys::{self, Service, Topic, Typed};
use firefield_proto::msg::Stamped;
use firefield_proto::{Limits, Message, ProtoError, RobotId, codec};
use zenoh::Wait;
use zenoh::bytes::{Encoding, ZBytes};
use zenoh::handlers::{RingChannel, RingChannelHandler};
use zenoh::key_expr::KeyExpr;
use zenoh::liveliness::LivelinessToken;
use zenoh::qos::Priority;
use zenoh::query::{ConsolidationMode, Query, Queryable};
use zenoh::sample::{Sample, SampleKind};

use crate::config::BusConfig;
use crate::error::{BusError, one_line};
use crate::key_limits::KeyLimits;
use crate::limiter::WarnLimiter;

/// The Zenoh encoding of every payload the bus sends (`application/cbor`,
/// [`firefield_proto::ENCODING`]).
pub const CBOR: Encoding = Encoding::APPLICATION_CBOR;

/// A Zenoh session bound to one robot: every key it builds is `firefield/{robot_id}/...`.
///
/// Cheap to clone (the session is reference-counted); all clones share one session, which
/// closes when the last clone is dropped or when [`Bus::close`] is called on any of them.
/// Needs a multi-thread tokio runtime (Zenoh blocks in place, which a current-thread runtime
/// refuses).
#[derive(Clone)]
pub struct Bus {
    session: zenoh::Session,
    robot_id: RobotId,
    limits: Arc<KeyLimits>,
    history_timeout: Duration,
}

impl fmt::Debug for Bus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Bus")
            .field("robot_id", &self.robot_id)
            .field("zid", &self.session.zid().to_string())
            .finish_non_exhaustive()
    }
}

impl Bus {
    /// Opens a session as `cfg` says (see [`BusConfig`] for how the file and the settings
    /// combine).
    pub async fn open(cfg: &BusConfig) -> Result<Self, BusError> {
        let config = cfg.to_zenoh()?;
        let in_force = |key| {
            config
                .get_json(key)
                .map_or_else(|_| "?".to_owned(), |json| json.replace('"', ""))
        };
        let (listen, connect) = (in_force("listen/endpoints"), in_force("connect/endpoints"));
        let session = zenoh::open(config).await.map_err(|e| BusError::Open {
            listen,
            connect,
            reason: one_line(e),
        })?;
        tracing::info!(robot = %cfg.robot_id, zid = %session.zid(), "bus open");
        Ok(Self {
            session,
            robot_id: cfg.robot_id.clone(),
            limits: Arc::new(cfg.limits.clone()),
            history_timeout: cfg.history_timeout,
        })
    }

    /// How long a query for the latest values waits ([`BusConfig::history_timeout`]).
    pub(crate) fn history_timeout(&self) -> Duration {
        self.history_timeout
    }

    /// The same session, bound to another robot's keys (a fleet tool, a multi-robot demo).
    #[must_use]
    pub fn with_robot(&self, robot_id: RobotId) -> Self {
        Self {
            robot_id,
            ..self.clone()
        }
    }

    /// The robot whose keys this bus uses.
    #[must_use]
    pub fn robot_id(&self) -> &RobotId {
        &self.robot_id
    }

    /// The limits applied to decoded payloads, per topic.
    #[must_use]
    pub fn limits(&self) -> &KeyLimits {
        &self.limits
    }

    /// The underlying Zenoh session, for what the bus does not wrap.
    #[must_use]
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// The locators this session actually listens on, e.g. `tcp/127.0.0.1:40123` for a
    /// `tcp/127.0.0.1:0` listener: give one to another session's `connect`. (Listeners on an
    /// unspecified address such as `tcp/[::]:0` report the machine's non-loopback addresses.)
    pub async fn locators(&self) -> Vec<String> {
        self.session
            .info()
            .locators()
            .await
            .iter()
            .map(ToString::to_string)
            .collect()
    }

    /// A publisher of `T` on `firefield/{robot_id}/{topic}`.
    ///
    /// With `latest`, the last value put is kept and served by a queryable on the same key, so
    /// that a subscriber joining later (or any Zenoh client doing a `get` on the key) gets the
    /// current state at once. Use it for state (grids, fires, path, status, pose, config), not
    /// for events (goals, stops, operator fires), which must not be replayed.
    ///
    /// Sensor data and full grids go at a lower priority than the other messages: on a link
    /// they fill, they are the ones dropped ([`Topic::bulk`]).
    pub async fn publisher<T: Message>(
        &self,
        topic: Typed<T>,
        latest: bool,
    ) -> Result<Publisher<T>, BusError> {
        self.publisher_key(topic.key(&self.robot_id), latest).await
    }

    /// A publisher on an arbitrary concrete key (tools, tests); see [`Bus::publisher`].
    /// Messages are still checked against the robot segment of the key when it has one.
    pub async fn publisher_key<T: Message>(
        &self,
        key: impl Into<String>,
        latest: bool,
    ) -> Result<Publisher<T>, BusError> {
        let key = key.into();
        let declare_error = |what| {
            let key = key.clone();
            move |e: zenoh::Error| BusError::Declare {
                what,
                key,
                reason: one_line(e),
            }
        };
        let priority = priority_of(&key);
        let publisher = self
            .session
            .declare_publisher(key.clone())
            .encoding(CBOR)
            .priority(priority)
            .await
            .map_err(declare_error("publisher"))?;
        let (cache, queryable) = if latest {
            let cache = Arc::new(Mutex::new(None));
            let served = Arc::clone(&cache);
            let reply_key = publisher.key_expr().clone();
            let queryable = self
                .session
                .declare_queryable(key.clone())
                .callback(move |query| serve_latest(&query, &reply_key, &served))
                .await
                .map_err(declare_error("queryable"))?;
            (Some(cache), Some(queryable))
        } else {
            (None, None)
        };
        Ok(Publisher {
            inner: Arc::new(PublisherInner {
                robot: keys::parse(&key).map(|parsed| parsed.robot_id),
                limits: *self.limits.for_key(&key),
                key,
                publisher,
                cache,
                _queryable: queryable,
            }),
            _type: PhantomData,
        })
    }

    /// A subscriber of `T` on `firefield/{robot_id}/{topic}`, holding at most `capacity`
    /// samples (at least 1): when it is full, the oldest sample is dropped, which is right for
    /// state topics (give events a capacity that covers a burst).
    ///
    /// Before returning, it asks (a Zenoh `get`, bounded by
    /// [`BusConfig::history_timeout`]) for the latest value kept by `latest` publishers, so a
    /// late joiner's first [`Subscriber::recv`] returns the current state.
    pub async fn subscribe<T: Message>(
        &self,
        topic: Typed<T>,
        capacity: usize,
    ) -> Result<Subscriber<T>, BusError> {
        self.subscribe_key(topic.key(&self.robot_id), capacity)
            .await
    }

    /// Like [`Bus::subscribe`], for every robot: `firefield/*/{topic}`. Each message's
    /// `robot_id` says which robot it is about (and matches its key).
    pub async fn subscribe_fleet<T: Message>(
        &self,
        topic: Typed<T>,
        capacity: usize,
    ) -> Result<Subscriber<T>, BusError> {
        self.subscribe_key(topic.fleet_key(), capacity).await
    }

    /// Like [`Bus::subscribe`], on an arbitrary key expression (wildcards allowed).
    pub async fn subscribe_key<T: Message>(
        &self,
        key: impl Into<String>,
        capacity: usize,
    ) -> Result<Subscriber<T>, BusError> {
        let key = key.into();
        let capacity = capacity.max(1);
        let inner = self
            .session
            .declare_subscriber(key.clone())
            .with(RingChannel::new(capacity))
            .await
            .map_err(|e| BusError::Declare {
                what: "subscriber",
                key: key.clone(),
                reason: one_line(e),
            })?;
        let mut subscriber = Subscriber {
            key,
            capacity,
            limits: Arc::clone(&self.limits),
            inner,
            history: VecDeque::new(),
            dropped: 0,
            warnings: WarnLimiter::default(),
            _type: PhantomData,
        };
        // Declared first, asked second: a value put in between arrives live, so none is lost.
        subscriber
            .fetch_history(&self.session, self.history_timeout)
            .await;
        Ok(subscriber)
    }

    /// Declares the liveliness token `firefield/{robot_id}/alive/{service}`; it vanishes when
    /// the token is dropped or undeclared, or when the session closes or loses its link.
    pub async fn alive(&self, service: Service) -> Result<AliveToken, BusError> {
        let key = keys::alive(&self.robot_id, service);
        let token = self
            .session
            .liveliness()
            .declare_token(key.clone())
            .await
            .map_err(|e| BusError::Declare {
                what: "liveliness token",
                key: key.clone(),
                reason: one_line(e),
            })?;
        Ok(AliveToken { key, _token: token })
    }

    /// Closes the session (for every clone): its publishers, subscribers and tokens are
    /// undeclared. A failure is logged, since nothing is left to do about it.
    pub async fn close(self) {
        if let Err(e) = self.session.close().await {
            tracing::warn!(error = %one_line(e), "closing the zenoh session failed");
        }
    }
}

/// A publisher's late-joiner answer.
#[derive(Clone)]
enum Latest {
    /// Encoded when it was kept.
    Payload(ZBytes),
    /// Encoded when asked for (see [`Publisher::set_latest_lazy`]); `None` when there is
    /// nothing to answer.
    Lazy(Arc<dyn Fn() -> Option<ZBytes> + Send + Sync>),
}

/// The late-joiner answer of a `latest` publisher.
type LatestCache = Arc<Mutex<Option<Latest>>>;

/// Replies to a history query with the cached latest value, if any.
fn serve_latest(query: &Query, key: &KeyExpr<'static>, cache: &Mutex<Option<Latest>>) {
    // Out of the lock before a lazy answer is encoded.
    let latest = cache.lock().unwrap_or_else(PoisonError::into_inner).clone();
    let payload = match latest {
        Some(Latest::Payload(payload)) => payload,
        Some(Latest::Lazy(encode)) => match encode() {
            Some(payload) => payload,
            None => return,
        },
        None => return, // Nothing published yet: no reply, the query completes empty.
    };
    if let Err(e) = query.reply(key.clone(), payload).encoding(CBOR).wait() {
        tracing::warn!(key = %key, error = %one_line(e), "cannot serve the latest value");
    }
}

/// `msg` validated against `limits` (and its `robot_id` against the key's `robot`) and encoded
/// with the proto codec.
fn encode_checked<T: Message>(
    key: &str,
    robot: Option<&RobotId>,
    limits: &Limits,
    msg: &T,
) -> Result<ZBytes, BusError> {
    let invalid = |source| BusError::Invalid {
        key: key.to_owned(),
        source,
    };
    msg.validate_with(limits).map_err(invalid)?;
    if let Some(robot) = robot {
        check_robot(robot, msg.robot_id()).map_err(invalid)?;
    }
    Ok(ZBytes::from(codec::encode(msg).map_err(invalid)?))
}

/// A message validated and encoded by [`Publisher::encode`], to put with
/// [`Publisher::put_payload`].
#[derive(Debug, Clone)]
pub struct Payload(ZBytes);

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
    inner: Arc<PublisherInner>,
    _type: PhantomData<fn(&T)>,
}

struct PublisherInner {
    key: String,
    /// The robot segment of the key, which every message's `robot_id` must match.
    robot: Option<RobotId>,
    limits: Limits,
    publisher: zenoh::pubsub::Publisher<'static>,
    /// The last payload put (or how to encode it), when the publisher keeps one for late
    /// joiners.
    cache: Option<LatestCache>,
    _queryable: Option<Queryable<()>>,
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
    fn keep(&self, msg: &T) -> Result<ZBytes, BusError> {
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

    fn matching_error(&self, e: &dyn fmt::Display) -> BusError {
        BusError::Declare {
            what: "matching listener",
            key: self.inner.key.clone(),
            reason: one_line(e),
        }
    }
}

/// A typed, bounded subscriber.
///
/// Payloads that do not decode as a valid `T` (not CBOR, another message type, NaN, sizes
/// over the [`Limits`] of the sample's key (see [`KeyLimits`]), a `robot_id` other than the key's) are dropped: [`Subscriber::dropped`]
/// counts them, and a warning naming the key and the reason is logged, at most once per key
/// per second. Delete samples are ignored.
pub struct Subscriber<T> {
    key: String,
    capacity: usize,
    limits: Arc<KeyLimits>,
    inner: zenoh::pubsub::Subscriber<RingChannelHandler<Sample>>,
    /// Latest values obtained at declaration, delivered before the live samples.
    history: VecDeque<T>,
    dropped: u64,
    warnings: WarnLimiter,
    _type: PhantomData<fn() -> T>,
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

    fn accept(&mut self, sample: &Sample) -> Option<T> {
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
    async fn fetch_history(&mut self, session: &zenoh::Session, timeout: Duration) {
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

/// The Zenoh priority of the messages on `key` (concrete or a fleet's `firefield/*/...`): bulk
/// (large, superseded: [`Topic::bulk`]) below everything else, so that a link it fills still
/// carries the small messages that hold state. A key of no known topic (a tool's) goes at the
/// default priority.
pub(crate) fn priority_of(key: &str) -> Priority {
    let mut segments = key.rsplit('/');
    let (Some(name), Some(group)) = (segments.next(), segments.next()) else {
        return Priority::DEFAULT;
    };
    if key.starts_with(keys::ROOT) && Topic::from_parts(group, name).is_some_and(Topic::bulk) {
        Priority::DataLow
    } else {
        Priority::DEFAULT
    }
}

/// Decodes and validates one payload received on `key`.
fn decode_for_key<T: Message>(key: &str, bytes: &[u8], limits: &Limits) -> Result<T, ProtoError> {
    let msg: T = codec::decode_with_limits(bytes, limits)?;
    if let Some(parsed) = keys::parse(key) {
        check_robot(&parsed.robot_id, msg.robot_id())?;
    }
    Ok(msg)
}

fn check_robot(key_robot: &RobotId, msg_robot: &str) -> Result<(), ProtoError> {
    if key_robot.as_str() == msg_robot {
        Ok(())
    } else {
        Err(ProtoError::Invalid {
            field: "robot_id".to_owned(),
            reason: format!(
                "is {msg_robot:?} but the key belongs to robot {:?}",
                key_robot.as_str()
            ),
        })
    }
}

/// A liveliness token, `firefield/{robot_id}/alive/{service}`: alive while this value is.
pub struct AliveToken {
    key: String,
    _token: LivelinessToken,
}

impl fmt::Debug for AliveToken {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("AliveToken")
            .field("key", &self.key)
            .finish_non_exhaustive()
    }
}

impl AliveToken {
    /// The token's key.
    #[must_use]
    pub fn key(&self) -> &str {
        &self.key
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Services spawn their loops: every future of the API must be `Send`.
    #[test]
    fn futures_are_send() {
        use firefield_proto::msg::Pose;
        fn send<T: Send>(_: &T) {}
        #[allow(dead_code)]
        fn check(
            cfg: &BusConfig,
            bus: &Bus,
            publisher: &Publisher<Pose>,
            subscriber: &mut Subscriber<Pose>,
            pose: &Pose,
        ) {
            send(&Bus::open(cfg));
            send(&bus.publisher(keys::topic::POSE, true));
            send(&bus.subscribe(keys::topic::POSE, 1));
            send(&bus.alive(Service::Sim));
            send(&bus.locators());
            send(&publisher.put(pose));
            send(&publisher.wait_for_subscribers());
            send(&subscriber.recv());
            send(&bus.clone().close());
        }
        fn sync<T: Send + Sync>() {}
        sync::<Bus>();
        sync::<Publisher<Pose>>();
        sync::<Subscriber<Pose>>();
        sync::<AliveToken>();
    }

    #[test]
    fn the_zenoh_encoding_is_the_proto_one() {
        assert_eq!(CBOR.to_string(), firefield_proto::ENCODING);
    }

    #[test]
    fn messages_must_name_the_robot_of_their_key() {
        use firefield_proto::msg::{Header, Pose};
        let spot = RobotId::new("spot1").unwrap();
        let other = RobotId::new("spot2").unwrap();
        let pose = Pose::new(Header::map(1, &other), 1.0, 2.0, 0.0, 0.0);
        let bytes = codec::encode(&pose).unwrap();
        let e = decode_for_key::<Pose>(&keys::pose(&spot), &bytes, &Limits::DEFAULT)
            .unwrap_err()
            .to_string();
        assert!(e.contains("robot_id") && e.contains("spot2"), "{e}");
        let back: Pose = decode_for_key(&keys::pose(&other), &bytes, &Limits::DEFAULT).unwrap();
        assert_eq!(back, pose);
    }
}
