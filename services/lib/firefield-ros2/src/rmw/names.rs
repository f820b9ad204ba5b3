//! Name checks (rmw's validation rules), mangling for liveliness tokens, data and liveliness
//! key expressions, and entity GIDs.

use super::{ADMIN_SPACE, Gid, RmwError};

/// Longest node name rmw accepts (`RMW_NODE_NAME_MAX_NAME_LENGTH`).
const NODE_NAME_MAX_LEN: usize = 255;

/// What rmw_zenoh_cpp writes for '/' inside a name chunk of a liveliness token.
const SLASH_REPLACEMENT: &str = "%";

fn invalid(what: &'static str, name: &str, reason: impl Into<String>) -> RmwError {
    RmwError::InvalidName {
        what,
        name: name.to_owned(),
        reason: reason.into(),
    }
}

/// A fully qualified ROS name (rmw's `rmw_validate_full_topic_name` and
/// `rmw_validate_namespace`): starts with '/', only `[A-Za-z0-9_/]`, no "//", no trailing '/',
/// no token starting with a digit. `root_ok`: "/" alone is valid (a namespace, an enclave).
pub(super) fn check_full_name(
    what: &'static str,
    name: &str,
    root_ok: bool,
) -> Result<(), RmwError> {
    if name.is_empty() {
        return Err(invalid(what, name, "is empty"));
    }
    if name == "/" {
        return if root_ok {
            Ok(())
        } else {
            Err(invalid(what, name, "is '/' alone"))
        };
    }
    if !name.starts_with('/') {
        return Err(invalid(
            what,
            name,
            "is not fully qualified (must start with '/'; expand relative names first)",
        ));
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '/'))
    {
        return Err(invalid(
            what,
            name,
            format!(
                "contains {c:?}: only A-Z, a-z, 0-9, '_' and '/' are allowed \
                 ('~' and '{{}}' substitutions must be expanded first)"
            ),
        ));
    }
    if name.contains("//") {
        return Err(invalid(what, name, "contains \"//\""));
    }
    if name.ends_with('/') {
        return Err(invalid(what, name, "ends with '/'"));
    }
    if name
        .split('/')
        .any(|token| token.starts_with(|c: char| c.is_ascii_digit()))
    {
        return Err(invalid(what, name, "has a token starting with a digit"));
    }
    Ok(())
}

/// A node name (`rmw_validate_node_name`): `[A-Za-z0-9_]`, not starting with a digit, at most
/// 255 characters.
pub(super) fn check_node_name(name: &str) -> Result<(), RmwError> {
    const WHAT: &str = "node name";
    if name.is_empty() {
        return Err(invalid(WHAT, name, "is empty"));
    }
    if name.contains('/') {
        return Err(invalid(
            WHAT,
            name,
            "contains '/' (the path belongs in the namespace)",
        ));
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_'))
    {
        return Err(invalid(
            WHAT,
            name,
            format!("contains {c:?}: only A-Z, a-z, 0-9 and '_' are allowed"),
        ));
    }
    if name.starts_with(|c: char| c.is_ascii_digit()) {
        return Err(invalid(WHAT, name, "starts with a digit"));
    }
    if name.len() > NODE_NAME_MAX_LEN {
        return Err(invalid(
            WHAT,
            name,
            format!("is longer than {NODE_NAME_MAX_LEN} characters"),
        ));
    }
    Ok(())
}

/// A key-expression chunk made of `allowed` characters and nothing else.
fn check_chunk(what: &'static str, s: &str, allowed: fn(char) -> bool) -> Result<(), RmwError> {
    if s.is_empty() {
        return Err(invalid(what, s, "is empty"));
    }
    match s.chars().find(|c| !allowed(*c)) {
        Some(c) => Err(invalid(what, s, format!("contains {c:?}"))),
        None => Ok(()),
    }
}

/// A Zenoh session id as `ZenohId`'s `Display` prints it (hexadecimal digits).
pub(super) fn check_zid(zid: &str) -> Result<(), RmwError> {
    check_chunk("Zenoh session id", zid, |c| c.is_ascii_alphanumeric())
}

/// A DDS type name, e.g. `nav_msgs::msg::dds_::OccupancyGrid_`.
pub(super) fn check_dds_type(dds_type: &str) -> Result<(), RmwError> {
    check_chunk("DDS type name", dds_type, |c| {
        c.is_ascii_alphanumeric() || c == '_' || c == ':'
    })
}

/// A stringified type hash, e.g. `RIHS01_` and 64 hexadecimal digits.
pub(super) fn check_type_hash(type_hash: &str) -> Result<(), RmwError> {
    check_chunk("type hash", type_hash, |c| {
        c.is_ascii_alphanumeric() || c == '_'
    })
}

/// A name as rmw_zenoh_cpp writes it into a liveliness token (`mangle_name`): every '/'
/// becomes '%', so "/" is "%" and "/firefield/occupancy" is "%firefield%occupancy".
#[must_use]
pub fn mangle(name: &str) -> String {
    name.replace('/', SLASH_REPLACEMENT)
}

/// The inverse of [`mangle`] (`demangle_name`): every '%' becomes '/'.
#[must_use]
pub fn demangle(chunk: &str) -> String {
    chunk.replace(SLASH_REPLACEMENT, "/")
}

/// `name` without one leading and one trailing '/' (rmw_zenoh_cpp's `strip_slashes`).
pub(super) fn strip_slashes(name: &str) -> &str {
    let name = name.strip_prefix('/').unwrap_or(name);
    name.strip_suffix('/').unwrap_or(name)
}

/// The data key expression of a topic (rmw_zenoh_cpp's `TopicInfo::topic_keyexpr_`):
/// `<domain>/<topic without leading '/'>/<dds type>/<type hash>`, e.g.
/// `0/firefield/occupancy/nav_msgs::msg::dds_::OccupancyGrid_/RIHS01_…`. `topic` is fully
/// qualified. Services use the same layout for their queryable.
pub fn topic_key(
    domain: u32,
    topic: &str,
    dds_type: &str,
    type_hash: &str,
) -> Result<String, RmwError> {
    check_full_name("topic name", topic, false)?;
    check_dds_type(dds_type)?;
    check_type_hash(type_hash)?;
    Ok(format!(
        "{domain}/{}/{dds_type}/{type_hash}",
        strip_slashes(topic)
    ))
}

/// The key expression to subscribe to a topic whatever the type hash its publishers have
/// (e.g. older or newer message definitions): [`topic_key`] with `*` as the last chunk.
pub fn topic_key_any_hash(domain: u32, topic: &str, dds_type: &str) -> Result<String, RmwError> {
    check_full_name("topic name", topic, false)?;
    check_dds_type(dds_type)?;
    Ok(format!("{domain}/{}/{dds_type}/*", strip_slashes(topic)))
}

/// The key expression that matches every liveliness token of a domain (rmw_zenoh_cpp's
/// `subscription_token`): `@ros2_lv/<domain>/**`.
#[must_use]
pub fn liveliness_key_all(domain: u32) -> String {
    format!("{ADMIN_SPACE}/{domain}/**")
}

/// The GID rmw_zenoh_cpp gives the entity whose liveliness token is `token`: XXH3-128 (seed 0)
/// of the token's bytes, the low 64 bits as little-endian bytes, then the high 64 bits as
/// little-endian bytes (which is the `u128`'s little-endian bytes).
#[must_use]
pub fn gid_of(token: &str) -> Gid {
    xxhash_rust::xxh3::xxh3_128(token.as_bytes()).to_le_bytes()
}
