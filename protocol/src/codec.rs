//! The codec: one version byte, then bincode 2 (standard config, size limited). Messages on
//! the wire carry [`FORMAT_VERSION`]; records the coordinator stores carry
//! [`RECORD_VERSION`], versioned apart so that a wire change (a new message shape) never
//! makes a database unreadable, and a record change is a migration of its own. A message or
//! record of another version is refused, never misread. Golden-byte tests
//! (`protocol/tests/golden.rs`) pin the encoding of every message and record kind.

use serde::Serialize;
use serde::de::DeserializeOwned;

/// Current wire format version. Version 2: results travel in batches
/// (`CompleteRequest { worker, results }`, one `ResultAck` per result).
pub const FORMAT_VERSION: u8 = 2;

/// Current stored-record version (what version-1 builds wrote, read unchanged).
pub const RECORD_VERSION: u8 = 1;

/// Largest message accepted by [`decode`] (bytes after the version byte).
pub const MAX_MESSAGE_BYTES: usize = 256 << 20;

/// A message that cannot be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CodecError {
    /// Zero bytes.
    #[error("empty message")]
    Empty,
    /// Written by another format version (`expected` is this build's wire or record version).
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

/// Encodes `msg` behind the wire version byte.
pub fn encode<T: Serialize>(msg: &T) -> Vec<u8> {
    encode_as(FORMAT_VERSION, msg)
}

/// Decodes a message written by [`encode`].
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, CodecError> {
    decode_as(FORMAT_VERSION, bytes)
}

/// Encodes a stored record behind the record version byte.
pub fn encode_record<T: Serialize>(record: &T) -> Vec<u8> {
    encode_as(RECORD_VERSION, record)
}

/// Decodes a record written by [`encode_record`].
pub fn decode_record<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, CodecError> {
    decode_as(RECORD_VERSION, bytes)
}

/// A stored record of a type served as it is stored (a mesh blob, a grasp set) as a wire
/// message: the two encodings of those types agree beyond the version byte (a golden test
/// checks it), so only that byte changes.
pub fn record_to_wire(record: &[u8]) -> Result<Vec<u8>, CodecError> {
    let (&version, body) = record.split_first().ok_or(CodecError::Empty)?;
    if version != RECORD_VERSION {
        return Err(CodecError::UnknownVersion { found: version, expected: RECORD_VERSION });
    }
    let mut out = Vec::with_capacity(record.len());
    out.push(FORMAT_VERSION);
    out.extend_from_slice(body);
    Ok(out)
}

fn encode_as<T: Serialize>(version: u8, msg: &T) -> Vec<u8> {
    let mut out = Out(vec![version]);
    // ok: serialising plain data types into a Vec cannot fail (no maps with non-string keys,
    // no custom serialisers that error).
    bincode::serde::encode_into_writer(msg, &mut out, config()).expect("plain data encodes");
    out.0
}

/// A write at least this large that does not fit gets room for itself and an eighth more,
/// not a doubling of the buffer.
const LARGE_WRITE: usize = 64 << 10;

/// The encoder's buffer. A large write (a mesh file's bytes in a submission, a stored
/// mesh) would double a `Vec` to twice what the message needs and copy it again at the next
/// small write after it; here it is given room for itself and an eighth more in one step, so
/// a message of one large payload is allocated and copied about once.
struct Out(Vec<u8>);

impl bincode::enc::write::Writer for &mut Out {
    #[inline]
    fn write(&mut self, bytes: &[u8]) -> Result<(), bincode::error::EncodeError> {
        let v = &mut self.0;
        if bytes.len() >= LARGE_WRITE && v.capacity() - v.len() < bytes.len() {
            let need = v.len() + bytes.len();
            v.reserve_exact(need + need / 8 - v.len());
        }
        v.extend_from_slice(bytes);
        Ok(())
    }
}

fn decode_as<T: DeserializeOwned>(expected: u8, bytes: &[u8]) -> Result<T, CodecError> {
    let (&version, body) = bytes.split_first().ok_or(CodecError::Empty)?;
    if version != expected {
        return Err(CodecError::UnknownVersion { found: version, expected });
    }
    let (msg, used) = bincode::serde::decode_from_slice(body, config())
        .map_err(|e| CodecError::Malformed(e.to_string()))?;
    if used != body.len() {
        return Err(CodecError::Trailing(body.len() - used));
    }
    Ok(msg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    struct Upload {
        #[serde(with = "crate::bytes")]
        data: Vec<u8>,
        tail: Vec<u32>,
    }

    /// A large payload followed by small fields is one allocation of about its size (no
    /// doubling past it), and the message decodes to what was encoded.
    #[test]
    fn a_large_payload_is_not_doubled() {
        let msg = Upload { data: vec![7; 3 << 20], tail: (0..100).collect() };
        let mut out = Out(vec![FORMAT_VERSION]);
        bincode::serde::encode_into_writer(&msg, &mut out, config()).expect("encodes");
        let len = out.0.len();
        assert!(len > 3 << 20);
        assert!(out.0.capacity() <= len + len / 8 + 1, "{} for {len}", out.0.capacity());
        assert_eq!(out.0, encode(&msg));
        assert_eq!(decode::<Upload>(&out.0), Ok(msg));
    }
}
