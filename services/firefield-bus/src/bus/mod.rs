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

mod publisher;
mod subscriber;

use publisher::PublisherInner;
pub use publisher::{Payload, Publisher};
pub use subscriber::Subscriber;
pub(crate) use subscriber::query_latest;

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
