//! `--ros2-config FILE.toml`: the ROS 2 face's topic names, frames and conversions. Every field
//! is optional; an unknown field is an error (a misspelt topic name must not be silently
//! ignored). docs/ros2.md lists them with their defaults.

use std::path::Path;

use serde::Deserialize;

/// The ROS 2 face's settings (`--ros2-config`), with their defaults.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ros2Config {
    /// The ROS domain (`--ros2-domain` and `ROS_DOMAIN_ID` override it).
    pub domain: Option<u32>,
    /// The node namespace, e.g. "/spot1" ("/" by default).
    pub namespace: String,
    /// The fixed frame firefield's maps are in.
    pub map_frame: String,
    /// The robot's body frame (its pose is `map_frame` -> `body_frame` from TF).
    pub body_frame: String,
    /// How far from a message's stamp a transform may be taken, in seconds (beyond the samples
    /// TF has for an edge); a message whose transform is further away is dropped and counted.
    pub tf_tolerance_s: f64,
    /// Kelvin per raw unit of a `16UC1`/`mono16` thermal image (0.1: decikelvin).
    pub thermal_scale: f64,
    /// Kelvin added after scaling a `16UC1`/`mono16` thermal image.
    pub thermal_offset: f64,
    /// Topic names (absolute, or relative to `namespace`).
    pub topics: Topics,
}

/// The topic names of the ROS 2 face.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Topics {
    pub thermal_image: String,
    pub thermal_camera_info: String,
    pub depth_image: String,
    pub depth_camera_info: String,
    pub lidar_points: String,
    pub tf: String,
    pub tf_static: String,
    pub goal_pose: String,
    pub occupancy: String,
    pub heat_flux: String,
    pub fires: String,
    pub plan: String,
}

impl Default for Topics {
    fn default() -> Self {
        Self {
            thermal_image: "/firefield/thermal/image".into(),
            thermal_camera_info: "/firefield/thermal/camera_info".into(),
            depth_image: "/firefield/depth/image".into(),
            depth_camera_info: "/firefield/depth/camera_info".into(),
            lidar_points: "/firefield/lidar/points".into(),
            tf: "/tf".into(),
            tf_static: "/tf_static".into(),
            goal_pose: "/goal_pose".into(),
            occupancy: "/firefield/occupancy".into(),
            heat_flux: "/firefield/heat_flux".into(),
            fires: "/firefield/fires".into(),
            plan: "/firefield/plan".into(),
        }
    }
}

impl Default for Ros2Config {
    fn default() -> Self {
        Self {
            domain: None,
            namespace: "/".into(),
            map_frame: "map".into(),
            body_frame: "body".into(),
            tf_tolerance_s: 0.1,
            thermal_scale: 0.1,
            thermal_offset: 0.0,
            topics: Topics::default(),
        }
    }
}

/// Why a `--ros2-config` file or value was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: line {line}: {message}")]
    Parse {
        path: String,
        line: usize,
        message: String,
    },
    #[error("{0}")]
    Invalid(String),
    #[error("ROS_DOMAIN_ID={0:?}: give a number from 0 to 232")]
    Domain(String),
}

/// The highest domain id rmw_zenoh accepts (ROS 2's limit for DDS interoperability).
pub const MAX_DOMAIN_ID: u32 = 232;

