//! The mesh content hash (DESIGN §3): BLAKE3 over a domain tag, the vertex and face counts
//! (`u64` little endian), the vertices (`f64` little endian, x y z), then the faces (`u32`
//! little endian). [`MeshHash`] prints and parses as 64 lowercase hex digits.

use std::fmt;
use std::str::FromStr;

use super::{Mesh, MeshHash};

/// Domain-separation tag hashed first; bump the version if the canonical form changes.
pub const MESH_HASH_DOMAIN: &[u8] = b"dnaas.mesh/1\0";

impl Mesh {
    /// The content hash of this mesh (see the module doc). Equal meshes hash equal; the
    /// loader's canonical form makes equal triangle sets give equal meshes.
    pub fn hash(&self) -> MeshHash {
        let mut h = blake3::Hasher::new();
        h.update(MESH_HASH_DOMAIN);
        h.update(&(self.vertices.len() as u64).to_le_bytes());
        h.update(&(self.faces.len() as u64).to_le_bytes());
        let mut buf: Vec<u8> = Vec::with_capacity(24 * 1024);
        for v in &self.vertices {
            for c in [v.x, v.y, v.z] {
                buf.extend_from_slice(&c.to_le_bytes());
            }
            if buf.len() >= 24 * 1024 {
                h.update(&buf);
                buf.clear();
            }
        }
        for f in &self.faces {
            for i in f {
                buf.extend_from_slice(&i.to_le_bytes());
            }
            if buf.len() >= 24 * 1024 {
                h.update(&buf);
                buf.clear();
            }
        }
        h.update(&buf);
        MeshHash(*h.finalize().as_bytes())
    }
}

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
