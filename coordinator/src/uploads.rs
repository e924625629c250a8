//! Uploads recently taken in, by content: the BLAKE3 digest of a submitted file's bytes and
//! the options it was read with (OBJ or detected, units) name the canonical mesh it loaded
//! to. A file submitted again (a new seed, other parameters, a resumed batch) is then
//! answered from here, after a check that the store still holds its mesh, without parsing,
//! repairing and hashing it again. Loading is a pure function of the bytes and those
//! options, so the answer is the one a fresh load gives; the memory is per process and
//! bounded ([`Uploads::CAPACITY`] entries, the least recently used dropped first).

use std::collections::VecDeque;
use std::sync::{Mutex, PoisonError};

use planner::mesh::{MeshHash, Units};
use planner::output::MeshSummary;

/// What names an upload: its bytes' digest and how they were read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct UploadKey {
    digest: [u8; 32],
    obj: bool,
    units: Units,
}

impl UploadKey {
    /// The key of `data` read as OBJ (`obj`) or by detection, in `units`.
    pub(crate) fn new(data: &[u8], obj: bool, units: Units) -> UploadKey {
        UploadKey { digest: *blake3::hash(data).as_bytes(), obj, units }
    }
}

/// The recent uploads (shared by the intake threads).
#[derive(Debug, Default)]
pub(crate) struct Uploads {
    /// Oldest first.
    entries: Mutex<VecDeque<(UploadKey, MeshHash, MeshSummary)>>,
}

impl Uploads {
    /// Uploads remembered.
    pub(crate) const CAPACITY: usize = 256;

    /// The mesh `key` loaded to, if it is remembered (and now the most recent).
    pub(crate) fn get(&self, key: &UploadKey) -> Option<(MeshHash, MeshSummary)> {
        let mut e = self.entries.lock().unwrap_or_else(PoisonError::into_inner);
        let i = e.iter().position(|(k, _, _)| k == key)?;
        let entry = e.remove(i)?;
        let found = (entry.1, entry.2.clone());
        e.push_back(entry);
        Some(found)
    }

    /// Remembers that `key` loaded to `hash` with `summary`.
    pub(crate) fn put(&self, key: UploadKey, hash: MeshHash, summary: MeshSummary) {
        let mut e = self.entries.lock().unwrap_or_else(PoisonError::into_inner);
        e.retain(|(k, _, _)| *k != key);
        e.push_back((key, hash, summary));
        while e.len() > Self::CAPACITY {
            e.pop_front();
        }
    }

    /// Forgets `key` (its mesh is no longer stored).
    pub(crate) fn forget(&self, key: &UploadKey) {
        let mut e = self.entries.lock().unwrap_or_else(PoisonError::into_inner);
        e.retain(|(k, _, _)| k != key);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(faces: usize) -> MeshSummary {
        MeshSummary {
            hash: MeshHash([faces as u8; 32]),
            vertices: 3,
            faces,
            closed: false,
            bounds: [[0.0; 3], [1.0; 3]],
            warnings: vec![format!("{faces}")],
        }
    }

    #[test]
    fn an_upload_is_named_by_its_bytes_and_how_they_were_read() {
        let u = Uploads::default();
        let key = UploadKey::new(b"v 0 0 0", true, Units::M);
        u.put(key, MeshHash([1; 32]), summary(1));
        assert_eq!(u.get(&key), Some((MeshHash([1; 32]), summary(1))));
        assert_eq!(u.get(&UploadKey::new(b"v 0 0 0", true, Units::M)), u.get(&key));
        // Other bytes, another reading, other units: not the same upload.
        assert_eq!(u.get(&UploadKey::new(b"v 0 0 1", true, Units::M)), None);
        assert_eq!(u.get(&UploadKey::new(b"v 0 0 0", false, Units::M)), None);
        assert_eq!(u.get(&UploadKey::new(b"v 0 0 0", true, Units::Mm)), None);
        u.forget(&key);
        assert_eq!(u.get(&key), None);
    }

    #[test]
    fn the_least_recently_used_upload_is_dropped_first() {
        let u = Uploads::default();
        let keys: Vec<UploadKey> = (0..=Uploads::CAPACITY)
            .map(|i| UploadKey::new(&i.to_le_bytes(), true, Units::M))
            .collect();
        for (i, k) in keys.iter().enumerate().take(Uploads::CAPACITY) {
            u.put(*k, MeshHash([0; 32]), summary(i));
        }
        // Using the oldest makes the second oldest the one to go.
        assert!(u.get(&keys[0]).is_some());
        u.put(keys[Uploads::CAPACITY], MeshHash([0; 32]), summary(0));
        assert!(u.get(&keys[0]).is_some());
        assert_eq!(u.get(&keys[1]), None);
        assert!(u.get(&keys[Uploads::CAPACITY]).is_some());
    }
}
