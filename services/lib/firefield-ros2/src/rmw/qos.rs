//! The QoS chunk of a liveliness token: rmw's policies, durations and profiles, and
//! rmw_zenoh_cpp's `qos_to_keyexpr` / `keyexpr_to_qos` layout.

use super::RmwError;

/// `rmw_qos_reliability_policy_t` (the numbers are rmw's and go into the QoS chunk).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reliability {
    /// `RMW_QOS_POLICY_RELIABILITY_SYSTEM_DEFAULT` (0); rmw_zenoh_cpp makes it reliable.
    SystemDefault,
    /// `RMW_QOS_POLICY_RELIABILITY_RELIABLE` (1).
    Reliable,
    /// `RMW_QOS_POLICY_RELIABILITY_BEST_EFFORT` (2).
    BestEffort,
}

/// `rmw_qos_durability_policy_t` (the numbers are rmw's and go into the QoS chunk).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Durability {
    /// `RMW_QOS_POLICY_DURABILITY_SYSTEM_DEFAULT` (0); rmw_zenoh_cpp makes it volatile.
    SystemDefault,
    /// `RMW_QOS_POLICY_DURABILITY_TRANSIENT_LOCAL` (1): late joiners get the last `depth`
    /// samples.
    TransientLocal,
    /// `RMW_QOS_POLICY_DURABILITY_VOLATILE` (2).
    Volatile,
}

/// `rmw_qos_history_policy_t` (the numbers are rmw's and go into the QoS chunk).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum History {
    /// `RMW_QOS_POLICY_HISTORY_SYSTEM_DEFAULT` (0); rmw_zenoh_cpp makes it keep-last.
    SystemDefault,
    /// `RMW_QOS_POLICY_HISTORY_KEEP_LAST` (1): the last `depth` samples.
    KeepLast,
    /// `RMW_QOS_POLICY_HISTORY_KEEP_ALL` (2).
    KeepAll,
}

/// `rmw_qos_liveliness_policy_t` (the numbers are rmw's and go into the QoS chunk; 2, the
/// deprecated `MANUAL_BY_NODE`, is not accepted by rmw_zenoh_cpp's parser either).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Liveliness {
    /// `RMW_QOS_POLICY_LIVELINESS_SYSTEM_DEFAULT` (0); rmw_zenoh_cpp makes it automatic.
    SystemDefault,
    /// `RMW_QOS_POLICY_LIVELINESS_AUTOMATIC` (1).
    Automatic,
    /// `RMW_QOS_POLICY_LIVELINESS_MANUAL_BY_TOPIC` (3).
    ManualByTopic,
}

impl Reliability {
    /// rmw's number for this policy.
    #[must_use]
    pub const fn code(self) -> u64 {
        match self {
            Self::SystemDefault => 0,
            Self::Reliable => 1,
            Self::BestEffort => 2,
        }
    }

    /// The policy with rmw's number `code`.
    #[must_use]
    pub const fn from_code(code: u64) -> Option<Self> {
        match code {
            0 => Some(Self::SystemDefault),
            1 => Some(Self::Reliable),
            2 => Some(Self::BestEffort),
            _ => None,
        }
    }
}

impl Durability {
    /// rmw's number for this policy.
    #[must_use]
    pub const fn code(self) -> u64 {
        match self {
            Self::SystemDefault => 0,
            Self::TransientLocal => 1,
            Self::Volatile => 2,
        }
    }

    /// The policy with rmw's number `code`.
    #[must_use]
    pub const fn from_code(code: u64) -> Option<Self> {
        match code {
            0 => Some(Self::SystemDefault),
            1 => Some(Self::TransientLocal),
            2 => Some(Self::Volatile),
            _ => None,
        }
    }
}

impl History {
    /// rmw's number for this policy.
    #[must_use]
    pub const fn code(self) -> u64 {
        match self {
            Self::SystemDefault => 0,
            Self::KeepLast => 1,
            Self::KeepAll => 2,
        }
    }

