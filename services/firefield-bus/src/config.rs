//! [`BusConfig`]: how a service joins the Zenoh network, and its translation into a
//! [`zenoh::Config`].

use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Duration;

use firefield_proto::{Limits, RobotId};
use zenoh::config::EndPoint;

use crate::error::{BusError, one_line};
use crate::key_limits::KeyLimits;

/// The Zenoh modes a service may run in.
pub const MODES: [&str; 3] = ["peer", "router", "client"];

/// The link protocols this build of the bus speaks (the `transport_*` features of the `zenoh`
/// dependency in the workspace `Cargo.toml`; keep the two in step).
pub const PROTOCOLS: [&str; 2] = ["tcp", "tls"];

/// How long [`crate::Bus::subscribe`] waits by default for the latest values of late-joined
/// state topics.
pub const DEFAULT_HISTORY_TIMEOUT: Duration = Duration::from_secs(2);

/// How a service joins the bus: an optional Zenoh JSON5 file, with the command-line settings
/// applied on top of it.
///
/// Precedence, setting by setting:
/// - `mode`: `Some` replaces the file's `mode`; `None` keeps the file's (Zenoh's default:
///   `peer`).
/// - `listen` / `connect`: a non-empty list replaces the file's `listen/endpoints` /
///   `connect/endpoints`; an empty one keeps the file's (Zenoh's default for a peer: listen on
///   `tcp/[::]:0`, connect nowhere).
/// - multicast scouting is on when `multicast_scouting` is `true`, or when the file sets
///   `scouting/multicast/enabled: true`; otherwise it is off (unlike Zenoh's default, so that a
///   test or a demo never discovers strangers on the LAN).
#[derive(Debug, Clone, PartialEq)]
pub struct BusConfig {
    /// A Zenoh configuration file (`.json5`, `.json`, `.yaml` or `.yml`).
    pub zenoh_config: Option<PathBuf>,
    /// Endpoints to listen on, e.g. `tcp/0.0.0.0:7447`, `tcp/127.0.0.1:0`.
    pub listen: Vec<String>,
    /// Endpoints to connect to, e.g. `tcp/192.0.2.7:7447` (a router).
    pub connect: Vec<String>,
    /// The robot whose keys this service publishes and subscribes, `firefield/{robot_id}/...`.
    pub robot_id: RobotId,
    /// `"peer"`, `"router"` or `"client"`.
    pub mode: Option<String>,
    /// Discover peers and routers by UDP multicast (default `false`).
    pub multicast_scouting: bool,
    /// Bounds applied to decoded payloads, per topic (default: [`Limits::DEFAULT`] for all).
    pub limits: KeyLimits,
    /// How long a new subscriber waits for the latest values of late-joined state topics
    /// (default [`DEFAULT_HISTORY_TIMEOUT`]). Replies usually arrive in milliseconds; the
    /// timeout only matters when a publisher stops answering.
    pub history_timeout: Duration,
    /// Mutual TLS on `tls/` endpoints with a role's certificate ([`crate::tls`]).
    pub tls: Option<crate::tls::Tls>,
    /// The router's access control by certificate role ([`crate::tls::access_control`]);
    /// needs [`BusConfig::tls`].
    pub access_control: bool,
    /// The ROS 2 domains the access control opens (the ROS 2 face's, docs/ros2.md).
    pub ros2_domains: Vec<u32>,
}

impl BusConfig {
    /// Zenoh's defaults (peer, listening on every interface) with multicast scouting off.
    #[must_use]
    pub fn new(robot_id: RobotId) -> Self {
        Self {
            zenoh_config: None,
            listen: Vec::new(),
            connect: Vec::new(),
            robot_id,
            mode: None,
            multicast_scouting: false,
            limits: KeyLimits::new(Limits::DEFAULT),
            history_timeout: DEFAULT_HISTORY_TIMEOUT,
            tls: None,
            access_control: false,
            ros2_domains: Vec::new(),
        }
    }

    /// A peer listening on `tcp/127.0.0.1:0` (a free port, see [`crate::Bus::locators`]),
    /// multicast scouting off: what in-process tests and the demo use.
    #[must_use]
    pub fn loopback_test(robot_id: RobotId) -> Self {
        Self {
            listen: vec!["tcp/127.0.0.1:0".to_owned()],
            mode: Some("peer".to_owned()),
            ..Self::new(robot_id)
        }
    }

