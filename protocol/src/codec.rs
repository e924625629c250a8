//! The message codec: one format-version byte, then bincode 2 (standard config, size
//! limited). A message of another version is refused, never misread.

use serde::Serialize;
use serde::de::DeserializeOwned;

/// Current wire format version.
pub const FORMAT_VERSION: u8 = 1;

/// Largest message accepted by [`decode`] (bytes after the version byte).
pub const MAX_MESSAGE_BYTES: usize = 256 << 20;

/// A message that cannot be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CodecError {
    /// Zero bytes.
    #[error("empty message")]
    Empty,
    /// Written by another format version.
    #[error(
        "message format version {found} is not supported (this build speaks version {expected})"
    )]
    UnknownVersion {
        /// The version byte found.
        found: u8,
        /// The version this build speaks.
        expected: u8,
    },
    /// Not a valid encoding of the expected type.
    #[error("malformed message: {0}")]
    Malformed(String),
    /// Valid, but followed by extra bytes.
    #[error("malformed message: {0} trailing bytes")]
    Trailing(usize),
}

fn config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<MAX_MESSAGE_BYTES>()
}

/// Encodes `msg` behind the version byte.
pub fn encode<T: Serialize>(msg: &T) -> Vec<u8> {
    let mut out = vec![FORMAT_VERSION];
    // ok: serialising plain data types into a Vec cannot fail (no maps with non-string keys,
    // no custom serialisers that error).
    let body = bincode::serde::encode_to_vec(msg, config()).expect("plain data encodes");
    out.extend_from_slice(&body);
    out
}

/// Decodes a message written by [`encode`].
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, CodecError> {
    let (&version, body) = bytes.split_first().ok_or(CodecError::Empty)?;
    if version != FORMAT_VERSION {
        return Err(CodecError::UnknownVersion { found: version, expected: FORMAT_VERSION });
    }
    let (msg, used) = bincode::serde::decode_from_slice(body, config())
        .map_err(|e| CodecError::Malformed(e.to_string()))?;
    if used != body.len() {
        return Err(CodecError::Trailing(body.len() - used));
    }
    Ok(msg)
}
