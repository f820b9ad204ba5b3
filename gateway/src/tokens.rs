//! Bearer tokens: a TOML file of `[[token]] name, role, sha256`, checked in constant time.
//!
//! Only the SHA-256 of each token is on disk; a token is a random 256-bit secret, so its hash
//! cannot be reversed and needs no salt.

use std::fmt;
use std::path::Path;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use subtle::ConstantTimeEq;

/// What a token may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Reads state, maps and the stream.
    Viewer,
    /// Also sends goals, stops, config and operator fires.
    Operator,
}

impl Role {
    /// The name in the tokens file and in answers.
    #[must_use]
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::Viewer => "viewer",
            Self::Operator => "operator",
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Role {
    type Err = TokenError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "viewer" => Ok(Self::Viewer),
            "operator" => Ok(Self::Operator),
            other => Err(TokenError::Role(other.to_owned())),
        }
    }
}

/// Why a tokens file or a new token was refused.
#[derive(Debug, thiserror::Error)]
pub enum TokenError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("not a tokens file: {0}")]
    Toml(String),
    #[error("token {index} ({name:?}): {reason}")]
    Entry {
        index: usize,
        name: String,
        reason: String,
    },
    #[error("the tokens file has no [[token]] entry: nobody could use the gateway")]
    Empty,
    #[error("role {0:?}: expected \"viewer\" or \"operator\"")]
    Role(String),
    #[error("token name {0:?}: give 1 to 64 printable characters")]
    Name(String),
    #[error("no randomness from the operating system: {0}")]
    Random(String),
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct FileEntry {
    name: String,
    role: Role,
    sha256: String,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default)]
    token: Vec<FileEntry>,
}

/// One accepted token, by its hash.
#[derive(Clone)]
struct Entry {
    name: String,
    role: Role,
    sha256: [u8; 32],
}

/// The tokens a gateway accepts.
#[derive(Clone)]
pub struct Tokens {
    entries: Vec<Entry>,
}

impl fmt::Debug for Tokens {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Names and roles only: the hashes stay out of logs.
        f.debug_list()
            .entries(self.entries.iter().map(|e| (&e.name, e.role)))
            .finish()
    }
}

/// Who presented a valid token.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Holder {
    /// The token's name in the file.
    pub name: String,
    pub role: Role,
}

fn check_name(name: &str) -> Result<(), TokenError> {
    let ok = !name.is_empty() && name.chars().count() <= 64 && !name.chars().any(char::is_control);
    if ok {
        Ok(())
    } else {
        Err(TokenError::Name(name.to_owned()))
    }
}

fn digest(token: &str) -> [u8; 32] {
    Sha256::digest(token.as_bytes()).into()
}

impl Tokens {
    /// Parses a tokens file's text.
    pub fn from_toml(text: &str) -> Result<Self, TokenError> {
        let file: File = toml::from_str(text).map_err(|e| TokenError::Toml(e.to_string()))?;
        let mut entries: Vec<Entry> = Vec::with_capacity(file.token.len());
        for (index, e) in file.token.into_iter().enumerate() {
            let refuse = |reason: String| TokenError::Entry {
                index,
                name: e.name.clone(),
                reason,
            };
            check_name(&e.name).map_err(|err| refuse(err.to_string()))?;
            let mut sha256 = [0_u8; 32];
            hex::decode_to_slice(e.sha256.trim(), &mut sha256).map_err(|err| {
                refuse(format!(
                    "sha256 must be 64 hex digits (the SHA-256 of the token): {err}"
                ))
            })?;
            if entries.iter().any(|other| other.sha256 == sha256) {
                return Err(refuse("the same token is listed twice".to_owned()));
            }
            entries.push(Entry {
                name: e.name,
                role: e.role,
                sha256,
            });
        }
        if entries.is_empty() {
            return Err(TokenError::Empty);
        }
        Ok(Self { entries })
    }

