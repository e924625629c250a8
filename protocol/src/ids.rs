//! Identifiers that travel inside key expressions. Each is a validated newtype that
//! round-trips through `Display` / `FromStr`.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// An id that cannot be used inside a key expression.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IdError {
    /// Empty string.
    #[error("{kind} is empty")]
    Empty {
        /// Which id.
        kind: &'static str,
    },
    /// Longer than [`MAX_ID_LEN`].
    #[error("{kind} is {len} characters long, over the limit of {MAX_ID_LEN}")]
    TooLong {
        /// Which id.
        kind: &'static str,
        /// Its length.
        len: usize,
    },
    /// Contains a character reserved by key expressions, whitespace or a control character.
    #[error("{kind} {value:?} contains {ch:?}, which is not allowed in an id")]
    BadChar {
        /// Which id.
        kind: &'static str,
        /// The offending id.
        value: String,
        /// The offending character.
        ch: char,
    },
    /// Not a well-formed value of its kind (e.g. a hash that is not 64 hex digits).
    #[error("{kind} {value:?} is malformed: {why}")]
    Malformed {
        /// Which id.
        kind: &'static str,
        /// The offending id.
        value: String,
        /// What is wrong.
        why: &'static str,
    },
}

/// Longest accepted id.
pub const MAX_ID_LEN: usize = 128;

fn validate(kind: &'static str, s: &str) -> Result<(), IdError> {
    if s.is_empty() {
        return Err(IdError::Empty { kind });
    }
    if s.len() > MAX_ID_LEN {
        return Err(IdError::TooLong { kind, len: s.len() });
    }
    if let Some(ch) = s.chars().find(|c| {
        matches!(c, '/' | '*' | '$' | '#' | '?' | '@') || c.is_whitespace() || c.is_control()
    }) {
        return Err(IdError::BadChar { kind, value: s.to_string(), ch });
    }
    Ok(())
}

macro_rules! string_id {
    ($(#[$doc:meta])* $name:ident, $kind:literal) => {
        $(#[$doc])*
        #[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
        #[serde(try_from = "String", into = "String")]
        pub struct $name(String);

        impl $name {
            /// Validates `s` as this id.
            pub fn new(s: impl Into<String>) -> Result<Self, IdError> {
                let s = s.into();
                validate($kind, &s)?;
                Ok($name(s))
            }

            /// The id as a string slice.
            pub fn as_str(&self) -> &str {
                &self.0
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(&self.0)
            }
        }

        impl FromStr for $name {
            type Err = IdError;
            fn from_str(s: &str) -> Result<Self, IdError> {
                $name::new(s)
            }
        }

        impl TryFrom<String> for $name {
            type Error = IdError;
            fn try_from(s: String) -> Result<Self, IdError> {
                $name::new(s)
            }
        }

        impl From<$name> for String {
            fn from(id: $name) -> String {
                id.0
            }
        }
    };
}

string_id!(
    /// A job (one submitted request).
    JobId,
    "job id"
);
string_id!(
    /// A worker process.
    WorkerId,
    "worker id"
);

/// Hex BLAKE3 of the effective parameters (64 lowercase hex digits).
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct ParamsHash(String);

impl ParamsHash {
    /// Validates a 64-digit lowercase hex string.
    pub fn new(s: impl Into<String>) -> Result<Self, IdError> {
        let s = s.into();
        if s.len() != 64 || !s.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b)) {
            return Err(IdError::Malformed {
                kind: "params hash",
                value: s,
                why: "expected 64 lowercase hex digits",
            });
        }
        Ok(ParamsHash(s))
    }

    /// The hash as hex.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// All zeros: the placeholder of jobs that have no parameters (benchmark no-ops).
    pub fn zero() -> ParamsHash {
        ParamsHash("0".repeat(64))
    }
}