    /// The policy with rmw's number `code`.
    #[must_use]
    pub const fn from_code(code: u64) -> Option<Self> {
        match code {
            0 => Some(Self::SystemDefault),
            1 => Some(Self::KeepLast),
            2 => Some(Self::KeepAll),
            _ => None,
        }
    }
}

impl Liveliness {
    /// rmw's number for this policy.
    #[must_use]
    pub const fn code(self) -> u64 {
        match self {
            Self::SystemDefault => 0,
            Self::Automatic => 1,
            Self::ManualByTopic => 3,
        }
    }

    /// The policy with rmw's number `code`.
    #[must_use]
    pub const fn from_code(code: u64) -> Option<Self> {
        match code {
            0 => Some(Self::SystemDefault),
            1 => Some(Self::Automatic),
            3 => Some(Self::ManualByTopic),
            _ => None,
        }
    }
}

/// `rmw_time_t`: seconds and nanoseconds, kept as rmw keeps them (not normalised), so that a
/// token's values survive a round trip.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct RmwDuration {
    /// Whole seconds.
    pub sec: u64,
    /// Nanoseconds (rmw does not require them below 10⁹).
    pub nsec: u64,
}

impl RmwDuration {
    /// `RMW_DURATION_INFINITE`: {9223372036 s, 854775807 ns}, i.e. `i64::MAX` ns.
    pub const INFINITE: Self = Self {
        sec: 9_223_372_036,
        nsec: 854_775_807,
    };

    /// `RMW_DURATION_UNSPECIFIED` (`RMW_QOS_DEADLINE_DEFAULT` and the others): {0, 0}, which
    /// rmw_zenoh_cpp replaces by [`RmwDuration::INFINITE`].
    pub const UNSPECIFIED: Self = Self { sec: 0, nsec: 0 };
}

/// A QoS profile as rmw_zenoh_cpp writes it into a liveliness token (`rmw_qos_profile_t`
/// without the `avoid_ros_namespace_conventions` flag, which is not in the token).
///
/// The chunk leaves every value empty where it equals [`Qos::RMW_ZENOH_DEFAULT`], so
/// `:1:,1:,:,:,,` is reliable, transient local, keep last 1 and the rest at their defaults.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Qos {
    /// Reliability.
    pub reliability: Reliability,
    /// Durability.
    pub durability: Durability,
    /// History kind.
    pub history: History,
    /// History depth (0 means the rmw default, 42 for rmw_zenoh_cpp).
    pub depth: u64,
    /// Deadline.
    pub deadline: RmwDuration,
    /// Lifespan.
    pub lifespan: RmwDuration,
    /// Liveliness kind.
    pub liveliness: Liveliness,
    /// Liveliness lease duration.
    pub lease: RmwDuration,
}

impl Default for Qos {
    /// [`Qos::default_profile`].
    fn default() -> Self {
        Self::default_profile()
    }
}

impl Qos {
    /// rmw_zenoh_cpp's own default profile (`QoS::default_qos()`): what an empty value in the
    /// chunk means. Reliable, volatile, keep last 42, infinite deadline, lifespan and lease,
    /// automatic liveliness.
    pub const RMW_ZENOH_DEFAULT: Self = Self {
        reliability: Reliability::Reliable,
        durability: Durability::Volatile,
        history: History::KeepLast,
        depth: 42,
        deadline: RmwDuration::INFINITE,
        lifespan: RmwDuration::INFINITE,
        liveliness: Liveliness::Automatic,
        lease: RmwDuration::INFINITE,
    };

    /// ROS's sensor data profile (`rmw_qos_profile_sensor_data`): best effort, volatile,
    /// keep last 5. Chunk `2::,5:,:,:,,`.
    #[must_use]
    pub const fn sensor_data() -> Self {
        Self {
            reliability: Reliability::BestEffort,
            depth: 5,
            ..Self::RMW_ZENOH_DEFAULT
        }
    }