    /// The [`zenoh::Config`] this configuration stands for (the file, then the settings on
    /// top).
    pub fn to_zenoh(&self) -> Result<zenoh::Config, BusError> {
        let mut config = if let Some(path) = &self.zenoh_config {
            load_file(path)?
        } else {
            let mut config = zenoh::Config::default();
            // A lost link is tried again within a second, not Zenoh's up to 4 s: the robot
            // stands still until its plans come back.
            insert(
                &mut config,
                "connect/retry",
                RECONNECT,
                "connect retry",
                RECONNECT,
            )?;
            config
        };
        if let Some(mode) = &self.mode {
            if !MODES.contains(&mode.as_str()) {
                return Err(BusError::Setting {
                    setting: "mode",
                    value: mode.clone(),
                    reason: "expected peer, router or client".to_owned(),
                });
            }
            insert(&mut config, "mode", &json_string(mode), "mode", mode)?;
        }
        endpoints(
            &mut config,
            "listen/endpoints",
            "listen endpoint",
            &self.listen,
        )?;
        endpoints(
            &mut config,
            "connect/endpoints",
            "connect endpoint",
            &self.connect,
        )?;
        let uses_tls = self
            .listen
            .iter()
            .chain(&self.connect)
            .any(|e| e.starts_with("tls/"));
        match &self.tls {
            Some(tls) => {
                let settings = tls.zenoh_settings()?;
                let dir = tls.dir.display().to_string();
                insert(
                    &mut config,
                    "transport/link/tls",
                    &settings,
                    "TLS directory",
                    &dir,
                )?;
            }
            None if uses_tls => {
                return Err(BusError::Setting {
                    setting: "endpoint",
                    value: self
                        .listen
                        .iter()
                        .chain(&self.connect)
                        .cloned()
                        .collect::<Vec<_>>()
                        .join(","),
                    reason: "a tls/ endpoint needs certificates: give --tls-dir DIR --role ROLE"
                        .to_owned(),
                });
            }
            None => {}
        }
        if self.access_control {
            if self.tls.is_none() {
                return Err(BusError::Setting {
                    setting: "access control",
                    value: "on".to_owned(),
                    reason: "it tells roles apart by their TLS certificates: give --tls-dir"
                        .to_owned(),
                });
            }
            let acl = crate::tls::access_control(&self.ros2_domains).to_string();
            insert(&mut config, "access_control", &acl, "access control", "on")?;
        }
        let key = "scouting/multicast/enabled";
        let file_enables = config.get_json(key).is_ok_and(|v| v.trim() == "true");
        let enabled = self.multicast_scouting || file_enables;
        insert(
            &mut config,
            key,
            if enabled { "true" } else { "false" },
            "multicast scouting",
            &enabled.to_string(),
        )?;
        Ok(config)
    }
}

/// How often a session tries a lost `connect` endpoint again (when no file says otherwise).
pub const RECONNECT: &str =
    "{ period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2 }";

fn load_file(path: &Path) -> Result<zenoh::Config, BusError> {
    let refuse = |reason: String| BusError::ConfigFile {
        path: path.to_owned(),
        reason,
    };
    // Zenoh picks the parser by extension (and would panic on a non-UTF-8 one): check first.
    let extension = path.extension().and_then(|e| e.to_str());
    if !matches!(extension, Some("json5" | "json" | "yaml" | "yml")) {
        return Err(refuse(
            "expected a .json5, .json, .yaml or .yml file".to_owned(),
        ));
    }
    // Read it ourselves first, so that a missing file gives the plain io error.
    let text = std::fs::read_to_string(path).map_err(|e| refuse(one_line(e)))?;
    if text.trim().is_empty() {
        return Err(refuse("the file is empty".to_owned()));
    }
    zenoh::Config::from_file(path).map_err(|e| refuse(tidy_parse_error(&one_line(e))))
}

