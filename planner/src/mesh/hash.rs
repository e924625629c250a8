//! The mesh content hash (DESIGN §3): BLAKE3 over a domain tag, the vertex and face counts
//! (`u64` little endian), the vertices (`f64` little endian, x y z), then the faces (`u32`
//! little endian). [`MeshHash`] prints and parses as 64 lowercase hex digits.

use std::fmt;
use std::str::FromStr;

use blake3::hazmat::{
    ChainingValue, HasherExt, Mode, left_subtree_len, merge_subtrees_non_root, merge_subtrees_root,
};

use super::{Mesh, MeshHash};

/// Domain-separation tag hashed first; bump the version if the canonical form changes.
pub const MESH_HASH_DOMAIN: &[u8] = b"dnaas.mesh/1\0";

impl Mesh {
    /// The content hash of this mesh (see the module doc). Equal meshes hash equal; the
    /// loader's canonical form makes equal triangle sets give equal meshes.
    ///
    /// The bytes are never gathered in one buffer: BLAKE3 is a tree of 1 KiB chunks, so
    /// subtrees of the byte stream are hashed on their own (in parallel, each from its own
    /// small buffer) and merged as [`blake3::hash`] would merge them; the hash is the same on
    /// any pool.
    pub fn hash(&self) -> MeshHash {
        let stream = Stream::of(self);
        let len = stream.len();
        let digest = if len <= SUBTREE_BYTES {
            let mut h = blake3::Hasher::new();
            stream.feed(0, len, &mut h);
            *h.finalize().as_bytes()
        } else {
            let left = left_subtree_len(len);
            let (a, b) = rayon::join(|| subtree(&stream, 0, left), || subtree(&stream, left, len));
            *merge_subtrees_root(&a, &b, Mode::Hash).as_bytes()
        };
        MeshHash(digest)
    }
}

/// Subtrees of at most this many bytes are hashed by one hasher (SIMD across its chunks).
const SUBTREE_BYTES: u64 = 64 * 1024;

/// The chaining value of `stream[start..end]`, a whole BLAKE3 subtree (`start` a multiple of
/// its power-of-two length, as [`left_subtree_len`] splits).
fn subtree(stream: &Stream<'_>, start: u64, end: u64) -> ChainingValue {
    if end - start <= SUBTREE_BYTES {
        let mut h = blake3::Hasher::new();
        h.set_input_offset(start);
        stream.feed(start, end, &mut h);
        return h.finalize_non_root();
    }
    let mid = start + left_subtree_len(end - start);
    let (a, b) = rayon::join(|| subtree(stream, start, mid), || subtree(stream, mid, end));
    merge_subtrees_non_root(&a, &b, Mode::Hash)
}

/// The hashed bytes of a mesh, produced on demand: the header (tag and counts), then 24
/// bytes per vertex, then 12 per face.
struct Stream<'a> {
    header: Vec<u8>,
    mesh: &'a Mesh,
}

impl<'a> Stream<'a> {
    const VERTEX: u64 = 24;
    const FACE: u64 = 12;

    fn of(mesh: &'a Mesh) -> Stream<'a> {
        let mut header = MESH_HASH_DOMAIN.to_vec();
        header.extend_from_slice(&(mesh.vertices.len() as u64).to_le_bytes());
        header.extend_from_slice(&(mesh.faces.len() as u64).to_le_bytes());
        Stream { header, mesh }
    }

    fn len(&self) -> u64 {
        self.header.len() as u64
            + Self::VERTEX * self.mesh.vertices.len() as u64
            + Self::FACE * self.mesh.faces.len() as u64
    }

    /// Feeds bytes `start..end` of the stream to `h`, a buffer of whole elements at a time.
    fn feed(&self, start: u64, end: u64, h: &mut blake3::Hasher) {
        let head = self.header.len() as u64;
        let faces_at = head + Self::VERTEX * self.mesh.vertices.len() as u64;
        let mut buf: Vec<u8> = Vec::with_capacity(FEED_BUFFER);
        let mut at = start;
        while at < end {
            buf.clear();
            // Whole elements from the one holding `at`; `from`: the stream offset of buf[0].
            let from = if at < head {
                buf.extend_from_slice(&self.header);
                0
            } else if at < faces_at {
                let first = ((at - head) / Self::VERTEX) as usize;
                let count = FEED_BUFFER / Self::VERTEX as usize;
                for v in self.mesh.vertices.iter().skip(first).take(count) {
                    for c in [v.x, v.y, v.z] {
                        buf.extend_from_slice(&c.to_le_bytes());
                    }
                }
                head + first as u64 * Self::VERTEX
            } else {
                let first = ((at - faces_at) / Self::FACE) as usize;
                let count = FEED_BUFFER / Self::FACE as usize;
                for f in self.mesh.faces.iter().skip(first).take(count) {
                    for i in f {
                        buf.extend_from_slice(&i.to_le_bytes());
                    }
                }
                faces_at + first as u64 * Self::FACE
            };
            let lo = (at - from) as usize;
            let hi = (end - from).min(buf.len() as u64) as usize;
            if lo >= hi {
                break; // no bytes at `at`: the stream ends before `end`
            }
            h.update(&buf[lo..hi]);
            at = from + hi as u64;
        }
    }
}

/// Bytes gathered before each `update`.
const FEED_BUFFER: usize = 16 * 1024;

impl fmt::Display for MeshHash {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for b in &self.0 {
            write!(f, "{b:02x}")?;
        }
        Ok(())
    }
}

