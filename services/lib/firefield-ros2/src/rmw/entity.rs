//! Nodes and entities in the ROS graph, their liveliness tokens, and tokens read back.

use std::fmt;

use super::names::{
    check_dds_type, check_full_name, check_node_name, check_type_hash, check_zid, strip_slashes,
};
use super::{ADMIN_SPACE, Gid, Qos, RmwError, demangle, gid_of, mangle};

/// A node in the ROS graph as rmw_zenoh_cpp names it, validated on construction, with its
/// liveliness token.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct NodeName {
    domain: u32,
    zid: String,
    node_id: u64,
    enclave: String,
    namespace: String,
    name: String,
    token: String,
}

impl NodeName {
    /// A node of session `zid` (as zenoh's `ZenohId` `Display` prints it) in ROS domain
    /// `domain`. `node_id` is unique in the session (rmw_zenoh_cpp draws node and entity ids
    /// from one counter per context); `enclave` and `namespace` are fully qualified ("/" for
    /// the defaults); `name` is a plain node name.
    pub fn new(
        domain: u32,
        zid: &str,
        node_id: u64,
        enclave: &str,
        namespace: &str,
        name: &str,
    ) -> Result<Self, RmwError> {
        check_zid(zid)?;
        check_full_name("enclave", enclave, true)?;
        check_full_name("namespace", namespace, true)?;
        check_node_name(name)?;
        let token = format!(
            "{ADMIN_SPACE}/{domain}/{zid}/{node_id}/{node_id}/NN/{}/{}/{}",
            mangle(enclave),
            mangle(namespace),
            mangle(name)
        );
        Ok(Self {
            domain,
            zid: zid.to_owned(),
            node_id,
            enclave: enclave.to_owned(),
            namespace: namespace.to_owned(),
            name: name.to_owned(),
            token,
        })
    }

    /// The node's liveliness token, e.g. `@ros2_lv/0/<zid>/3/3/NN/%/%spot1/firefield`.
    #[must_use]
    pub fn token(&self) -> &str {
        &self.token
    }

    /// The node's GID ([`gid_of`] its token).
    #[must_use]
    pub fn gid(&self) -> Gid {
        gid_of(&self.token)
    }

    /// The ROS domain.
    #[must_use]
    pub fn domain(&self) -> u32 {
        self.domain
    }

    /// The Zenoh session id.
    #[must_use]
    pub fn zid(&self) -> &str {
        &self.zid
    }

    /// The node id in its session.
    #[must_use]
    pub fn node_id(&self) -> u64 {
        self.node_id
    }

    /// The security enclave ("/" by default).
    #[must_use]
    pub fn enclave(&self) -> &str {
        &self.enclave
    }

    /// The namespace ("/" for the root).
    #[must_use]
    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    /// The node name.
    #[must_use]
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The fully qualified node name, e.g. "/spot1/firefield" or "/firefield".
    #[must_use]
    pub fn fully_qualified(&self) -> String {
        if self.namespace == "/" {
            format!("/{}", self.name)
        } else {
            format!("{}/{}", self.namespace, self.name)
        }
    }
}

/// What an entity token declares (the kind chunk after the ids).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EntityKind {
    /// `MP`: a publisher.
    Publisher,
    /// `MS`: a subscription.
    Subscription,
    /// `SS`: a service server.
    Service,
    /// `SC`: a service client.
    Client,
}

impl EntityKind {
    /// The kind chunk of the token.
    #[must_use]
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::Publisher => "MP",
            Self::Subscription => "MS",
            Self::Service => "SS",
            Self::Client => "SC",
        }
    }

    fn from_chunk(s: &str) -> Option<Self> {
        match s {
            "MP" => Some(Self::Publisher),
            "MS" => Some(Self::Subscription),
            "SS" => Some(Self::Service),
            "SC" => Some(Self::Client),
            _ => None,
        }
    }
}

impl fmt::Display for EntityKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A publisher, subscription, service or client of a node, validated on construction, with its
/// liveliness token and GID.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Entity {
    node: NodeName,
    kind: EntityKind,
    id: u64,
    topic: String,
    dds_type: String,
    type_hash: String,
    qos: Qos,
    token: String,
}

impl Entity {
    /// An entity of `node` on the fully qualified `topic` (the service name for services and
    /// clients), of DDS type `dds_type` (e.g. `nav_msgs::msg::dds_::OccupancyGrid_`) whose
    /// stringified type hash is `type_hash` (`RIHS01_` and 64 hexadecimal digits).
    /// `entity_id` is unique in the session. The QoS is [`Qos::adapted`] as rmw_zenoh_cpp
    /// adapts it.
    pub fn new(
        node: &NodeName,
        kind: EntityKind,
        entity_id: u64,
        topic: &str,
        dds_type: &str,
        type_hash: &str,
        qos: Qos,
    ) -> Result<Self, RmwError> {
        let what = match kind {
            EntityKind::Publisher | EntityKind::Subscription => "topic name",
            EntityKind::Service | EntityKind::Client => "service name",
        };
        check_full_name(what, topic, false)?;
        check_dds_type(dds_type)?;
        check_type_hash(type_hash)?;
        let qos = qos.adapted();
        let token = format!(
            "{ADMIN_SPACE}/{}/{}/{}/{entity_id}/{kind}/{}/{}/{}/{}/{}/{}/{}",
            node.domain,
            node.zid,
            node.node_id,
            mangle(&node.enclave),
            mangle(&node.namespace),
            mangle(&node.name),
            mangle(topic),
            mangle(dds_type),
            mangle(type_hash),
            qos.to_keyexpr()
        );
        Ok(Self {
            node: node.clone(),
            kind,
            id: entity_id,
            topic: topic.to_owned(),
            dds_type: dds_type.to_owned(),
            type_hash: type_hash.to_owned(),
            qos,
            token,
        })
    }

