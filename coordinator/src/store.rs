//! Durable state in sled, behind the small [`Storage`] trait: canonical meshes by hash, grasp
//! sets by (mesh hash, params hash), job records and task results. Writes become durable at
//! [`Storage::flush`]; the coordinator acknowledges nothing before it (group commit).
//!
//! Opening is crash-proof: a database that fails to open (corruption, or a panic inside
//! sled) is moved aside to `<dir>.corrupt-<n>` and a fresh one is created, so a damaged
//! cache never becomes a crash loop. Everything in it can be recomputed.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use planner::mesh::MeshHash;
use protocol::msg::GraspSetEntry;
use protocol::{JobId, ParamsHash, TaskId, decode, encode};
use serde::{Deserialize, Serialize};

use crate::engine::JobRecord;

/// A storage failure.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// sled reported an error.
    #[error("storage: {0}")]
    Sled(#[from] sled::Error),
    /// A stored value does not decode (written by another version?).
    #[error("storage: corrupt value under {key}: {source}")]
    Decode {
        /// Which key.
        key: String,
        /// Why.
        #[source]
        source: protocol::CodecError,
    },
    /// The database directory could not be moved aside or created.
    #[error("storage: {0}")]
    Io(#[from] std::io::Error),
}

/// How [`SledStore::open`] went.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum OpenOutcome {
    /// Opened the existing database (or created a new one where none was).
    Opened,
    /// The existing database was unreadable and moved to this path; a new one was created.
    Quarantined(PathBuf),
}

/// Metadata stored beside each grasp set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SetMeta {
    job: JobId,
    created_ms: u64,
}

/// What the mesh listing shows of a stored mesh (kept beside its blob, so listing never
/// decodes whole meshes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshMeta {
    /// Unique vertices.
    pub vertices: usize,
    /// Triangles.
    pub faces: usize,
    /// Watertight and manifold.
    pub closed: bool,
    /// Axis-aligned bounds `[min, max]`, metres.
    pub bounds: [[f64; 3]; 2],
    /// Milliseconds since the Unix epoch when first stored.
    pub created_ms: u64,
}

/// The coordinator's database in sled.
pub struct SledStore {
    db: sled::Db,
    meshes: sled::Tree,
    mesh_meta: sled::Tree,
    sets: sled::Tree,
    set_meta: sled::Tree,
    jobs: sled::Tree,
    results: sled::Tree,
}

fn open_db(path: &Path) -> Result<sled::Db, String> {
    let path = path.to_path_buf();
    match std::panic::catch_unwind(move || sled::Config::new().path(path).open()) {
        Ok(Ok(db)) => Ok(db),
        Ok(Err(e)) => Err(e.to_string()),
        Err(_) => Err("sled panicked while opening".to_string()),
    }
}

fn set_key(mesh: &MeshHash, params: &ParamsHash) -> Vec<u8> {
    let mut k = mesh.0.to_vec();
    k.extend_from_slice(params.as_str().as_bytes());
    k
}

fn result_key(task: &TaskId) -> Vec<u8> {
    // job id, NUL, then the encoded task id: all results of a job share a prefix.
    let mut k = task.job.as_str().as_bytes().to_vec();
    k.push(0);
    k.extend_from_slice(&encode(task));
    k
}

/// What the coordinator needs of durable storage. [`SledStore`] is the implementation;
/// tests may wrap it to inject failures. Writes become durable at [`Storage::flush`].
pub trait Storage: Send + Sync {
    /// Makes every previous write durable.
    fn flush(&self) -> Result<(), StoreError>;

    /// Stores a canonical mesh (encoded `MeshBlob`).
    fn put_mesh(&self, hash: &MeshHash, blob: &[u8]) -> Result<(), StoreError>;

    /// Stores the listing facts of a mesh, unless it has them already (keeps `created_ms`).
    fn put_mesh_meta(&self, hash: &MeshHash, meta: &MeshMeta) -> Result<(), StoreError>;

    /// Every stored mesh with its listing facts (`None` for meshes stored without them).
    fn list_meshes(&self) -> Result<Vec<(MeshHash, Option<MeshMeta>)>, StoreError>;

    /// Whether a mesh is stored.
    fn has_mesh(&self, hash: &MeshHash) -> Result<bool, StoreError>;

    /// The encoded `MeshBlob` of `hash`.
    fn get_mesh(&self, hash: &MeshHash) -> Result<Option<Vec<u8>>, StoreError>;

