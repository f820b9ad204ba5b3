//! The ROS 2 face of the bus: firefield's services as rmw_zenoh_cpp participants on the same
//! Zenoh session (docs/ros2.md). A [`RosNode`] declares its node token; its publishers and
//! subscriptions declare theirs, so `ros2 node list`, `ros2 topic list` and RViz2 see them.
//! Publishers are zenoh-ext advanced publishers as rmw_zenoh declares them (a cache and
//! publisher detection for TRANSIENT_LOCAL, so a late RViz2 gets the map), and every sample
//! carries rmw_zenoh's attachment. Subscriptions take any type hash (`*`: older distributions
//! send `TypeHashNotSupported`) and samples with or without an attachment (bag players and
//! bridges drop it).

use std::collections::BTreeMap;
use std::fmt;
use std::marker::PhantomData;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use firefield_ros2::msg::{self, RosMessage};
use firefield_ros2::rmw::{self, Attachment, Durability, EntityKind, Gid, Qos, Reliability};
use zenoh::handlers::{RingChannel, RingChannelHandler};
use zenoh::liveliness::LivelinessToken;
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};
use zenoh_ext::{
    AdvancedPublisher, AdvancedPublisherBuilderExt, AdvancedSubscriber,
    AdvancedSubscriberBuilderExt, CacheConfig, HistoryConfig, MissDetectionConfig, RecoveryConfig,
};

use crate::bus::Bus;
use crate::error::{BusError, one_line};
use crate::limiter::WarnLimiter;

/// Entity ids, unique within the process (rmw_zenoh's are unique within a session; one
/// process-wide counter is unique within each of its sessions too).
static NEXT_ENTITY_ID: AtomicU64 = AtomicU64::new(0);

fn next_entity_id() -> u64 {
    NEXT_ENTITY_ID.fetch_add(1, Ordering::Relaxed)
}

/// The period of the heartbeats a RELIABLE + TRANSIENT_LOCAL publisher sends so that
/// subscriptions detect a lost sample and fetch it from its cache (rmw_zenoh's value).
const SAMPLE_MISS_HEARTBEAT: std::time::Duration = std::time::Duration::from_millis(500);

/// A ROS 2 node on the bus's session: its liveliness token lives as long as it does.
pub struct RosNode {
    session: zenoh::Session,
    node: rmw::NodeName,
    _token: LivelinessToken,
}

impl fmt::Debug for RosNode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("RosNode")
            .field("token", &self.node.token())
            .finish_non_exhaustive()
    }
}

impl Bus {
    /// Declares the ROS 2 node `namespace`/`name` in `domain` (its `NN` liveliness token).
    pub async fn ros2_node(
        &self,
        domain: u32,
        namespace: &str,
        name: &str,
    ) -> Result<RosNode, BusError> {
        let session = self.session().clone();
        let node = rmw::NodeName::new(
            domain,
            &session.zid().to_string(),
            next_entity_id(),
            "/",
            namespace,
            name,
        )
        .map_err(|e| BusError::Declare {
            what: "ROS 2 node",
            key: format!("{namespace}/{name}"),
            reason: e.to_string(),
        })?;
        let token = declare_token(&session, node.token()).await?;
        Ok(RosNode {
            session,
            node,
            _token: token,
        })
    }
}

async fn declare_token(session: &zenoh::Session, key: &str) -> Result<LivelinessToken, BusError> {
    session
        .liveliness()
        .declare_token(key.to_owned())
        .await
        .map_err(|e| BusError::Declare {
            what: "liveliness token",
            key: key.to_owned(),
            reason: one_line(e),
        })
}

impl RosNode {
    /// The node's liveliness key expression.
    #[must_use]
    pub fn token(&self) -> &str {
        self.node.token()
    }

    /// The node's domain.
    #[must_use]
    pub fn domain(&self) -> u32 {
        self.node.domain()
    }

    fn entity<M: RosMessage>(
        &self,
        kind: EntityKind,
        topic: &str,
        qos: Qos,
    ) -> Result<rmw::Entity, BusError> {
        let dds_type = msg::dds_type_name(M::NAME).ok_or_else(|| BusError::Declare {
            what: "ROS 2 entity",
            key: topic.to_owned(),
            reason: format!("{} is not a ROS message type name", M::NAME),
        })?;
        rmw::Entity::new(
            &self.node,
            kind,
            next_entity_id(),
            topic,
            &dds_type,
            &msg::type_hash::<M>(),
            qos,
        )
        .map_err(|e| BusError::Declare {
            what: "ROS 2 entity",
            key: topic.to_owned(),
            reason: e.to_string(),
        })
    }