    /// The entity's liveliness token.
    #[must_use]
    pub fn token(&self) -> &str {
        &self.token
    }

    /// The entity's GID ([`gid_of`] its token): what subscribers see as the publisher GID of
    /// its samples.
    #[must_use]
    pub fn gid(&self) -> Gid {
        gid_of(&self.token)
    }

    /// The data key expression of the entity's topic ([`topic_key`]).
    ///
    /// [`topic_key`]: super::topic_key
    #[must_use]
    pub fn topic_key(&self) -> String {
        format!(
            "{}/{}/{}/{}",
            self.node.domain,
            strip_slashes(&self.topic),
            self.dds_type,
            self.type_hash
        )
    }

    /// The node the entity belongs to.
    #[must_use]
    pub fn node(&self) -> &NodeName {
        &self.node
    }

    /// The kind of entity.
    #[must_use]
    pub fn kind(&self) -> EntityKind {
        self.kind
    }

    /// The entity id in its session.
    #[must_use]
    pub fn entity_id(&self) -> u64 {
        self.id
    }

    /// The fully qualified topic (or service) name.
    #[must_use]
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The DDS type name.
    #[must_use]
    pub fn dds_type(&self) -> &str {
        &self.dds_type
    }

    /// The stringified type hash.
    #[must_use]
    pub fn type_hash(&self) -> &str {
        &self.type_hash
    }

    /// The QoS as declared in the token.
    #[must_use]
    pub fn qos(&self) -> Qos {
        self.qos
    }
}

/// A liveliness token read back (another participant's, typically), with the names and QoS it
/// declares. Parsed tokens keep the exact string they were read from, so their GID is the one
/// their owner computed.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum LivelinessToken {
    /// `NN`: a node.
    Node(NodeName),
    /// `MP`, `MS`, `SS` or `SC`: an entity of a node.
    Entity(Entity),
}

impl LivelinessToken {
    /// Reads a token of rmw_zenoh_cpp's layout. Names are checked with the same rules as
    /// [`NodeName::new`] and [`Entity::new`]; ids must be decimal numbers.
    pub fn parse(token: &str) -> Result<Self, RmwError> {
        let err = |reason: String| RmwError::Token {
            token: token.to_owned(),
            reason,
        };
        let parts: Vec<&str> = token.split('/').collect();
        if let Some(i) = parts.iter().position(|p| p.is_empty()) {
            return Err(err(format!("chunk {i} is empty")));
        }
        // 9 chunks up to the node name, and 4 more (topic, type, hash, QoS) for an entity.
        let chunks = parts.len();
        let (head, topic_parts) = parts.split_at_checked(9).unwrap_or((&parts, &[]));
        let ([admin, domain, zid, nid, id, kind, enclave, namespace, name], [] | [_, _, _, _]) =
            (head, topic_parts)
        else {
            return Err(err(format!("{chunks} chunks, expected 9 or 13")));
        };
        if *admin != ADMIN_SPACE {
            return Err(err(format!("does not start with {ADMIN_SPACE}")));
        }
        let number = |what: &str, s: &str| -> Result<u64, RmwError> {
            if s.bytes().all(|b| b.is_ascii_digit()) {
                s.parse::<u64>()
                    .map_err(|e| err(format!("{what} {s:?}: {e}")))
            } else {
                Err(err(format!("{what} {s:?} is not a decimal number")))
            }
        };
        let domain = u32::try_from(number("domain", domain)?)
            .map_err(|_| err(format!("domain {domain} is too large")))?;
        let node_id = number("node id", nid)?;
        let entity_id = number("entity id", id)?;
        let mut node = NodeName::new(
            domain,
            zid,
            node_id,
            &demangle(enclave),
            &demangle(namespace),
            &demangle(name),
        )?;
        if *kind == "NN" {
            if !topic_parts.is_empty() {
                return Err(err("a node token has topic chunks".to_owned()));
            }
            if entity_id != node_id {
                return Err(err(format!(
                    "a node token has entity id {entity_id} and node id {node_id}"
                )));
            }
            token.clone_into(&mut node.token);
            return Ok(Self::Node(node));
        }
        let kind = EntityKind::from_chunk(kind)
            .ok_or_else(|| err(format!("unknown entity kind {kind:?}")))?;
        let [topic, dds_type, type_hash, qos] = topic_parts else {
            return Err(err(format!("a {kind} token has no topic chunks")));
        };
        let qos = Qos::from_keyexpr(qos)?;
        let topic = demangle(topic);
        let what = match kind {
            EntityKind::Publisher | EntityKind::Subscription => "topic name",
            EntityKind::Service | EntityKind::Client => "service name",
        };
        check_full_name(what, &topic, false)?;
        let dds_type = demangle(dds_type);
        check_dds_type(&dds_type)?;
        let type_hash = demangle(type_hash);
        check_type_hash(&type_hash)?;
        Ok(Self::Entity(Entity {
            node,
            kind,
            id: entity_id,
            topic,
            dds_type,
            type_hash,
            qos,
            token: token.to_owned(),
        }))
    }

    /// The node the token belongs to (the node itself for a node token).
    #[must_use]
    pub fn node(&self) -> &NodeName {
        match self {
            Self::Node(node) => node,
            Self::Entity(entity) => &entity.node,
        }
    }

    /// The token string.
    #[must_use]
    pub fn token(&self) -> &str {
        match self {
            Self::Node(node) => node.token(),
            Self::Entity(entity) => entity.token(),
        }
    }

    /// The GID of the token's entity (or node).
    #[must_use]
    pub fn gid(&self) -> Gid {
        gid_of(self.token())
    }
}
