//! `#[serde(with = "crate::bytes")]` for a `Vec<u8>` field: serde's default writes a byte
//! vector one element at a time (one call per byte: ~5 ms each way for a 3 MB mesh file);
//! this writes it as one byte string. bincode encodes both the same way (the length, then
//! the bytes), so the wire is unchanged: the golden tests pin it.

use serde::de::{Deserializer, SeqAccess, Visitor};
use serde::ser::Serializer;

/// Writes `v` as one byte string.
pub fn serialize<S: Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
    s.serialize_bytes(v)
}

/// Reads a byte string (or, from a format without them, a sequence of bytes).
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
    d.deserialize_byte_buf(ByteBuf)
}

struct ByteBuf;

impl<'de> Visitor<'de> for ByteBuf {
    type Value = Vec<u8>;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a byte string")
    }

    fn visit_bytes<E: serde::de::Error>(self, v: &[u8]) -> Result<Vec<u8>, E> {
        Ok(v.to_vec())
    }

    fn visit_byte_buf<E: serde::de::Error>(self, v: Vec<u8>) -> Result<Vec<u8>, E> {
        Ok(v)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<u8>, A::Error> {
        // The hint comes from the input: cap it so a lying length cannot allocate much.
        let mut v = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 16));
        while let Some(b) = seq.next_element()? {
            v.push(b);
        }
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use serde::{Deserialize, Serialize};

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Plain {
        data: Vec<u8>,
        tail: u32,
    }

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct AsBytes {
        #[serde(with = "crate::bytes")]
        data: Vec<u8>,
        tail: u32,
    }

    #[test]
    fn a_byte_string_encodes_as_the_element_sequence_did() {
        for n in [0usize, 1, 127, 128, 250, 251, 65_535, 65_536, 70_001] {
            let data: Vec<u8> = (0..n).map(|i| (i * 31 % 256) as u8).collect();
            let plain = crate::encode(&Plain { data: data.clone(), tail: 7 });
            let bytes = crate::encode(&AsBytes { data: data.clone(), tail: 7 });
            assert_eq!(plain, bytes, "{n} bytes");
            let back: AsBytes = crate::decode(&plain).expect("decodes");
            assert_eq!(back, AsBytes { data, tail: 7 });
        }
    }

    #[test]
    fn a_byte_string_longer_than_the_message_is_refused() {
        // Length 1000 (varint 251, then u16 little-endian), then 3 bytes and nothing else.
        let msg = [crate::FORMAT_VERSION, 251, 0xe8, 0x03, 1, 2, 3];
        assert!(crate::decode::<AsBytes>(&msg).is_err());
    }
}
