//! Mutual TLS between the services, and who may publish what (issue 7, "Security").
//!
//! - [`make_certs`] writes a development CA and one certificate per [`Role`] (`DIR/ca.pem`,
//!   `DIR/{role}.pem`, `DIR/{role}.key`; the certificate's common name is the role), made with
//!   rcgen: no openssl needed.
//! - [`Tls`] in a [`crate::BusConfig`] turns on mutual TLS for every `tls/` endpoint with that
//!   role's certificate: a session without a certificate from the CA cannot connect.
//! - [`access_control`] is the router's Zenoh ACL: each role may publish (and answer late
//!   joiners on) only its own keys; everyone may subscribe and ask for the latest values.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use firefield_proto::keys::{self, Service, Topic};

use crate::BusError;

/// Who a certificate speaks for (its common name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// The robot: sensors, state and perception keys.
    Robot,
    /// The edge services: the field and plan keys.
    Edge,
    /// Operator tools (the gateway): goals, stops, field config, operator fires.
    Operator,
    /// Watch-only tools: subscribe, publish nothing.
    Viewer,
}

impl Role {
    pub const ALL: [Self; 4] = [Self::Robot, Self::Edge, Self::Operator, Self::Viewer];

    #[must_use]
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::Robot => "robot",
            Self::Edge => "edge",
            Self::Operator => "operator",
            Self::Viewer => "viewer",
        }
    }

    /// The key expressions this role may publish on, every robot's (`firefield/*/...`), all
    /// built by `firefield_proto::keys`.
    #[must_use]
    pub fn publishes(self) -> Vec<String> {
        match self {
            Self::Robot => {
                let mut keys: Vec<String> = ["sensors", "state", "perception"]
                    .into_iter()
                    .map(keys::fleet_group)
                    .collect();
                keys.extend([Service::Sim, Service::Perception].map(keys::fleet_alive_of));
                keys
            }
            Self::Edge => {
                let mut keys: Vec<String> = [
                    Topic::Occupancy,
                    Topic::HeatFlux,
                    Topic::Obstacles,
                    // Windowed updates of the three grids.
                    Topic::OccupancyUpdate,
                    Topic::HeatFluxUpdate,
                    Topic::ObstaclesUpdate,
                    Topic::Fires,
                    Topic::Path,
                    Topic::Status,
                    // What each service handed its state machine, for an exact replay.
                    Topic::FieldSteps,
                    Topic::PlanSteps,
                    // The field service announces its start-up parameters when nobody has.
                    Topic::FieldConfig,
                    // The fleet service's view of the fleet's fires for each robot.
                    Topic::FleetFires,
                    // A command post taking a robot over announces its goal again.
                    Topic::Goal,
                ]
                .map(Topic::fleet_key)
                .into();
                // And the fleet's map itself, and the command posts' claims on the robots.
                keys.extend([
                    keys::fleet_fires(),
                    keys::fleet_claims(),
                    keys::fleet_serving(),
                ]);
                keys.extend([Service::Field, Service::Planner].map(keys::fleet_alive_of));
                keys
            }
            Self::Operator => {
                let mut keys: Vec<String> = [
                    Topic::Goal,
                    Topic::Stop,
                    Topic::FieldConfig,
                    Topic::OperatorFires,
                ]
                .map(Topic::fleet_key)
                .into();
                keys.extend([Service::Gateway, Service::Recorder].map(keys::fleet_alive_of));
                keys
            }
            Self::Viewer => Vec::new(),
        }
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Role {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|r| r.as_str() == s)
            .ok_or_else(|| format!("no role {s:?}: give robot, edge, operator or viewer"))
    }
}

/// Mutual TLS with `DIR/ca.pem` and `DIR/{role}.{pem,key}`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Tls {
    pub dir: PathBuf,
    pub role: Role,
}

impl Tls {
    #[must_use]
    pub fn ca(&self) -> PathBuf {
        self.dir.join("ca.pem")
    }

    #[must_use]
    pub fn certificate(&self) -> PathBuf {
        self.dir.join(format!("{}.pem", self.role))
    }

    #[must_use]
    pub fn key(&self) -> PathBuf {
        self.dir.join(format!("{}.key", self.role))
    }