impl Ros2Config {
    /// Reads and checks a `--ros2-config` file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text).map_err(|e| match e {
            ConfigError::Parse { line, message, .. } => ConfigError::Parse {
                path: path.display().to_string(),
                line,
                message,
            },
            ConfigError::Invalid(why) => ConfigError::Invalid(format!("{}: {why}", path.display())),
            other => other,
        })
    }

    /// Parses and checks the TOML text of a `--ros2-config` file.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let config: Self = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: "--ros2-config".into(),
            line: e.span().map_or(0, |span| {
                text[..span.start.min(text.len())].matches('\n').count() + 1
            }),
            // One line: the message without the excerpt toml's Display adds.
            message: e.message().replace('\n', " "),
        })?;
        config.check()?;
        Ok(config)
    }

    fn check(&self) -> Result<(), ConfigError> {
        if !(self.tf_tolerance_s >= 0.0 && self.tf_tolerance_s.is_finite()) {
            return Err(ConfigError::Invalid(format!(
                "tf_tolerance_s = {}: give a finite number of seconds, 0 or more",
                self.tf_tolerance_s
            )));
        }
        if !(self.thermal_scale > 0.0 && self.thermal_scale.is_finite()) {
            return Err(ConfigError::Invalid(format!(
                "thermal_scale = {}: give a positive number of kelvin per raw unit",
                self.thermal_scale
            )));
        }
        if !self.thermal_offset.is_finite() {
            return Err(ConfigError::Invalid(format!(
                "thermal_offset = {}: give a finite number of kelvin",
                self.thermal_offset
            )));
        }
        if let Some(domain) = self.domain {
            if domain > MAX_DOMAIN_ID {
                return Err(ConfigError::Invalid(format!(
                    "domain = {domain}: give a number from 0 to {MAX_DOMAIN_ID}"
                )));
            }
        }
        for (what, frame) in [
            ("map_frame", &self.map_frame),
            ("body_frame", &self.body_frame),
        ] {
            if frame.is_empty() || frame.contains(char::is_whitespace) {
                return Err(ConfigError::Invalid(format!(
                    "{what} = {frame:?}: give a frame id without spaces"
                )));
            }
        }
        Ok(())
    }

    /// The domain to use: `--ros2-domain` if given, else the file's, else `ROS_DOMAIN_ID`
    /// (`ros_domain_id`, the variable's value if set), else 0.
    pub fn domain(
        &self,
        flag: Option<u32>,
        ros_domain_id: Option<&str>,
    ) -> Result<u32, ConfigError> {
        if let Some(domain) = flag.or(self.domain) {
            if domain > MAX_DOMAIN_ID {
                return Err(ConfigError::Invalid(format!(
                    "--ros2-domain {domain}: give a number from 0 to {MAX_DOMAIN_ID}"
                )));
            }
            return Ok(domain);
        }
        match ros_domain_id.map(str::trim) {
            None | Some("") => Ok(0),
            Some(text) => match text.parse::<u32>() {
                Ok(domain) if domain <= MAX_DOMAIN_ID => Ok(domain),
                _ => Err(ConfigError::Domain(text.to_owned())),
            },
        }
    }

    /// The absolute name of `topic`: as given when it starts with '/', else under the namespace.
    #[must_use]
    pub fn resolve(&self, topic: &str) -> String {
        if topic.starts_with('/') {
            return topic.to_owned();
        }
        let ns = self.namespace.trim_end_matches('/');
        format!("{ns}/{topic}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_field_is_optional_and_unknown_ones_are_refused() {
        assert_eq!(Ros2Config::parse("").unwrap(), Ros2Config::default());
        let c = Ros2Config::parse("map_frame = \"odom\"\n[topics]\nplan = \"nav/plan\"\n").unwrap();
        assert_eq!(c.map_frame, "odom");
        assert_eq!(c.topics.plan, "nav/plan");
        assert_eq!(c.topics.occupancy, "/firefield/occupancy");
        assert_eq!(c.resolve(&c.topics.plan), "/nav/plan");
        let err = Ros2Config::parse("[topics]\nocupancy = \"/x\"\n").unwrap_err();
        assert!(
            err.to_string().contains("line 2: unknown field `ocupancy`"),
            "{err}"
        );
        assert!(Ros2Config::parse("thermal_scale = 0.0").is_err());
        assert!(Ros2Config::parse("tf_tolerance_s = -1.0").is_err());
        assert!(Ros2Config::parse("domain = 300").is_err());
    }

    #[test]
    fn the_flag_wins_over_the_file_and_the_file_over_the_environment() {
        let c = Ros2Config::parse("domain = 7").unwrap();
        assert_eq!(c.domain(Some(3), Some("5")).unwrap(), 3);
        assert_eq!(c.domain(None, Some("5")).unwrap(), 7);
        let d = Ros2Config::default();
        assert_eq!(d.domain(None, Some("5")).unwrap(), 5);
        assert_eq!(d.domain(None, None).unwrap(), 0);
        assert_eq!(d.domain(None, Some("")).unwrap(), 0);
        assert!(d.domain(None, Some("five")).is_err());
        assert!(d.domain(None, Some("233")).is_err());
        assert!(d.domain(Some(233), None).is_err());
    }
}