    /// A publisher of `M` on `topic` (an absolute ROS name) with `qos`.
    pub async fn publisher<M: RosMessage>(
        &self,
        topic: &str,
        qos: Qos,
    ) -> Result<RosPublisher<M>, BusError> {
        let entity = self.entity::<M>(EntityKind::Publisher, topic, qos)?;
        let qos = entity.qos();
        let key = entity.topic_key();
        let declare_error = |e: zenoh::Error| BusError::Declare {
            what: "publisher",
            key: key.clone(),
            reason: one_line(e),
        };
        let mut builder = self
            .session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Drop)
            .reliability(zenoh_reliability(qos))
            .advanced();
        if qos.durability == Durability::TransientLocal {
            builder = builder
                .cache(CacheConfig::default().max_samples(depth(qos)))
                .publisher_detection();
            if qos.reliability == Reliability::Reliable {
                builder = builder.sample_miss_detection(
                    MissDetectionConfig::default().sporadic_heartbeat(SAMPLE_MISS_HEARTBEAT),
                );
            }
        }
        let inner = builder.await.map_err(declare_error)?;
        let token = declare_token(&self.session, entity.token()).await?;
        Ok(RosPublisher {
            gid: entity.gid(),
            inner,
            _token: token,
            key,
            sequence: AtomicI64::new(1),
            _type: PhantomData,
        })
    }

    /// A subscription to `M` on `topic` with `qos`, of any type hash, keeping the newest
    /// `capacity` samples. A TRANSIENT_LOCAL one asks the publishers' caches for their history
    /// (late publishers included), as rmw_zenoh's does.
    pub async fn subscriber<M: RosMessage>(
        &self,
        topic: &str,
        qos: Qos,
        capacity: usize,
    ) -> Result<RosSubscriber<M>, BusError> {
        let entity = self.entity::<M>(EntityKind::Subscription, topic, qos)?;
        let qos = entity.qos();
        let key =
            rmw::topic_key_any_hash(self.node.domain(), topic, entity.dds_type()).map_err(|e| {
                BusError::Declare {
                    what: "subscriber",
                    key: topic.to_owned(),
                    reason: e.to_string(),
                }
            })?;
        let declare_error = |e: zenoh::Error| BusError::Declare {
            what: "subscriber",
            key: key.clone(),
            reason: one_line(e),
        };
        let capacity = capacity.max(1);
        let inner = if qos.durability == Durability::TransientLocal {
            let mut builder = self
                .session
                .declare_subscriber(key.clone())
                .with(RingChannel::new(capacity))
                .advanced()
                .subscriber_detection()
                .history(
                    HistoryConfig::default()
                        .detect_late_publishers()
                        .max_samples(depth(qos)),
                );
            if qos.reliability == Reliability::Reliable {
                builder = builder.recovery(RecoveryConfig::default().heartbeat());
            }
            Inner::Advanced(builder.await.map_err(declare_error)?)
        } else {
            Inner::Plain(
                self.session
                    .declare_subscriber(key.clone())
                    .with(RingChannel::new(capacity))
                    .await
                    .map_err(declare_error)?,
            )
        };
        let token = declare_token(&self.session, entity.token()).await?;
        Ok(RosSubscriber {
            inner,
            _token: token,
            key,
            dropped: BTreeMap::new(),
            warnings: WarnLimiter::default(),
            _type: PhantomData,
        })
    }
}

/// A ROS 2 publisher: CDR payloads with rmw_zenoh's attachment (sequence number from 1, the
/// source timestamp, the publisher's GID).
pub struct RosPublisher<M> {
    inner: AdvancedPublisher<'static>,
    _token: LivelinessToken,
    key: String,
    gid: Gid,
    sequence: AtomicI64,
    _type: PhantomData<fn(M)>,
}

impl<M> fmt::Debug for RosPublisher<M> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("RosPublisher")
            .field("key", &self.key)
            .finish_non_exhaustive()
    }
}

impl<M: RosMessage> RosPublisher<M> {
    /// The data key expression.
    #[must_use]
    pub fn key(&self) -> &str {
        &self.key
    }

    /// The publisher's GID (what a subscriber's `publisher_gid` shows).
    #[must_use]
    pub fn gid(&self) -> Gid {
        self.gid
    }

    /// Publishes `msg`.
    pub async fn put(&self, msg: &M) -> Result<(), BusError> {
        let payload = msg::encode(msg).map_err(|e| BusError::Put {
            key: self.key.clone(),
            reason: e.to_string(),
        })?;
        let attachment = Attachment {
            sequence_number: self.sequence.fetch_add(1, Ordering::Relaxed),
            source_timestamp_ns: system_time_ns(),
            gid: self.gid,
        };
        self.inner
            .put(payload)
            .attachment(attachment.to_bytes())
            .await
            .map_err(|e| BusError::Put {
                key: self.key.clone(),
                reason: one_line(e),
            })
    }
}

