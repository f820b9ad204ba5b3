//! [`KeyLimits`]: the bounds a bus applies to decoded payloads, per topic.
//!
//! One set of [`Limits`] for every key, with overrides for some topics: a depth camera's
//! `sensors/depth` may carry megabytes while `plan/goal` never needs more than a few hundred
//! bytes. A subscriber looks the limits up by the key of each sample it receives (so one
//! subscription on `firefield/**` applies each topic's own), and a publisher by its key.
//!
//! The file form (`--limits FILE`, TOML): a `[default]` table over [`Limits::DEFAULT`], then
//! one table per topic over the default; every field is optional.
//!
//! ```toml
//! [default]
//! max_message_bytes = 67108864      # 64 MiB
//!
//! [topic."sensors/depth"]
//! max_cells = 1310720              # 1280 × 1024
//!
//! [topic."plan/goal"]
//! max_message_bytes = 4096
//! ```

use std::collections::BTreeMap;
use std::path::Path;

use firefield_proto::Limits;
use firefield_proto::keys::{self, Topic};
use serde::Deserialize;

use crate::error::BusError;

/// Payload bounds per topic; see the module.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct KeyLimits {
    default: Limits,
    topics: BTreeMap<Topic, Limits>,
}

impl From<Limits> for KeyLimits {
    fn from(default: Limits) -> Self {
        Self::new(default)
    }
}

impl KeyLimits {
    /// `default` for every key.
    #[must_use]
    pub const fn new(default: Limits) -> Self {
        Self {
            default,
            topics: BTreeMap::new(),
        }
    }

    /// With `limits` for `topic` (of any robot) instead of the default.
    #[must_use]
    pub fn with_topic(mut self, topic: Topic, limits: Limits) -> Self {
        self.topics.insert(topic, limits);
        self
    }

    /// The limits of keys with no override.
    #[must_use]
    pub const fn default_limits(&self) -> &Limits {
        &self.default
    }

    /// The limits of `topic`.
    #[must_use]
    pub fn for_topic(&self, topic: Topic) -> &Limits {
        self.topics.get(&topic).unwrap_or(&self.default)
    }

    /// The limits of a concrete key `firefield/{robot}/{group}/{name}`, or of a key
    /// expression whose last two chunks name a topic (`firefield/*/sensors/depth`); the
    /// default for anything else.
    #[must_use]
    pub fn for_key(&self, key: &str) -> &Limits {
        if self.topics.is_empty() {
            return &self.default;
        }
        let topic = keys::parse(key).and_then(|k| k.topic()).or_else(|| {
            let mut chunks = key.rsplit('/');
            let name = chunks.next()?;
            let group = chunks.next()?;
            Topic::from_parts(group, name)
        });
        topic.map_or(&self.default, |t| self.for_topic(t))
    }

    /// Parses the TOML form (see the module); `origin` names it in errors.
    ///
    /// # Errors
    /// [`BusError::Limits`] for bad TOML, an unknown field or topic, or a zero limit.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, BusError> {
        let bad = |reason: String| BusError::Limits {
            origin: origin.to_owned(),
            reason,
        };
        let file: File = toml::from_str(text).map_err(|e| bad(e.message().to_owned()))?;
        let default = file.default.unwrap_or_default().over(&Limits::DEFAULT);
        check(&default).map_err(|r| bad(format!("[default]: {r}")))?;
        let mut limits = Self::new(default);
        for (name, table) in file.topic {
            let topic = name
                .split_once('/')
                .and_then(|(group, name)| Topic::from_parts(group, name))
                .ok_or_else(|| {
                    bad(format!(
                        "[topic.{name:?}]: no such topic; give one of {}",
                        Topic::ALL.map(Topic::suffix).join(", ")
                    ))
                })?;
            let own = table.over(&default);
            check(&own).map_err(|r| bad(format!("[topic.{name:?}]: {r}")))?;
            limits.topics.insert(topic, own);
        }
        Ok(limits)
    }

    /// Reads a limits file.
    ///
    /// # Errors
    /// [`BusError::Limits`] when it cannot be read or parsed.
    pub fn load(path: &Path) -> Result<Self, BusError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| BusError::Limits {
            origin: origin.clone(),
            reason: format!("cannot read: {e}"),
        })?;
        Self::from_toml(&text, &origin)
    }
}

fn check(limits: &Limits) -> Result<(), String> {
    let zero = [
        ("max_message_bytes", limits.max_message_bytes == 0),
        ("max_cells", limits.max_cells == 0),
        ("max_points", limits.max_points == 0),
        ("max_items", limits.max_items == 0),
        ("max_id_chars", limits.max_id_chars == 0),
    ];
    match zero.iter().find(|(_, is_zero)| *is_zero) {
        Some((name, _)) => Err(format!("{name} = 0 would refuse every message")),
        None => Ok(()),
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    default: Option<Table>,
    #[serde(default)]
    topic: BTreeMap<String, Table>,
}

/// One table of the file: the fields of [`Limits`], each optional.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(clippy::struct_field_names)] // the names are those of `Limits`
struct Table {
    max_message_bytes: Option<usize>,
    max_cells: Option<u64>,
    max_points: Option<u64>,
    max_items: Option<usize>,
    max_id_chars: Option<usize>,
    max_text_chars: Option<usize>,
}

impl Table {
    fn over(&self, base: &Limits) -> Limits {
        Limits {
            max_message_bytes: self.max_message_bytes.unwrap_or(base.max_message_bytes),
            max_cells: self.max_cells.unwrap_or(base.max_cells),
            max_points: self.max_points.unwrap_or(base.max_points),
            max_items: self.max_items.unwrap_or(base.max_items),
            max_id_chars: self.max_id_chars.unwrap_or(base.max_id_chars),
            max_text_chars: self.max_text_chars.unwrap_or(base.max_text_chars),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FILE: &str = r#"
        [default]
        max_message_bytes = 1000000

        [topic."sensors/depth"]
        max_cells = 100

        [topic."plan/goal"]
        max_message_bytes = 4096
    "#;

    #[test]
    fn topics_override_the_default_which_overrides_the_built_in() {
        let limits = KeyLimits::from_toml(FILE, "test").unwrap();
        let depth = limits.for_key("firefield/spot1/sensors/depth");
        assert_eq!(depth.max_cells, 100);
        assert_eq!(depth.max_message_bytes, 1_000_000);
        assert_eq!(depth.max_points, Limits::DEFAULT.max_points);
        assert_eq!(
            limits.for_key("firefield/*/plan/goal").max_message_bytes,
            4096
        );
        assert_eq!(limits.for_topic(Topic::Pose), limits.default_limits());
        assert_eq!(limits.for_key("firefield/**"), limits.default_limits());
        assert_eq!(limits.for_key("nonsense"), limits.default_limits());
    }

    #[test]
    fn bad_files_are_refused_with_the_reason() {
        let err = |text: &str| {
            KeyLimits::from_toml(text, "f.toml")
                .unwrap_err()
                .to_string()
        };
        assert!(err("[topic.\"sensors/sonar\"]\nmax_cells = 1").contains("no such topic"));
        assert!(err("[default]\nmax_cell = 1").contains("unknown field"));
        assert!(err("[default]\nmax_cells = 0").contains("max_cells = 0"));
        assert!(err("[default]\nmax_cells = -1").starts_with("limits f.toml"));
        assert!(err("[default\n").starts_with("limits f.toml"));
        assert_eq!(
            KeyLimits::from_toml("", "empty").unwrap(),
            KeyLimits::default()
        );
    }
}