    /// ROS's default profile (`rmw_qos_profile_default`, rclcpp's `QoS(10)`): reliable,
    /// volatile, keep last 10. Chunk `::,10:,:,:,,`.
    #[must_use]
    pub const fn default_profile() -> Self {
        Self {
            depth: 10,
            ..Self::RMW_ZENOH_DEFAULT
        }
    }

    /// The map profile (nav2's map server, RViz's map display): reliable, transient local,
    /// keep last 1, so a late subscriber gets the current map. Chunk `:1:,1:,:,:,,`.
    #[must_use]
    pub const fn map() -> Self {
        Self {
            durability: Durability::TransientLocal,
            depth: 1,
            ..Self::RMW_ZENOH_DEFAULT
        }
    }

    /// This profile as rmw_zenoh_cpp adapts it before declaring an entity
    /// (`QoS::best_available_qos`): system defaults become rmw_zenoh_cpp's defaults, a depth of
    /// 0 becomes 42 and unspecified durations ({0, 0}) become infinite. [`Entity::new`] applies
    /// it, so tokens carry what rmw_zenoh_cpp would put there.
    ///
    /// [`Entity::new`]: super::Entity::new
    #[must_use]
    pub fn adapted(self) -> Self {
        let d = Self::RMW_ZENOH_DEFAULT;
        let duration = |t: RmwDuration, default: RmwDuration| {
            if t == RmwDuration::UNSPECIFIED {
                default
            } else {
                t
            }
        };
        Self {
            reliability: match self.reliability {
                Reliability::SystemDefault => d.reliability,
                other => other,
            },
            durability: match self.durability {
                Durability::SystemDefault => d.durability,
                other => other,
            },
            history: match self.history {
                History::SystemDefault => d.history,
                other => other,
            },
            depth: if self.depth == 0 { d.depth } else { self.depth },
            deadline: duration(self.deadline, d.deadline),
            lifespan: duration(self.lifespan, d.lifespan),
            liveliness: match self.liveliness {
                Liveliness::SystemDefault => d.liveliness,
                other => other,
            },
            lease: duration(self.lease, d.lease),
        }
    }

    /// The QoS chunk of a liveliness token (rmw_zenoh_cpp's `qos_to_keyexpr`):
    /// `<reliability>:<durability>:<history>,<depth>:<deadline s>,<deadline ns>:`
    /// `<lifespan s>,<lifespan ns>:<liveliness>,<lease s>,<lease ns>`, each value empty where
    /// it equals [`Qos::RMW_ZENOH_DEFAULT`]'s.
    #[must_use]
    pub fn to_keyexpr(&self) -> String {
        fn value(out: &mut String, v: u64, default: u64) {
            if v != default {
                out.push_str(&v.to_string());
            }
        }
        let d = Self::RMW_ZENOH_DEFAULT;
        let mut s = String::with_capacity(32);
        value(&mut s, self.reliability.code(), d.reliability.code());
        s.push(':');
        value(&mut s, self.durability.code(), d.durability.code());
        s.push(':');
        value(&mut s, self.history.code(), d.history.code());
        s.push(',');
        value(&mut s, self.depth, d.depth);
        s.push(':');
        value(&mut s, self.deadline.sec, d.deadline.sec);
        s.push(',');
        value(&mut s, self.deadline.nsec, d.deadline.nsec);
        s.push(':');
        value(&mut s, self.lifespan.sec, d.lifespan.sec);
        s.push(',');
        value(&mut s, self.lifespan.nsec, d.lifespan.nsec);
        s.push(':');
        value(&mut s, self.liveliness.code(), d.liveliness.code());
        s.push(',');
        value(&mut s, self.lease.sec, d.lease.sec);
        s.push(',');
        value(&mut s, self.lease.nsec, d.lease.nsec);
        s
    }