/// Zenoh reports JSON5 errors in two shapes, neither meant for a log line; this rewrites both
/// as `line L, column C: what` and leaves anything else as it is.
fn tidy_parse_error(reason: &str) -> String {
    // Syntax (pest): `--> 2:26 | 2 | listen: [ } | ^--- | = expected array, ...`.
    if let Some(rest) = reason.strip_prefix("--> ") {
        let position = rest.split_whitespace().next().unwrap_or_default();
        if let (Some((line, column)), Some((_, what))) =
            (position.split_once(':'), rest.rsplit_once("| = "))
        {
            return format!("line {line}, column {column}: {what}");
        }
    }
    // Schema (serde): `JSON error: Message { msg: "unknown field ...", location: Some(Location
    // { line: 1, column: 17 }) }`.
    if let Some(rest) = reason.strip_prefix("JSON error: Message { msg: \"") {
        if let Some((what, location)) = rest.split_once("\", location: ") {
            let number = |name: &str| {
                location
                    .split_once(name)
                    .and_then(|(_, after)| after.split(|c: char| !c.is_ascii_digit()).next())
                    .filter(|n| !n.is_empty())
            };
            let what = what.replace("\\\"", "\"");
            return match (number("line: "), number("column: ")) {
                (Some(line), Some(column)) => format!("line {line}, column {column}: {what}"),
                _ => what,
            };
        }
    }
    reason.to_owned()
}

fn endpoints(
    config: &mut zenoh::Config,
    key: &str,
    setting: &'static str,
    list: &[String],
) -> Result<(), BusError> {
    if list.is_empty() {
        return Ok(());
    }
    for endpoint in list {
        let refuse = |reason| BusError::Setting {
            setting,
            value: endpoint.clone(),
            reason,
        };
        let parsed = EndPoint::from_str(endpoint).map_err(|e| refuse(one_line(e)))?;
        let protocol = parsed.protocol();
        if !PROTOCOLS.contains(&protocol.as_str()) {
            return Err(refuse(format!(
                "this build speaks only {}, not {protocol}",
                PROTOCOLS.join(", ")
            )));
        }
    }
    let json = serde_json::to_string(list).map_err(|e| BusError::Setting {
        setting,
        value: list.join(","),
        reason: one_line(e),
    })?;
    insert(config, key, &json, setting, &list.join(","))
}

fn insert(
    config: &mut zenoh::Config,
    key: &str,
    json5: &str,
    setting: &'static str,
    value: &str,
) -> Result<(), BusError> {
    config
        .insert_json5(key, json5)
        .map_err(|e| BusError::Setting {
            setting,
            value: value.to_owned(),
            reason: one_line(e),
        })
}