    /// Stores a finished grasp set (encoded `GraspSet`).
    fn put_grasp_set(
        &self,
        mesh: &MeshHash,
        params: &ParamsHash,
        job: &JobId,
        created_ms: u64,
        set: &[u8],
    ) -> Result<(), StoreError>;

    /// The encoded `GraspSet` for (mesh, params).
    fn get_grasp_set(
        &self,
        mesh: &MeshHash,
        params: &ParamsHash,
    ) -> Result<Option<Vec<u8>>, StoreError>;

    /// The grasp sets cached for `mesh`.
    fn list_grasp_sets(&self, mesh: &MeshHash) -> Result<Vec<GraspSetEntry>, StoreError>;

    /// Writes a job record.
    fn put_job(&self, job: &JobRecord) -> Result<(), StoreError>;

    /// Every job record.
    fn jobs(&self) -> Result<Vec<JobRecord>, StoreError>;

    /// Stores the encoded result of `task`.
    fn put_result(&self, task: &TaskId, output: &[u8]) -> Result<(), StoreError>;

    /// Every stored result of `job`, as `(task, encoded output)`.
    fn results_of(&self, job: &JobId) -> Result<Vec<(TaskId, Vec<u8>)>, StoreError>;

    /// Drops the task results of a finished job (its grasp set is stored).
    fn delete_results_of(&self, job: &JobId) -> Result<(), StoreError>;

    /// A persistent counter, incremented and flushed: the coordinator's epoch.
    fn next_epoch(&self) -> Result<u32, StoreError>;
}

/// A shared handle on the coordinator's storage.
pub type Store = Arc<dyn Storage>;

impl SledStore {
    /// Opens (or creates) the database in `dir`, quarantining it if it cannot be opened.
    pub fn open(dir: &Path) -> Result<(Store, OpenOutcome), StoreError> {
        let (db, outcome) = match open_db(dir) {
            Ok(db) => (db, OpenOutcome::Opened),
            Err(why) => {
                let mut n = 0;
                let aside = loop {
                    let p = PathBuf::from(format!("{}.corrupt-{n}", dir.display()));
                    if !p.exists() {
                        break p;
                    }
                    n += 1;
                };
                tracing::error!(db = %dir.display(), %why, aside = %aside.display(), "database unreadable: quarantined, starting empty");
                std::fs::rename(dir, &aside)?;
                let db = open_db(dir).map_err(std::io::Error::other)?;
                (db, OpenOutcome::Quarantined(aside))
            }
        };
        let store = SledStore {
            meshes: db.open_tree("meshes")?,
            mesh_meta: db.open_tree("mesh_meta")?,
            sets: db.open_tree("grasp_sets")?,
            set_meta: db.open_tree("grasp_set_meta")?,
            jobs: db.open_tree("jobs")?,
            results: db.open_tree("task_results")?,
            db,
        };
        Ok((Arc::new(store), outcome))
    }
}

impl Storage for SledStore {
    /// Makes every previous write durable.
    fn flush(&self) -> Result<(), StoreError> {
        self.db.flush()?;
        Ok(())
    }

    /// Stores a canonical mesh (encoded `MeshBlob`).
    fn put_mesh(&self, hash: &MeshHash, blob: &[u8]) -> Result<(), StoreError> {
        self.meshes.insert(hash.0, blob)?;
        Ok(())
    }

    /// Stores the listing facts of a mesh, unless it has them already (keeps `created_ms`).
    fn put_mesh_meta(&self, hash: &MeshHash, meta: &MeshMeta) -> Result<(), StoreError> {
        let _ = self.mesh_meta.compare_and_swap(hash.0, None::<&[u8]>, Some(encode(meta)))?;
        Ok(())
    }

    /// Every stored mesh with its listing facts (`None` for meshes stored without them).
    fn list_meshes(&self) -> Result<Vec<(MeshHash, Option<MeshMeta>)>, StoreError> {
        let mut out = Vec::new();
        for k in self.meshes.iter().keys() {
            let k = k?;
            let Ok(bytes) = <[u8; 32]>::try_from(k.as_ref()) else { continue };
            let hash = MeshHash(bytes);
            let meta = match self.mesh_meta.get(hash.0)? {
                Some(v) => Some(decode(&v).map_err(|source| StoreError::Decode {
                    key: format!("mesh_meta/{hash}"),
                    source,
                })?),
                None => None,
            };
            out.push((hash, meta));
        }
        Ok(out)
    }

