//! Prepared meshes by hash: fetched from the coordinator once (`meshes/<hash>`), verified
//! against their hash, indexed on the compute pool, kept in a small LRU.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use planner::math::Point3;
use planner::mesh::{LoadedMesh, Mesh, MeshHash};
use planner::pipeline::PreparedMesh;
use protocol::msg::MeshBlob;
use protocol::{KeySpace, rpc};
use tokio::sync::OnceCell;
use zenoh::Session;

use crate::compute::TaskFailure;

type Slot = Arc<OnceCell<Arc<PreparedMesh>>>;

/// LRU of prepared meshes.
pub(crate) struct MeshCache {
    capacity: usize,
    entries: Mutex<VecDeque<(MeshHash, Slot)>>,
}

impl MeshCache {
    pub(crate) fn new(capacity: usize) -> MeshCache {
        MeshCache { capacity: capacity.max(1), entries: Mutex::new(VecDeque::new()) }
    }

    fn slot(&self, hash: MeshHash) -> Slot {
        let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(i) = e.iter().position(|(h, _)| *h == hash) {
            let entry = e.remove(i).unwrap_or_else(|| unreachable!());
            let slot = entry.1.clone();
            e.push_back(entry);
            return slot;
        }
        let slot: Slot = Arc::new(OnceCell::new());
        e.push_back((hash, slot.clone()));
        while e.len() > self.capacity {
            e.pop_front();
        }
        slot
    }

    /// The prepared mesh `hash`, fetched and indexed on first use.
    pub(crate) async fn get(
        &self,
        session: &Session,
        keys: &KeySpace,
        pool: &Arc<rayon::ThreadPool>,
        hash: MeshHash,
        timeout: Duration,
    ) -> Result<Arc<PreparedMesh>, TaskFailure> {
        let slot = self.slot(hash);
        let r = slot
            .get_or_try_init(|| async {
                let blob: MeshBlob = rpc::call(session, &keys.mesh(&hash), &(), timeout)
                    .await
                    .map_err(|e| TaskFailure {
                        retryable: true,
                        message: format!("cannot fetch mesh {hash}: {e}"),
                    })?;
                let pool = pool.clone();
                let (tx, rx) = tokio::sync::oneshot::channel();
                pool.spawn(move || {
                    let _ = tx.send(prepare_blob(blob, hash));
                });
                rx.await.map_err(|_| TaskFailure {
                    retryable: true,
                    message: "compute pool stopped".into(),
                })?
            })
            .await;
        r.cloned()
    }
}

fn prepare_blob(blob: MeshBlob, hash: MeshHash) -> Result<Arc<PreparedMesh>, TaskFailure> {
    let mesh = Mesh {
        vertices: blob.vertices.iter().map(|v| Point3::new(v[0], v[1], v[2])).collect(),
        faces: blob.faces,
    };
    if mesh.hash() != hash || blob.hash != hash {
        return Err(TaskFailure {
            retryable: true,
            message: format!("mesh {hash} arrived corrupted (hash mismatch)"),
        });
    }
    PreparedMesh::new(LoadedMesh { mesh, report: blob.report })
        .map(Arc::new)
        .map_err(|e| TaskFailure { retryable: false, message: e.to_string() })
}