fn zenoh_reliability(qos: Qos) -> zenoh::qos::Reliability {
    match qos.reliability {
        Reliability::BestEffort => zenoh::qos::Reliability::BestEffort,
        _ => zenoh::qos::Reliability::Reliable,
    }
}

/// The cache or history depth of `qos` (keep-all keeps what keep-last's default would).
fn depth(qos: Qos) -> usize {
    usize::try_from(qos.depth.max(1)).unwrap_or(usize::MAX)
}

fn system_time_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
}

enum Inner {
    Plain(zenoh::pubsub::Subscriber<RingChannelHandler<Sample>>),
    Advanced(AdvancedSubscriber<RingChannelHandler<Sample>>),
}

impl Inner {
    async fn recv(&self) -> Option<Sample> {
        match self {
            Self::Plain(s) => s.recv_async().await.ok(),
            Self::Advanced(s) => s.handler().recv_async().await.ok(),
        }
    }

    fn try_recv(&self) -> Option<Sample> {
        match self {
            Self::Plain(s) => s.try_recv().ok().flatten(),
            Self::Advanced(s) => s.handler().try_recv().ok().flatten(),
        }
    }
}

/// A message received on a ROS 2 subscription.
#[derive(Debug, Clone, PartialEq)]
pub struct Received<M> {
    /// The decoded message.
    pub msg: M,
    /// The data key it came on (its type hash says which distribution sent it).
    pub key: String,
    /// rmw_zenoh's attachment, when the sample had a valid one.
    pub attachment: Option<Attachment>,
}

/// A ROS 2 subscription. Payloads that do not decode are dropped, counted per reason
/// ([`RosSubscriber::dropped`]) and logged at most once a second per key.
pub struct RosSubscriber<M> {
    inner: Inner,
    _token: LivelinessToken,
    key: String,
    dropped: BTreeMap<String, u64>,
    warnings: WarnLimiter,
    _type: PhantomData<fn() -> M>,
}

impl<M> fmt::Debug for RosSubscriber<M> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("RosSubscriber")
            .field("key", &self.key)
            .field("dropped", &self.dropped)
            .finish_non_exhaustive()
    }
}

impl<M: RosMessage> RosSubscriber<M> {
    /// The key expression subscribed (any type hash).
    #[must_use]
    pub fn key(&self) -> &str {
        &self.key
    }

    /// Samples dropped so far, per reason.
    #[must_use]
    pub fn dropped(&self) -> &BTreeMap<String, u64> {
        &self.dropped
    }

    /// Samples dropped so far, all reasons.
    #[must_use]
    pub fn dropped_total(&self) -> u64 {
        self.dropped.values().sum()
    }

    /// The next message that decodes; `None` once the session is closed. Cancel-safe.
    pub async fn recv(&mut self) -> Option<Received<M>> {
        tokio::task::coop::consume_budget().await;
        loop {
            let sample = self.inner.recv().await?;
            if let Some(received) = self.accept(&sample) {
                return Some(received);
            }
        }
    }

    /// The next message that decodes, if one is already there.
    pub fn try_recv(&mut self) -> Option<Received<M>> {
        while let Some(sample) = self.inner.try_recv() {
            if let Some(received) = self.accept(&sample) {
                return Some(received);
            }
        }
        None
    }

    fn accept(&mut self, sample: &Sample) -> Option<Received<M>> {
        let key = sample.key_expr().as_str().to_owned();
        if sample.kind() == SampleKind::Delete {
            return None;
        }
        match msg::decode::<M>(&sample.payload().to_bytes()) {
            Ok(msg) => {
                let attachment = sample
                    .attachment()
                    .and_then(|a| Attachment::parse(&a.to_bytes()).ok());
                Some(Received {
                    msg,
                    key,
                    attachment,
                })
            }
            Err(e) => {
                self.drop_sample(&key, "undecodable CDR", &e.to_string());
                None
            }
        }
    }

    /// Counts and logs a sample dropped for `reason` (also used by the adapters for messages
    /// that decode but cannot be used: a wrong encoding, fields that lie).
    pub fn drop_sample(&mut self, key: &str, reason: &str, detail: &str) {
        *self.dropped.entry(reason.to_owned()).or_default() += 1;
        if let Some(suppressed) = self.warnings.admit(key, Instant::now()) {
            tracing::warn!(key, reason, suppressed, "dropped a ROS 2 message: {detail}");
        }
    }
}
