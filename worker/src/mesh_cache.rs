//! Prepared meshes by hash: fetched from the coordinator once (`meshes/<hash>`), verified
//! against their hash, indexed on the compute pool, kept in a small LRU. In-process workers
//! share one cache with the coordinator ([`SharedMeshes`]): the coordinator offers each mesh
//! it has just loaded and hashed, indexing starts at once on the global rayon pool (while the
//! coordinator stores the mesh), and the first task that needs it waits for that index
//! instead of fetching the mesh and building its own.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use planner::math::Point3;
use planner::mesh::{LoadedMesh, Mesh, MeshHash};
use planner::pipeline::PreparedMesh;
use protocol::msg::MeshBlob;
use protocol::{KeySpace, rpc};
use tokio::sync::{OnceCell, oneshot};
use zenoh::Session;

use crate::compute::{TaskFailure, on_pool};
use crate::round_draws::RoundDraws;

type Slot = Arc<OnceCell<Arc<PreparedMesh>>>;
type Prepared = Result<Arc<PreparedMesh>, TaskFailure>;

/// LRU of prepared meshes.
pub(crate) struct MeshCache {
    capacity: usize,
    entries: Mutex<VecDeque<(MeshHash, Slot)>>,
    /// Meshes offered by the coordinator in this process, being indexed on the global
    /// pool, not yet taken by a task (at most `capacity`, the oldest dropped first).
    offered: Mutex<VecDeque<(MeshHash, oneshot::Receiver<Prepared>)>>,
    /// The sampling rounds' shared draws on these meshes.
    pub(crate) rounds: RoundDraws,
}

/// A mesh cache shared by the coordinator and its in-process workers (cheap to clone).
#[derive(Clone)]
pub struct SharedMeshes(pub(crate) Arc<MeshCache>);

impl std::fmt::Debug for SharedMeshes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SharedMeshes").field("capacity", &self.0.capacity).finish_non_exhaustive()
    }
}

impl SharedMeshes {
    /// A cache of at most `capacity` prepared meshes.
    pub fn new(capacity: usize) -> SharedMeshes {
        SharedMeshes(Arc::new(MeshCache::new(capacity)))
    }

    /// Offers a mesh loaded and hashed in this process and starts indexing it on the global
    /// rayon pool: the workers sharing this cache wait for that index instead of fetching
    /// `meshes/<hash>`. `hash` must be `loaded.mesh.hash()`. Returns at once.
    pub fn offer(&self, hash: MeshHash, loaded: LoadedMesh) {
        let c = &self.0;
        if c.is_prepared(&hash) {
            return;
        }
        let mut o = c.offered.lock().unwrap_or_else(|p| p.into_inner());
        if o.iter().any(|(h, _)| *h == hash) {
            return;
        }
        let (tx, rx) = oneshot::channel();
        rayon::spawn(move || {
            // The receiver is gone when the offer was dropped unused: nothing to do.
            let _ = tx.send(prepare(loaded, hash));
        });
        o.push_back((hash, rx));
        while o.len() > c.capacity {
            o.pop_front();
        }
    }
}

impl MeshCache {
    pub(crate) fn new(capacity: usize) -> MeshCache {
        MeshCache {
            capacity: capacity.max(1),
            entries: Mutex::new(VecDeque::new()),
            offered: Mutex::new(VecDeque::new()),
            rounds: RoundDraws::default(),
        }
    }

    fn is_prepared(&self, hash: &MeshHash) -> bool {
        let e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        e.iter().any(|(h, s)| h == hash && s.initialized())
    }

    fn take_offered(&self, hash: &MeshHash) -> Option<oneshot::Receiver<Prepared>> {
        let mut o = self.offered.lock().unwrap_or_else(|p| p.into_inner());
        let i = o.iter().position(|(h, _)| h == hash)?;
        o.remove(i).map(|(_, m)| m)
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
                if let Some(indexing) = self.take_offered(&hash) {
                    return indexing.await.map_err(|_| TaskFailure::pool_stopped())?;
                }
                let blob: MeshBlob = rpc::call(session, &keys.mesh(&hash), &(), timeout)
                    .await
                    .map_err(|e| TaskFailure {
                        retryable: true,
                        message: format!("cannot fetch mesh {hash}: {e}"),
                    })?;
                // Indexed on the compute pool, never on a tokio thread.
                on_pool(pool, move || prepare_blob(blob, hash))
                    .await
                    .unwrap_or_else(|| Err(TaskFailure::pool_stopped()))
            })
            .await;
        r.cloned()
    }
}

fn prepare_blob(blob: MeshBlob, hash: MeshHash) -> Prepared {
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
    prepare(LoadedMesh { mesh, report: blob.report }, hash)
}

/// Indexes `loaded` (whose hash is `hash`, already checked); a panic in the planner is a
/// failure of the tasks that need the mesh, not of the process.
fn prepare(loaded: LoadedMesh, hash: MeshHash) -> Prepared {
    let index = std::panic::AssertUnwindSafe(move || PreparedMesh::with_hash(loaded, hash));
    match std::panic::catch_unwind(index) {
        Ok(r) => {
            r.map(Arc::new).map_err(|e| TaskFailure { retryable: false, message: e.to_string() })
        }
        Err(_) => Err(TaskFailure {
            retryable: false,
            message: "the planner panicked indexing this mesh (a bug: please report it)".into(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use planner::mesh::{LoadOptions, from_triangles};

    use super::*;

    /// A real session that reaches nobody: a fetch from it can only fail.
    async fn alone() -> Session {
        let mut c = zenoh::Config::default();
        c.insert_json5("scouting/multicast/enabled", "false").expect("setting");
        c.insert_json5("listen/endpoints", "[]").expect("setting");
        zenoh::open(c).await.expect("session")
    }

    fn loaded() -> LoadedMesh {
        let m = planner::shapes::cuboid(0.03, 0.045, 0.1);
        from_triangles(m.vertices, m.faces, &LoadOptions::default()).expect("a box loads")
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn an_offered_mesh_is_indexed_for_the_tasks_without_a_fetch() {
        let session = alone().await;
        let keys = KeySpace::default();
        let pool = Arc::new(rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool"));
        let shared = SharedMeshes::new(2);
        let mesh = loaded();
        let hash = mesh.mesh.hash();
        shared.offer(hash, mesh.clone());
        let timeout = Duration::from_millis(200);
        // Two tasks at once, while the index may still be building: one index for both.
        let (a, b) = tokio::join!(
            shared.0.get(&session, &keys, &pool, hash, timeout),
            shared.0.get(&session, &keys, &pool, hash, timeout),
        );
        let (a, b) = (a.expect("offered"), b.expect("offered"));
        assert!(Arc::ptr_eq(&a, &b), "the tasks share one index");
        assert_eq!(a.hash, hash);
        assert_eq!(a.mesh, mesh.mesh);
        assert_eq!(a.summary(), PreparedMesh::new(mesh).expect("index").summary());
        // A mesh nobody offered is fetched, and from this session the fetch fails.
        let other = MeshHash([9; 32]);
        let e = shared.0.get(&session, &keys, &pool, other, timeout).await.expect_err("no fetch");
        assert!(e.retryable && e.message.contains("cannot fetch"), "{e:?}");
    }
}