    /// Reads and parses a tokens file.
    pub fn load(path: &Path) -> Result<Self, TokenError> {
        let text = std::fs::read_to_string(path).map_err(|source| TokenError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml(&text)
    }

    /// How many tokens are accepted.
    #[must_use]
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Never true: a file without tokens is refused.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Who holds `token`, if anyone. Every entry is compared, each in constant time, so the
    /// time taken says nothing about how close a guess was.
    #[must_use]
    pub fn verify(&self, token: &str) -> Option<Holder> {
        let presented = digest(token);
        let mut found = None;
        for (i, e) in self.entries.iter().enumerate() {
            let equal: bool = presented.ct_eq(&e.sha256).into();
            if equal && found.is_none() {
                found = Some(i);
            }
        }
        let e = self.entries.get(found?)?;
        Some(Holder {
            name: e.name.clone(),
            role: e.role,
        })
    }
}

/// A new random token (`ff_` and 43 URL-safe base64 characters: 256 bits).
pub fn new_token() -> Result<String, TokenError> {
    use base64::Engine as _;
    let mut secret = [0_u8; 32];
    getrandom::fill(&mut secret).map_err(|e| TokenError::Random(e.to_string()))?;
    Ok(format!(
        "ff_{}",
        base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(secret)
    ))
}

/// The `[[token]]` entry of the tokens file for `token`.
pub fn entry(name: &str, role: Role, token: &str) -> Result<String, TokenError> {
    check_name(name)?;
    let file = File {
        token: vec![FileEntry {
            name: name.to_owned(),
            role,
            sha256: hex::encode(digest(token)),
        }],
    };
    toml::to_string(&file).map_err(|e| TokenError::Toml(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_new_token_verifies_through_its_entry() {
        let token = new_token().unwrap();
        assert!(token.starts_with("ff_") && token.len() == 46, "{token}");
        assert_ne!(token, new_token().unwrap());
        let text = entry("alice", Role::Operator, &token).unwrap();
        assert!(text.starts_with("[[token]]"), "{text}");
        assert!(
            !text.contains(&token),
            "no plaintext secret on disk: {text}"
        );
        let tokens = Tokens::from_toml(&text).unwrap();
        assert_eq!(
            tokens.verify(&token),
            Some(Holder {
                name: "alice".into(),
                role: Role::Operator
            })
        );
        assert_eq!(tokens.verify("ff_wrong"), None);
        assert_eq!(tokens.verify(""), None);
    }

    #[test]
    fn the_known_sha256_of_a_token_is_accepted() {
        // sha256("secret") from coreutils' sha256sum.
        let text = r#"
            [[token]]
            name = "viewer-1"
            role = "viewer"
            sha256 = "2bb80d537b1da3e38bd30361aa855686bde0eacd7162fef6a25fe97bf527a25b"
        "#;
        let tokens = Tokens::from_toml(text).unwrap();
        assert_eq!(tokens.verify("secret").unwrap().role, Role::Viewer);
        assert!(tokens.verify("Secret").is_none());
    }

    #[test]
    fn bad_files_are_refused_with_a_reason() {
        let cases = [
            ("", "no [[token]] entry"),
            (
                "[[token]]\nname = \"a\"\nrole = \"admin\"\nsha256 = \"00\"\n",
                "admin",
            ),
            (
                "[[token]]\nname = \"a\"\nrole = \"viewer\"\nsha256 = \"zz\"\n",
                "64 hex digits",
            ),
            (
                "[[token]]\nname = \"\"\nrole = \"viewer\"\nsha256 = \"00\"\n",
                "printable",
            ),
            ("[[token]]\nname = \"a\"\nrole = \"viewer\"\n", "sha256"),
            (
                "[[token]]\nname = \"a\"\nrole = \"viewer\"\nsha256 = \"00\"\nsecret = \"x\"\n",
                "secret",
            ),
            ("token = 3", "not a tokens file"),
        ];
        for (text, expected) in cases {
            let e = Tokens::from_toml(text).unwrap_err().to_string();
            assert!(e.contains(expected), "{text:?}: {e}");
        }
        let one = entry("a", Role::Viewer, "t").unwrap();
        let twice = format!("{one}{}", entry("b", Role::Operator, "t").unwrap());
        let e = Tokens::from_toml(&twice).unwrap_err().to_string();
        assert!(e.contains("twice"), "{e}");
        assert!(entry("", Role::Viewer, "t").is_err());
        assert!(entry("a\nb", Role::Viewer, "t").is_err());
    }
}