    /// Whether a mesh is stored.
    fn has_mesh(&self, hash: &MeshHash) -> Result<bool, StoreError> {
        Ok(self.meshes.contains_key(hash.0)?)
    }

    /// The encoded `MeshBlob` of `hash`.
    fn get_mesh(&self, hash: &MeshHash) -> Result<Option<Vec<u8>>, StoreError> {
        Ok(self.meshes.get(hash.0)?.map(|v| v.to_vec()))
    }

    /// Stores a finished grasp set (encoded `GraspSet`).
    fn put_grasp_set(
        &self,
        mesh: &MeshHash,
        params: &ParamsHash,
        job: &JobId,
        created_ms: u64,
        set: &[u8],
    ) -> Result<(), StoreError> {
        let k = set_key(mesh, params);
        self.sets.insert(&k, set)?;
        self.set_meta.insert(&k, encode(&SetMeta { job: job.clone(), created_ms }))?;
        Ok(())
    }

    /// The encoded `GraspSet` for (mesh, params).
    fn get_grasp_set(
        &self,
        mesh: &MeshHash,
        params: &ParamsHash,
    ) -> Result<Option<Vec<u8>>, StoreError> {
        Ok(self.sets.get(set_key(mesh, params))?.map(|v| v.to_vec()))
    }

    /// The grasp sets cached for `mesh`.
    fn list_grasp_sets(&self, mesh: &MeshHash) -> Result<Vec<GraspSetEntry>, StoreError> {
        let mut out = Vec::new();
        for kv in self.set_meta.scan_prefix(mesh.0) {
            let (k, v) = kv?;
            let Ok(params_hash) = std::str::from_utf8(&k[32..]).map(str::to_string) else {
                continue;
            };
            let Ok(params_hash) = ParamsHash::new(params_hash) else { continue };
            let meta: SetMeta = decode(&v)
                .map_err(|source| StoreError::Decode { key: "grasp_set_meta".into(), source })?;
            out.push(GraspSetEntry { params_hash, job: meta.job, created_ms: meta.created_ms });
        }
        Ok(out)
    }

    /// Writes a job record.
    fn put_job(&self, job: &JobRecord) -> Result<(), StoreError> {
        self.jobs.insert(job.id.as_str().as_bytes(), encode(job))?;
        Ok(())
    }

    /// Every job record.
    fn jobs(&self) -> Result<Vec<JobRecord>, StoreError> {
        let mut out = Vec::new();
        for kv in self.jobs.iter() {
            let (k, v) = kv?;
            let rec: JobRecord = decode(&v).map_err(|source| StoreError::Decode {
                key: format!("jobs/{}", String::from_utf8_lossy(&k)),
                source,
            })?;
            out.push(rec);
        }
        Ok(out)
    }

    /// Stores the encoded result of `task`.
    fn put_result(&self, task: &TaskId, output: &[u8]) -> Result<(), StoreError> {
        self.results.insert(result_key(task), output)?;
        Ok(())
    }

    /// Every stored result of `job`, as `(task, encoded output)`.
    fn results_of(&self, job: &JobId) -> Result<Vec<(TaskId, Vec<u8>)>, StoreError> {
        let mut prefix = job.as_str().as_bytes().to_vec();
        prefix.push(0);
        let mut out = Vec::new();
        for kv in self.results.scan_prefix(&prefix) {
            let (k, v) = kv?;
            let task: TaskId = decode(&k[prefix.len()..])
                .map_err(|source| StoreError::Decode { key: "task_results".into(), source })?;
            out.push((task, v.to_vec()));
        }
        Ok(out)
    }

    /// Drops the task results of a finished job (its grasp set is stored).
    fn delete_results_of(&self, job: &JobId) -> Result<(), StoreError> {
        let mut prefix = job.as_str().as_bytes().to_vec();
        prefix.push(0);
        let keys: Vec<_> = self.results.scan_prefix(&prefix).keys().collect::<Result<_, _>>()?;
        for k in keys {
            self.results.remove(k)?;
        }
        Ok(())
    }

    /// A persistent counter, incremented and flushed: the coordinator's epoch.
    fn next_epoch(&self) -> Result<u32, StoreError> {
        let old = self
            .db
            .get("epoch")?
            .and_then(|v| v.as_ref().try_into().ok())
            .map(u32::from_le_bytes)
            .unwrap_or(0);
        let new = old.wrapping_add(1);
        self.db.insert("epoch", &new.to_le_bytes())?;
        self.flush()?;
        Ok(new)
    }
}