fn json_string(s: &str) -> String {
    serde_json::Value::String(s.to_owned()).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spot() -> RobotId {
        RobotId::new("spot1").unwrap()
    }

    #[test]
    fn loopback_config_listens_on_loopback_with_scouting_off() {
        let config = BusConfig::loopback_test(spot()).to_zenoh().unwrap();
        assert_eq!(config.get_json("mode").unwrap(), "\"peer\"");
        assert_eq!(
            config.get_json("listen/endpoints").unwrap(),
            "[\"tcp/127.0.0.1:0\"]"
        );
        assert_eq!(
            config.get_json("scouting/multicast/enabled").unwrap(),
            "false"
        );
    }

    #[test]
    fn settings_replace_the_file_and_scouting_follows_the_rule() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("zenoh.json5");
        std::fs::write(
            &path,
            "{ mode: 'client', connect: { endpoints: ['tcp/127.0.0.1:7447'] },\n\
             scouting: { multicast: { enabled: true } } }",
        )
        .unwrap();
        let mut cfg = BusConfig::new(spot());
        cfg.zenoh_config = Some(path.clone());
        let config = cfg.to_zenoh().unwrap();
        assert_eq!(config.get_json("mode").unwrap(), "\"client\"");
        assert_eq!(
            config.get_json("connect/endpoints").unwrap(),
            "[\"tcp/127.0.0.1:7447\"]"
        );
        // The file turns scouting on: `multicast_scouting: false` does not turn it off.
        assert_eq!(
            config.get_json("scouting/multicast/enabled").unwrap(),
            "true"
        );

        cfg.mode = Some("peer".to_owned());
        cfg.connect = vec!["tcp/127.0.0.2:7448".to_owned()];
        let config = cfg.to_zenoh().unwrap();
        assert_eq!(config.get_json("mode").unwrap(), "\"peer\"");
        assert_eq!(
            config.get_json("connect/endpoints").unwrap(),
            "[\"tcp/127.0.0.2:7448\"]"
        );

        // A file silent about scouting leaves it off.
        std::fs::write(&path, "{ mode: 'peer' }").unwrap();
        cfg.mode = None;
        let config = cfg.to_zenoh().unwrap();
        assert_eq!(
            config.get_json("scouting/multicast/enabled").unwrap(),
            "false"
        );
        cfg.multicast_scouting = true;
        let config = cfg.to_zenoh().unwrap();
        assert_eq!(
            config.get_json("scouting/multicast/enabled").unwrap(),
            "true"
        );
    }

    #[test]
    fn bad_settings_are_named() {
        let mut cfg = BusConfig::new(spot());
        cfg.mode = Some("banana".to_owned());
        let e = cfg.to_zenoh().unwrap_err().to_string();
        assert!(e.contains("mode") && e.contains("banana"), "{e}");

        let mut cfg = BusConfig::new(spot());
        cfg.listen = vec!["tcp/127.0.0.1:0".to_owned(), "nonsense".to_owned()];
        let e = cfg.to_zenoh().unwrap_err().to_string();
        assert!(e.starts_with("invalid listen endpoint \"nonsense\""), "{e}");

        let mut cfg = BusConfig::new(spot());
        cfg.listen = vec!["udp/127.0.0.1:0".to_owned()];
        let e = cfg.to_zenoh().unwrap_err().to_string();
        assert_eq!(
            e,
            "invalid listen endpoint \"udp/127.0.0.1:0\": this build speaks only tcp, tls, not udp"
        );

        // TLS endpoints need certificates; access control needs TLS to tell roles apart.
        let mut cfg = BusConfig::new(spot());
        cfg.listen = vec!["tls/127.0.0.1:0".to_owned()];
        let e = cfg.to_zenoh().unwrap_err().to_string();
        assert!(e.contains("--tls-dir"), "{e}");
        let mut cfg = BusConfig::new(spot());
        cfg.access_control = true;
        let e = cfg.to_zenoh().unwrap_err().to_string();
        assert!(
            e.contains("access control") && e.contains("--tls-dir"),
            "{e}"
        );
        let mut cfg = BusConfig::new(spot());
        cfg.tls = Some(crate::tls::Tls {
            dir: "/nonexistent/certs".into(),
            role: crate::tls::Role::Robot,
        });
        let e = cfg.to_zenoh().unwrap_err().to_string();
        assert!(
            e.contains("/nonexistent/certs/ca.pem") && e.contains("certs new"),
            "{e}"
        );

        let mut cfg = BusConfig::new(spot());
        cfg.connect = vec!["tcp/".to_owned()];
        let e = cfg.to_zenoh().unwrap_err().to_string();
        assert!(e.starts_with("invalid connect endpoint \"tcp/\""), "{e}");
    }

    #[test]
    fn parse_errors_read_as_one_line() {
        assert_eq!(
            tidy_parse_error(
                "--> 2:26 | 2 | listen: { endpoints: [ } | ^--- | = expected array, boolean, \
                 null, number, object, or string"
            ),
            "line 2, column 26: expected array, boolean, null, number, object, or string"
        );
        assert_eq!(
            tidy_parse_error(
                "JSON error: Message { msg: \"unknown variant `moon`, expected one of `router`, \
                 `peer`, `client`\", location: Some(Location { line: 1, column: 9 }) }"
            ),
            "line 1, column 9: unknown variant `moon`, expected one of `router`, `peer`, `client`"
        );
        assert_eq!(tidy_parse_error("Empty config file"), "Empty config file");
    }

    #[test]
    fn bad_files_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = BusConfig::new(spot());
        for (name, text) in [
            ("missing.json5", None),
            ("broken.json5", Some("{ mode: 'peer', ")),
            ("empty.json5", Some("  \n")),
            ("unknown.json5", Some("{ no_such_setting: 1 }")),
            ("zenoh.txt", Some("{}")),
        ] {
            let path = dir.path().join(name);
            if let Some(text) = text {
                std::fs::write(&path, text).unwrap();
            }
            cfg.zenoh_config = Some(path.clone());
            let e = cfg.to_zenoh().unwrap_err().to_string();
            assert!(
                e.starts_with(&format!("zenoh config {}: ", path.display())),
                "{e}"
            );
            assert!(!e.contains('\n'), "{e}");
        }
    }
}