    /// The `transport/link/tls` settings, after checking the three files are there.
    pub(crate) fn zenoh_settings(&self) -> Result<String, BusError> {
        for file in [self.ca(), self.certificate(), self.key()] {
            if !file.is_file() {
                return Err(BusError::Setting {
                    setting: "TLS directory",
                    value: self.dir.display().to_string(),
                    reason: format!(
                        "{} is missing (make them with `firefield certs new --out DIR`)",
                        file.display()
                    ),
                });
            }
        }
        let path = |p: PathBuf| serde_json::Value::String(p.display().to_string());
        Ok(serde_json::json!({
            "root_ca_certificate": path(self.ca()),
            "listen_certificate": path(self.certificate()),
            "listen_private_key": path(self.key()),
            "connect_certificate": path(self.certificate()),
            "connect_private_key": path(self.key()),
            "enable_mtls": true,
            "verify_name_on_connect": true,
        })
        .to_string())
    }
}

/// The key expressions of ROS 2 domain `domain` as rmw_zenoh uses them: the data keys
/// (`<domain>/<topic>/<type>/<hash>`), zenoh-ext's `@adv` keys below them (the
/// TRANSIENT_LOCAL caches, publisher and subscriber detection, heartbeats; a `@` chunk is
/// matched only by name, not by `**`), and the graph's liveliness tokens (`@ros2_lv/<domain>/...`).
#[must_use]
pub fn ros2_keys(domain: u32) -> Vec<String> {
    vec![
        format!("{domain}/**"),
        format!("{domain}/**/@adv/**"),
        format!("@ros2_lv/{domain}/**"),
    ]
}

/// Whether `role` may take part in a ROS 2 graph beside the firefield keys: the robot (its
/// drivers' sensors and TF), the edge (the face's maps, fires and plan) and operators (RViz2's
/// goals). A viewer watches only.
#[must_use]
pub const fn speaks_ros2(role: Role) -> bool {
    !matches!(role, Role::Viewer)
}

/// The router's access control: deny by default; every role may subscribe, query and
/// receive everything under `firefield/`, and publish (put, delete, answer queries, declare
/// liveliness tokens) only on [`Role::publishes`]. Subjects are matched by the common name of
/// their TLS certificate, so it applies to `tls/` links.
///
/// For each of `ros2_domains` (the ROS 2 face's), every role may also receive and subscribe
/// the domain's keys ([`ros2_keys`]), and the roles that [`speaks_ros2`] may publish on them:
/// ROS 2 topics are not split by role (a Spot driver's topics are its own to name).
#[must_use]
pub fn access_control(ros2_domains: &[u32]) -> serde_json::Value {
    let mut all = vec![keys::fleet_all()];
    let mut ros2 = Vec::new();
    for &domain in ros2_domains {
        ros2.extend(ros2_keys(domain));
    }
    all.extend(ros2.iter().cloned());
    let mut rules = vec![
        serde_json::json!({
            "id": "receive",
            "permission": "allow",
            "flows": ["egress"],
            "messages": [
                "put", "delete", "query", "reply", "declare_subscriber", "declare_queryable",
                "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"
            ],
            "key_exprs": all,
        }),
        serde_json::json!({
            "id": "subscribe",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": [
                "declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query"
            ],
            "key_exprs": all,
        }),
    ];
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for role in Role::ALL {
        subjects.push(serde_json::json!({
            "id": role.as_str(),
            "cert_common_names": [role.as_str()],
        }));
        let mut granted = vec!["receive".to_owned(), "subscribe".to_owned()];
        let mut keys = role.publishes();
        if speaks_ros2(role) {
            keys.extend(ros2.iter().cloned());
        }
        if !keys.is_empty() {
            let id = format!("publish as {role}");
            rules.push(serde_json::json!({
                "id": id,
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["put", "delete", "reply", "declare_queryable", "liveliness_token"],
                "key_exprs": keys,
            }));
            granted.push(id);
        }
        policies.push(serde_json::json!({
            "rules": granted,
            "subjects": [role.as_str()],
        }));
    }
    serde_json::json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// The files [`make_certs`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Certs {
    pub ca: PathBuf,
    /// `(role, certificate, key)`.
    pub roles: Vec<(Role, PathBuf, PathBuf)>,
}