impl fmt::Display for ParamsHash {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl FromStr for ParamsHash {
    type Err = IdError;
    fn from_str(s: &str) -> Result<Self, IdError> {
        ParamsHash::new(s)
    }
}

impl TryFrom<String> for ParamsHash {
    type Error = IdError;
    fn try_from(s: String) -> Result<Self, IdError> {
        ParamsHash::new(s)
    }
}

impl From<ParamsHash> for String {
    fn from(h: ParamsHash) -> String {
        h.0
    }
}

/// The pipeline stage a task belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum TaskStage {
    /// Mass properties and stable poses (one task).
    Prepare,
    /// Antipodal sampling, round `n`.
    Sample(u32),
    /// Collision checks and crane grasps.
    Collide,
    /// Monte-Carlo robust quality.
    Robust,
    /// Benchmark no-op work.
    Noop,
}

impl fmt::Display for TaskStage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TaskStage::Prepare => f.write_str("prepare"),
            TaskStage::Sample(r) => write!(f, "sample-{r}"),
            TaskStage::Collide => f.write_str("collide"),
            TaskStage::Robust => f.write_str("robust"),
            TaskStage::Noop => f.write_str("noop"),
        }
    }
}

impl FromStr for TaskStage {
    type Err = IdError;
    fn from_str(s: &str) -> Result<Self, IdError> {
        let bad = |why| IdError::Malformed { kind: "task stage", value: s.to_string(), why };
        match s {
            "prepare" => Ok(TaskStage::Prepare),
            "collide" => Ok(TaskStage::Collide),
            "robust" => Ok(TaskStage::Robust),
            "noop" => Ok(TaskStage::Noop),
            _ => {
                let round = s.strip_prefix("sample-").ok_or(bad("unknown stage"))?;
                if round.is_empty() || !round.bytes().all(|b| b.is_ascii_digit()) {
                    return Err(bad("sample round is not a number"));
                }
                round.parse().map(TaskStage::Sample).map_err(|_| bad("sample round overflows"))
            }
        }
    }
}

/// The identity of a task: `(stage, job, chunk)`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct TaskId {
    /// Job the task belongs to.
    pub job: JobId,
    /// Stage.
    pub stage: TaskStage,
    /// Chunk index within the stage.
    pub chunk: u32,
}

impl fmt::Display for TaskId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}/{}", self.stage, self.job, self.chunk)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_reject_key_expression_characters() {
        for bad in ["a/b", "a*", "$x", "#", "q?", "me@host", "", "a b", "tab\t"] {
            assert!(JobId::new(bad).is_err(), "{bad:?} accepted");
            assert!(WorkerId::new(bad).is_err(), "{bad:?} accepted");
        }
        assert!(JobId::new("x".repeat(MAX_ID_LEN + 1)).is_err());
        let e = JobId::new("a/b").unwrap_err().to_string();
        assert!(e.contains("'/'"), "{e}");
        let id: JobId = "j-0123abcd".parse().unwrap();
        assert_eq!(id.to_string().parse::<JobId>().unwrap(), id);
    }

    #[test]
    fn stages_round_trip() {
        for s in [
            TaskStage::Prepare,
            TaskStage::Sample(0),
            TaskStage::Sample(12),
            TaskStage::Collide,
            TaskStage::Robust,
            TaskStage::Noop,
        ] {
            assert_eq!(s.to_string().parse::<TaskStage>().unwrap(), s);
        }
        for bad in ["sample-", "sample-x", "sample-+1", "Prepare", "sample-99999999999"] {
            assert!(bad.parse::<TaskStage>().is_err(), "{bad}");
        }
    }

    #[test]
    fn params_hash_is_64_lowercase_hex() {
        assert!(ParamsHash::new("a".repeat(64)).is_ok());
        assert!(ParamsHash::new("A".repeat(64)).is_err());
        assert!(ParamsHash::new("a".repeat(63)).is_err());
        assert!(ParamsHash::new(format!("{}g", "a".repeat(63))).is_err());
    }

    #[test]
    fn serde_validates_ids() {
        let ok: JobId = serde_json::from_str("\"j-1\"").unwrap();
        assert_eq!(ok.as_str(), "j-1");
        assert!(serde_json::from_str::<JobId>("\"j/1\"").is_err());
    }
}