    /// Reads a QoS chunk written by [`Qos::to_keyexpr`] or by another participant
    /// (rmw_zenoh_cpp's `keyexpr_to_qos`): an empty value is [`Qos::RMW_ZENOH_DEFAULT`]'s.
    /// Stricter than rmw_zenoh_cpp on junk: the number of fields must be exact, numbers are
    /// plain decimal digits, and unknown policy numbers (rmw's `UNKNOWN`, `BEST_AVAILABLE`,
    /// the deprecated `MANUAL_BY_NODE`) are errors.
    pub fn from_keyexpr(keyexpr: &str) -> Result<Self, RmwError> {
        let err = |reason: String| RmwError::Qos {
            keyexpr: keyexpr.to_owned(),
            reason,
        };
        let [
            reliability,
            durability,
            history,
            deadline,
            lifespan,
            liveliness,
        ] = fields::<6>(keyexpr, ':')
            .map_err(|n| err(format!("{n} ':'-separated fields, expected 6")))?;
        let values = |field: &'static str, n: usize| {
            move |got: usize| {
                err(format!(
                    "{field} has {got} ','-separated values, expected {n}"
                ))
            }
        };
        let [h, depth] = fields::<2>(history, ',').map_err(values("history", 2))?;
        let [dl_s, dl_ns] = fields::<2>(deadline, ',').map_err(values("deadline", 2))?;
        let [ls_s, ls_ns] = fields::<2>(lifespan, ',').map_err(values("lifespan", 2))?;
        let [lv, lease_s, lease_ns] =
            fields::<3>(liveliness, ',').map_err(values("liveliness", 3))?;
        let number = |field: &'static str, s: &str, default: u64| -> Result<u64, RmwError> {
            if s.is_empty() {
                return Ok(default);
            }
            if !s.bytes().all(|b| b.is_ascii_digit()) {
                return Err(err(format!("{field} {s:?} is not a decimal number")));
            }
            s.parse::<u64>()
                .map_err(|e| err(format!("{field} {s:?}: {e}")))
        };
        let unknown = |field: &'static str, code: u64| err(format!("unknown {field} {code}"));
        let d = Self::RMW_ZENOH_DEFAULT;

        let code = number("reliability", reliability, d.reliability.code())?;
        let reliability =
            Reliability::from_code(code).ok_or_else(|| unknown("reliability", code))?;
        let code = number("durability", durability, d.durability.code())?;
        let durability = Durability::from_code(code).ok_or_else(|| unknown("durability", code))?;
        let code = number("history", h, d.history.code())?;
        let history = History::from_code(code).ok_or_else(|| unknown("history", code))?;
        let code = number("liveliness", lv, d.liveliness.code())?;
        let liveliness = Liveliness::from_code(code).ok_or_else(|| unknown("liveliness", code))?;
        Ok(Self {
            reliability,
            durability,
            history,
            depth: number("depth", depth, d.depth)?,
            deadline: RmwDuration {
                sec: number("deadline seconds", dl_s, d.deadline.sec)?,
                nsec: number("deadline nanoseconds", dl_ns, d.deadline.nsec)?,
            },
            lifespan: RmwDuration {
                sec: number("lifespan seconds", ls_s, d.lifespan.sec)?,
                nsec: number("lifespan nanoseconds", ls_ns, d.lifespan.nsec)?,
            },
            liveliness,
            lease: RmwDuration {
                sec: number("lease seconds", lease_s, d.lease.sec)?,
                nsec: number("lease nanoseconds", lease_ns, d.lease.nsec)?,
            },
        })
    }
}

/// `s` split at `sep` into exactly `N` fields, or the number of fields it has.
fn fields<const N: usize>(s: &str, sep: char) -> Result<[&str; N], usize> {
    let v: Vec<&str> = s.split(sep).collect();
    <[&str; N]>::try_from(v).map_err(|v| v.len())
}