/// A string is not a mesh hash.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MeshHashParseError {
    /// Not 64 characters long.
    #[error("a mesh hash is 64 lowercase hex digits, got {len} characters")]
    Length {
        /// Length in characters.
        len: usize,
    },
    /// A character other than `0-9a-f`.
    #[error("a mesh hash is 64 lowercase hex digits; {ch:?} at position {position} is not one")]
    Digit {
        /// 0-based character position.
        position: usize,
        /// The character.
        ch: char,
    },
}

impl FromStr for MeshHash {
    type Err = MeshHashParseError;

    fn from_str(s: &str) -> Result<MeshHash, MeshHashParseError> {
        let len = s.chars().count();
        if len != 64 {
            return Err(MeshHashParseError::Length { len });
        }
        let digit = |(position, ch): (usize, char)| match ch {
            '0'..='9' => Ok(ch as u8 - b'0'),
            'a'..='f' => Ok(ch as u8 - b'a' + 10),
            _ => Err(MeshHashParseError::Digit { position, ch }),
        };
        let nibbles = s.chars().enumerate().map(digit).collect::<Result<Vec<u8>, _>>()?;
        let mut out = [0u8; 32];
        for (o, pair) in out.iter_mut().zip(nibbles.chunks_exact(2)) {
            *o = (pair[0] << 4) | pair[1];
        }
        Ok(MeshHash(out))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::cuboid;

    #[test]
    fn hash_is_blake3_of_the_documented_bytes() {
        let m = cuboid(1.0, 2.0, 3.0);
        let mut bytes = MESH_HASH_DOMAIN.to_vec();
        bytes.extend_from_slice(&8u64.to_le_bytes());
        bytes.extend_from_slice(&12u64.to_le_bytes());
        for v in &m.vertices {
            bytes.extend(v.iter().flat_map(|c| c.to_le_bytes()));
        }
        for f in &m.faces {
            bytes.extend(f.iter().flat_map(|i| i.to_le_bytes()));
        }
        assert_eq!(m.hash().0, *blake3::hash(&bytes).as_bytes());
        let mut other = m.clone();
        other.faces.swap(0, 1);
        assert_ne!(other.hash(), m.hash());
    }

    /// Hashing by subtrees gives blake3 of the whole stream, for meshes whose streams end
    /// below, at and above the subtree size and span many subtrees, on pools of 1 and 3.
    #[test]
    fn subtree_hashing_equals_one_pass() {
        for n in [1usize, 100, 1000, 2730, 2731, 2732, 5000, 30_000] {
            let vertices: Vec<_> =
                (0..n).map(|i| crate::math::Point3::new(i as f64, 0.5 * i as f64, -1.0)).collect();
            let faces: Vec<[u32; 3]> = (0..2 * n as u32).map(|i| [i, i + 1, i + 2]).collect();
            let m = Mesh { vertices, faces };
            let mut bytes = MESH_HASH_DOMAIN.to_vec();
            bytes.extend_from_slice(&(n as u64).to_le_bytes());
            bytes.extend_from_slice(&(2 * n as u64).to_le_bytes());
            for v in &m.vertices {
                bytes.extend(v.iter().flat_map(|c| c.to_le_bytes()));
            }
            for f in &m.faces {
                bytes.extend(f.iter().flat_map(|i| i.to_le_bytes()));
            }
            let want = *blake3::hash(&bytes).as_bytes();
            for threads in [1, 3] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                assert_eq!(pool.install(|| m.hash().0), want, "{n} vertices, {threads} threads");
            }
        }
    }

    #[test]
    fn display_and_from_str_round_trip_and_refuse_anything_else() {
        let h = cuboid(1.0, 1.0, 1.0).hash();
        let s = h.to_string();
        assert_eq!(s.len(), 64);
        assert!(s.chars().all(|c| c.is_ascii_hexdigit() && !c.is_ascii_uppercase()));
        assert_eq!(s.parse::<MeshHash>(), Ok(h));
        assert_eq!("abc".parse::<MeshHash>(), Err(MeshHashParseError::Length { len: 3 }));
        let upper = s.to_uppercase();
        assert!(matches!(upper.parse::<MeshHash>(), Err(MeshHashParseError::Digit { .. })));
        let mut bad = s.clone();
        bad.replace_range(10..11, "g");
        assert_eq!(
            bad.parse::<MeshHash>(),
            Err(MeshHashParseError::Digit { position: 10, ch: 'g' })
        );
        let long = format!("{s}0");
        assert_eq!(long.parse::<MeshHash>(), Err(MeshHashParseError::Length { len: 65 }));
        let multibyte = format!("{}é", &s[..63]);
        assert!(matches!(
            multibyte.parse::<MeshHash>(),
            Err(MeshHashParseError::Digit { position: 63, .. })
        ));
    }
}
