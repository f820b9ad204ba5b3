//! [`BusError`]: why the bus refused to open, declare or publish.

use std::fmt;
use std::path::PathBuf;

use firefield_proto::ProtoError;

/// Why the bus refused something. Every message is one line that names the file, the setting,
/// or the key involved.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BusError {
    /// The Zenoh configuration file could not be read or parsed.
    #[error("zenoh config {}: {reason}", path.display())]
    ConfigFile {
        /// The file given in [`crate::BusConfig::zenoh_config`].
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// A limits file ([`crate::KeyLimits`]) could not be read or was refused.
    #[error("limits {origin}: {reason}")]
    Limits {
        /// The file (or whatever the text came from).
        origin: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A setting of [`crate::BusConfig`] (an endpoint, the mode) was refused.
    #[error("invalid {setting} {value:?}: {reason}")]
    Setting {
        /// The setting: `listen endpoint`, `connect endpoint`, `mode`, ...
        setting: &'static str,
        /// The refused value.
        value: String,
        /// Why.
        reason: String,
    },
    /// Zenoh could not open the session (e.g. a listen port is taken, a host does not
    /// resolve).
    #[error("cannot open the zenoh session (listen {listen}, connect {connect}): {reason}")]
    Open {
        /// The listen endpoints in force (after the file and the settings).
        listen: String,
        /// The connect endpoints in force.
        connect: String,
        /// Zenoh's reason.
        reason: String,
    },
    /// Zenoh refused to declare a publisher, subscriber, queryable or token.
    #[error("cannot declare {what} on {key}: {reason}")]
    Declare {
        /// `publisher`, `subscriber`, `queryable`, `liveliness token`.
        what: &'static str,
        /// The key expression.
        key: String,
        /// Zenoh's reason.
        reason: String,
    },
    /// A message was refused before it was sent: it does not validate, does not encode, or
    /// names another robot than the key.
    #[error("refusing to publish on {key}: {source}")]
    Invalid {
        /// The key it was meant for.
        key: String,
        /// What is wrong with the message.
        source: ProtoError,
    },
    /// Zenoh failed to send a sample.
    #[error("cannot publish on {key}: {reason}")]
    Put {
        /// The key.
        key: String,
        /// Zenoh's reason.
        reason: String,
    },
}

/// Renders an error from outside (zenoh, io, json5) as one line, without the source
/// locations Zenoh appends (`... at /path/to/zenoh/src/lib.rs:183.`).
pub(crate) fn one_line(e: impl fmt::Display) -> String {
    let text = e.to_string();
    let mut words: Vec<String> = Vec::new();
    for word in text.split_whitespace() {
        if let Some(tail) = source_location_tail(word) {
            if words.last().is_some_and(|w| w == "at") {
                words.pop();
            }
            // Keep the brackets the location closed, drop its full stop.
            let closing = tail.trim_start_matches('.');
            if !closing.is_empty() {
                match words.last_mut() {
                    Some(last) => last.push_str(closing),
                    None => words.push(closing.to_owned()),
                }
            }
            continue;
        }
        words.push(word.to_owned());
    }
    words.join(" ")
}

/// For a word like `/src/zenoh/lib.rs:183.]`, the characters after the line number (`.]`).
fn source_location_tail(word: &str) -> Option<&str> {
    let (path, after) = word.split_once(".rs:")?;
    if !path.contains('/') {
        return None;
    }
    let tail = after.trim_start_matches(|c: char| c.is_ascii_digit());
    (tail.len() < after.len()).then_some(tail)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_are_one_line() {
        assert_eq!(
            one_line("first line\n  second line\r\n"),
            "first line second line"
        );
    }

    #[test]
    fn zenoh_source_locations_are_dropped() {
        let zenoh = "Can not create a new TCP listener bound to tcp/127.0.0.1:39061: \
                     [127.0.0.1:39061: Address already in use (os error 98) at \
                     /root/.cargo/registry/src/zenoh-link-commons-1.10.2/src/tcp.rs:61.] at \
                     /root/.cargo/registry/src/zenoh-link-tcp-1.10.2/src/unicast.rs:338.";
        assert_eq!(
            one_line(zenoh),
            "Can not create a new TCP listener bound to tcp/127.0.0.1:39061: \
             [127.0.0.1:39061: Address already in use (os error 98)]"
        );
        // Words that merely look alike stay.
        assert_eq!(one_line("see main.rs:12 at noon"), "see main.rs:12 at noon");
    }
}
