//! Meshes that a submission took in and whose write waits for the group commit that
//! acknowledges it. Intake queues the job as soon as the mesh is loaded, hashed and encoded,
//! and the commit thread writes the mesh with the job's record, before the flush that makes
//! both durable and answers the submission. So the write (a 72,704-face mesh is some 430
//! sled inserts) overlaps the job's first tasks instead of delaying them, and nothing is
//! acknowledged before the mesh is on disk. Until the write is done, a fetch of the mesh
//! (a remote worker's, or the HTTP API's) is answered from here.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, PoisonError};

use planner::mesh::MeshHash;

use crate::store::MeshMeta;

/// Per mesh: its blob record, and how many writes of it are waiting.
type Waiting = HashMap<MeshHash, (Arc<Vec<u8>>, usize)>;

/// Encoded mesh blobs (records, as the store holds them) not yet written, each with how
/// many writes of it are waiting (two submissions of one new mesh both write it).
#[derive(Default)]
pub(crate) struct PendingMeshes(Mutex<Waiting>);

impl PendingMeshes {
    fn lock(&self) -> std::sync::MutexGuard<'_, Waiting> {
        self.0.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The blob record of a mesh whose write is waiting.
    pub(crate) fn get(&self, hash: &MeshHash) -> Option<Arc<Vec<u8>>> {
        self.lock().get(hash).map(|(blob, _)| blob.clone())
    }

    fn add(&self, hash: MeshHash, blob: Arc<Vec<u8>>) {
        self.lock().entry(hash).or_insert((blob, 0)).1 += 1;
    }

    fn release(&self, hash: &MeshHash) {
        let mut map = self.lock();
        if let Some(entry) = map.get_mut(hash) {
            entry.1 -= 1;
            if entry.1 == 0 {
                map.remove(hash);
            }
        }
    }
}

/// A mesh's write, for the commit thread: its blob (unless the store holds it already) and
/// its listing facts. While it exists the blob is served from [`PendingMeshes`]; dropping
/// it (once written, or with a batch that failed) ends that, so the commit thread drops it
/// only after the write.
pub(crate) struct MeshWrite {
    pub(crate) hash: MeshHash,
    pub(crate) blob: Option<Arc<Vec<u8>>>,
    pub(crate) meta: MeshMeta,
    pending: Arc<PendingMeshes>,
}

impl MeshWrite {
    /// A write of `hash`, its blob served from `pending` until the write is dropped.
    pub(crate) fn new(
        pending: &Arc<PendingMeshes>,
        hash: MeshHash,
        blob: Option<Vec<u8>>,
        meta: MeshMeta,
    ) -> MeshWrite {
        let blob = blob.map(Arc::new);
        if let Some(b) = &blob {
            pending.add(hash, b.clone());
        }
        MeshWrite { hash, blob, meta, pending: pending.clone() }
    }

    /// Writes the blob (if any) and the listing facts (not flushed).
    pub(crate) fn write(
        &self,
        store: &crate::store::Store,
    ) -> Result<(), crate::store::StoreError> {
        crate::intake::write_mesh(
            store,
            &self.hash,
            self.blob.as_deref().map(Vec::as_slice),
            &self.meta,
        )
    }
}

impl Drop for MeshWrite {
    fn drop(&mut self) {
        if self.blob.is_some() {
            self.pending.release(&self.hash);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta() -> MeshMeta {
        MeshMeta { vertices: 3, faces: 1, closed: false, bounds: [[0.0; 3]; 2], created_ms: 0 }
    }

    #[test]
    fn a_blob_is_served_until_its_last_write_is_dropped() {
        let pending = Arc::new(PendingMeshes::default());
        let (h, other) = (MeshHash([1; 32]), MeshHash([2; 32]));
        let first = MeshWrite::new(&pending, h, Some(vec![1, 2, 3]), meta());
        let second = MeshWrite::new(&pending, h, Some(vec![1, 2, 3]), meta());
        // A mesh the store holds has no blob to write, and nothing to serve.
        let stored = MeshWrite::new(&pending, other, None, meta());
        assert_eq!(pending.get(&other), None);
        assert_eq!(pending.get(&h).as_deref(), Some(&vec![1, 2, 3]));
        drop(first);
        assert_eq!(pending.get(&h).as_deref(), Some(&vec![1, 2, 3]), "one write still waits");
        drop(second);
        drop(stored);
        assert_eq!(pending.get(&h), None);
        assert!(pending.lock().is_empty());
    }
}