/// Writes a development CA (`DIR/ca.pem`; its key is not kept) and, signed by it, a
/// certificate and key per role (`DIR/{role}.pem`, `DIR/{role}.key`, keys readable by the
/// owner only). Each certificate's common name is its role; it is valid for TLS client and
/// server use, for `localhost`, `127.0.0.1` and every name or address in `hosts` (the edge's,
/// so that robots verify it), from a year ago to two years ahead. Existing files are
/// replaced only with `overwrite`.
pub fn make_certs(dir: &Path, hosts: &[String], overwrite: bool) -> Result<Certs, String> {
    use rcgen::{
        BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, KeyPair,
        KeyUsagePurpose,
    };
    let fail = |what: &str, e: &dyn std::fmt::Display| format!("{what}: {e}");
    std::fs::create_dir_all(dir).map_err(|e| fail(&dir.display().to_string(), &e))?;
    let ca_path = dir.join("ca.pem");
    if !overwrite && ca_path.exists() {
        return Err(format!(
            "{} exists: give another --out, or --force to replace the certificates",
            ca_path.display()
        ));
    }
    let year = 1970
        + std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs() / 31_556_952);
    let year = i32::try_from(year).unwrap_or(2026);
    let validity = |p: &mut CertificateParams| {
        p.not_before = rcgen::date_time_ymd(year - 1, 1, 1);
        p.not_after = rcgen::date_time_ymd(year + 2, 1, 1);
    };

    let ca_key = KeyPair::generate().map_err(|e| fail("CA key", &e))?;
    let mut ca = CertificateParams::new(Vec::<String>::new()).map_err(|e| fail("CA", &e))?;
    ca.distinguished_name
        .push(DnType::CommonName, "firefield development CA");
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    validity(&mut ca);
    let ca_cert = ca.self_signed(&ca_key).map_err(|e| fail("CA", &e))?;
    write(&ca_path, ca_cert.pem().as_bytes(), false)?;

    let mut names = vec!["localhost".to_owned(), "127.0.0.1".to_owned()];
    names.extend(hosts.iter().cloned());
    let mut roles = Vec::new();
    for role in Role::ALL {
        let key = KeyPair::generate().map_err(|e| fail(role.as_str(), &e))?;
        let mut params = CertificateParams::new(names.clone())
            .map_err(|e| fail(&format!("{role} certificate"), &e))?;
        params
            .distinguished_name
            .push(DnType::CommonName, role.as_str());
        params.is_ca = IsCa::ExplicitNoCa;
        params.key_usages = vec![
            KeyUsagePurpose::DigitalSignature,
            KeyUsagePurpose::KeyEncipherment,
        ];
        params.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        validity(&mut params);
        let cert = params
            .signed_by(&key, &ca_cert, &ca_key)
            .map_err(|e| fail(&format!("{role} certificate"), &e))?;
        let cert_path = dir.join(format!("{role}.pem"));
        let key_path = dir.join(format!("{role}.key"));
        write(&cert_path, cert.pem().as_bytes(), false)?;
        write(&key_path, key.serialize_pem().as_bytes(), true)?;
        roles.push((role, cert_path, key_path));
    }
    Ok(Certs { ca: ca_path, roles })
}

fn write(path: &Path, bytes: &[u8], secret: bool) -> Result<(), String> {
    use std::io::Write as _;
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    if secret {
        use std::os::unix::fs::OpenOptionsExt as _;
        options.mode(0o600);
    }
    let _ = secret;
    let mut file = options
        .open(path)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    // An existing file keeps its mode on open: make it private again.
    #[cfg(unix)]
    if secret {
        use std::os::unix::fs::PermissionsExt as _;
        file.set_permissions(std::fs::Permissions::from_mode(0o600))
            .map_err(|e| format!("{}: {e}", path.display()))?;
    }
    file.write_all(bytes)
        .and_then(|()| file.sync_all())
        .map_err(|e| format!("{}: {e}", path.display()))
}
