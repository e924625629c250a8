//! Durable state in sled, behind the small [`Storage`] trait: canonical meshes by hash, grasp
//! sets by (mesh hash, params hash), job records and task results. Writes become durable at
//! [`Storage::flush`]; the coordinator acknowledges nothing before it (group commit).
//!
//! Every failure is classified ([`FaultKind`]): a full disk, a permission problem, a lock
//! held by another process, a missing or unusable directory, corruption, or another I/O
//! error. Opening refuses to start on all of them but corruption, touching nothing; only a
//! database that sled reports as corrupt (or panics on) is moved aside to
//! `<dir>.corrupt-<n>`, and the log says how to restore it.
//!
//! After a failed write or flush sled refuses every later write (its global error), so the
//! store remembers the fault, fails further writes at once with it, and is made usable again
//! by [`Storage::reopen`] (which the engine thread calls once the cause is gone).

use std::io::{ErrorKind, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError, RwLock};

use planner::mesh::MeshHash;
use protocol::msg::{GraspSetEntry, Refusal, Refused, ResultBatch, StoredResult};
use protocol::{JobId, ParamsHash, TaskId, decode_record, encode_record};
use serde::{Deserialize, Serialize};

use crate::engine::{JobRecord, decode_job};

mod parts;

use parts::Values;

/// The class of a storage failure: decides between refusing, retrying and quarantining.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// No space left on the device (ENOSPC, EDQUOT).
    Full,
    /// Permission denied or a read-only file system (EACCES, EPERM, EROFS).
    Denied,
    /// Another process holds the database's lock (a second coordinator on the same --db).
    Locked,
    /// The path exists but is not a directory.
    NotADirectory,
    /// The directory's parent does not exist.
    MissingParent,
    /// sled reports corrupt data (or panicked reading it).
    Corrupt,
    /// Any other I/O error.
    Io,
    /// The failed handle could not be closed: sled's own flush on closing it did not return
    /// (see the `parts` module). Only a new process can open the database again.
    Stuck,
}

/// A classified storage failure, naming the database directory.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}", describe(*kind, path, detail))]
pub struct Fault {
    /// Its class.
    pub kind: FaultKind,
    /// The database directory.
    pub path: PathBuf,
    /// The underlying error, for a person.
    pub detail: String,
}

fn describe(kind: FaultKind, path: &Path, detail: &str) -> String {
    let p = path.display();
    match kind {
        FaultKind::Full => format!("no space left on the device holding the database {p}"),
        FaultKind::Denied => format!("permission denied on the database {p}: {detail}"),
        FaultKind::Locked => format!(
            "the database {p} is in use by another process (is a second dnaas-coordinator \
             running with the same --db?)"
        ),
        FaultKind::NotADirectory => format!("the database path {p} is not a directory"),
        FaultKind::MissingParent => {
            format!("the parent directory of the database path {p} does not exist")
        }
        FaultKind::Corrupt => format!("the database {p} is corrupt: {detail}"),
        FaultKind::Stuck => format!(
            "the database {p} cannot be closed after a storage failure ({detail}); only a \
             restart of the coordinator can open it again"
        ),
        FaultKind::Io => format!("I/O error on the database {p}: {detail}"),
    }
}

/// A storage failure.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// Opening, a write or a flush failed (classified).
    #[error(transparent)]
    Fault(Fault),
    /// A stored value does not decode (written by another version?).
    #[error("storage: corrupt value under {key}: {source}")]
    Decode {
        /// Which key.
        key: String,
        /// Why.
        #[source]
        source: protocol::CodecError,
    },
    /// A long value's parts are missing or do not match its manifest.
    #[error("storage: damaged value: {0}")]
    Damaged(String),
    /// sled reported an error (classified into a [`Fault`] before it leaves the store).
    #[error("storage: {0}")]
    Sled(#[from] sled::Error),
}

impl StoreError {
    /// The class of the failure.
    pub fn kind(&self) -> FaultKind {
        match self {
            StoreError::Fault(f) => f.kind,
            StoreError::Decode { .. } | StoreError::Damaged(_) => FaultKind::Corrupt,
            StoreError::Sled(e) => classify_sled(e).0,
        }
    }

    /// The refusal both surfaces send for it: `storage_full` for a full disk (HTTP 507),
    /// else `storage_failed` (HTTP 503), both with a retry hint and saying nothing was kept.
    pub fn refused(&self) -> Refused {
        let (code, message) = match self.kind() {
            FaultKind::Full => (
                Refusal::StorageFull,
                format!(
                    "the coordinator's disk is full: nothing was recorded; retry when space \
                     is freed ({self})"
                ),
            ),
            _ => (Refusal::StorageFailed, format!("storage failed: nothing was recorded ({self})")),
        };
        Refused { code, message, retry_after_ms: Some(1000) }
    }
}

fn classify_io(e: &std::io::Error) -> FaultKind {
    match e.raw_os_error() {
        Some(28) | Some(122) => return FaultKind::Full, // ENOSPC, EDQUOT
        Some(13) | Some(1) | Some(30) => return FaultKind::Denied, // EACCES, EPERM, EROFS
        Some(20) => return FaultKind::NotADirectory,    // ENOTDIR
        _ => {}
    }
    match e.kind() {
        ErrorKind::PermissionDenied | ErrorKind::ReadOnlyFilesystem => FaultKind::Denied,
        ErrorKind::StorageFull | ErrorKind::QuotaExceeded => FaultKind::Full,
        ErrorKind::NotADirectory => FaultKind::NotADirectory,
        ErrorKind::UnexpectedEof | ErrorKind::InvalidData => FaultKind::Corrupt,
        _ if e.to_string().contains("could not acquire lock") => FaultKind::Locked,
        _ => FaultKind::Io,
    }
}

fn classify_sled(e: &sled::Error) -> (FaultKind, String) {
    match e {
        sled::Error::Io(io) => (classify_io(io), io.to_string()),
        sled::Error::Corruption { at, .. } => {
            (FaultKind::Corrupt, format!("sled read corrupted data at {at:?}"))
        }
        sled::Error::ReportableBug(m) => (FaultKind::Corrupt, format!("sled bug: {m}")),
        sled::Error::Unsupported(m) => (FaultKind::Io, format!("unsupported: {m}")),
        sled::Error::CollectionNotFound(_) => (FaultKind::Io, e.to_string()),
    }
}

fn fault(kind: FaultKind, path: &Path, detail: impl Into<String>) -> StoreError {
    StoreError::Fault(Fault { kind, path: path.to_path_buf(), detail: detail.into() })
}

/// How [`SledStore::open`] went.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum OpenOutcome {
    /// Opened the existing database (or created a new one where none was).
    Opened,
    /// sled reported the existing database corrupt: it was moved to this path and a new one
    /// was created.
    Quarantined(PathBuf),
}

/// Metadata stored beside each grasp set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SetMeta {
    job: JobId,
    created_ms: u64,
}

/// Longest file name kept for a mesh (bytes of UTF-8).
pub const MAX_MESH_NAME: usize = 255;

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

/// How to open the database.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoreConfig {
    /// The database directory (created if absent; its parent must exist).
    pub dir: PathBuf,
    /// sled's page cache, bytes (sled's own default is 1 GiB).
    pub cache_capacity_bytes: u64,
}

impl StoreConfig {
    /// The default cache size (64 MiB).
    pub const DEFAULT_CACHE_BYTES: u64 = 64 << 20;

    /// A config for `dir` with the default cache size.
    pub fn new(dir: impl Into<PathBuf>) -> StoreConfig {
        StoreConfig { dir: dir.into(), cache_capacity_bytes: Self::DEFAULT_CACHE_BYTES }
    }
}

/// The open sled database and its trees.
struct Trees {
    db: sled::Db,
    meshes: sled::Tree,
    mesh_meta: sled::Tree,
    /// The file name a mesh was last uploaded under (UTF-8, at most [`MAX_MESH_NAME`] bytes).
    mesh_names: sled::Tree,
    sets: sled::Tree,
    set_meta: sled::Tree,
    jobs: sled::Tree,
    results: sled::Tree,
    /// Where long values of the trees above are (see [`parts`]).
    manifests: sled::Tree,
    parts: sled::Tree,
}

impl Trees {
    fn open(db: sled::Db) -> Result<Trees, sled::Error> {
        Ok(Trees {
            meshes: db.open_tree("meshes")?,
            mesh_meta: db.open_tree("mesh_meta")?,
            mesh_names: db.open_tree("mesh_names")?,
            sets: db.open_tree("grasp_sets")?,
            set_meta: db.open_tree("grasp_set_meta")?,
            jobs: db.open_tree("jobs")?,
            results: db.open_tree("task_results")?,
            manifests: db.open_tree("manifests")?,
            parts: db.open_tree("parts")?,
            db,
        })
    }

    fn values<'a>(&'a self, tag: u8, main: &'a sled::Tree) -> Values<'a> {
        Values { tag, main, manifests: &self.manifests, parts: &self.parts, db: &self.db }
    }

    /// Meshes, grasp sets and task results: the trees whose values may be long.
    fn mesh_values(&self) -> Values<'_> {
        self.values(1, &self.meshes)
    }

    fn set_values(&self) -> Values<'_> {
        self.values(2, &self.sets)
    }

    fn result_values(&self) -> Values<'_> {
        self.values(3, &self.results)
    }

    /// Removes every stored result of `job`.
    fn remove_results(&self, job: &JobId) -> Result<(), StoreError> {
        let values = self.result_values();
        for k in values.keys_with_prefix(&results_prefix(job))? {
            values.remove(&k)?;
        }
        Ok(())
    }
}

/// The coordinator's database in sled.
pub struct SledStore {
    cfg: StoreConfig,
    /// `None` between closing a faulted handle and reopening it.
    trees: RwLock<Option<Trees>>,
    /// The first write failure since the last (re)open: later writes fail with it at once.
    fault: Mutex<Option<Fault>>,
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
    k.extend_from_slice(&encode_record(task));
    k
}

/// The last of each task's results, in the order of their first appearance. A result that
/// is replaced (a sample chunk's, merged after it waited) has a record of its own,
/// overwritten in place; should a task's result ever be stored again in a record of several,
/// which is never rewritten, the later record holds the later form (records of one result
/// come first, then records of several in the order they were written).
fn latest_of_each(results: Vec<(TaskId, Vec<u8>)>) -> Vec<(TaskId, Vec<u8>)> {
    let mut at: std::collections::BTreeMap<TaskId, usize> = std::collections::BTreeMap::new();
    let mut out: Vec<(TaskId, Vec<u8>)> = Vec::with_capacity(results.len());
    for (task, bytes) in results {
        match at.get(&task) {
            Some(&i) => out[i].1 = bytes,
            None => {
                at.insert(task.clone(), out.len());
                out.push((task, bytes));
            }
        }
    }
    out
}

/// After a job's prefix, this byte starts the key of a record of several results (the key
/// of a one-result record goes on with its encoded task id, which starts with the record
/// version, 1); a number from sled's id generator, unique in the database, follows it.
const BATCH_MARK: u8 = 0xff;

fn batch_key(job: &JobId, id: u64) -> Vec<u8> {
    let mut k = results_prefix(job);
    k.push(BATCH_MARK);
    k.extend_from_slice(&id.to_be_bytes());
    k
}

fn results_prefix(job: &JobId) -> Vec<u8> {
    let mut prefix = job.as_str().as_bytes().to_vec();
    prefix.push(0);
    prefix
}

/// What the coordinator needs of durable storage. [`SledStore`] is the implementation;
/// tests may wrap it to inject failures. Writes become durable at [`Storage::flush`].
pub trait Storage: Send + Sync {
    /// Makes every previous write durable.
    fn flush(&self) -> Result<(), StoreError>;

    /// The write failure that made the store refuse writes, until [`Storage::reopen`].
    fn fault(&self) -> Option<Fault>;

    /// Closes and reopens the database (clearing the fault) when the cause is gone.
    fn reopen(&self) -> Result<(), StoreError>;

    /// Bytes the database takes on disk, for `GET /metrics` (`None` when unknown; a failure
    /// to measure is not a storage fault).
    fn size_on_disk(&self) -> Option<u64> {
        None
    }

    /// Stores a canonical mesh (encoded `MeshBlob`).
    fn put_mesh(&self, hash: &MeshHash, blob: &[u8]) -> Result<(), StoreError>;

    /// Stores the listing facts of a mesh, unless it has them already (keeps `created_ms`).
    fn put_mesh_meta(&self, hash: &MeshHash, meta: &MeshMeta) -> Result<(), StoreError>;

    /// Records the file name a mesh was uploaded under (the latest upload's name wins).
    fn put_mesh_name(&self, hash: &MeshHash, name: &str) -> Result<(), StoreError>;

    /// The file name a mesh was last uploaded under, if one was given.
    fn mesh_name(&self, hash: &MeshHash) -> Result<Option<String>, StoreError>;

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

    /// One job record.
    fn get_job(&self, job: &JobId) -> Result<Option<JobRecord>, StoreError>;

    /// Removes a job record and its task results (a submission that was never accepted).
    fn delete_job(&self, job: &JobId) -> Result<(), StoreError>;

    /// Every job record, and the records that do not decode (kept as they are).
    fn jobs(&self) -> Result<JobScan, StoreError>;

    /// Stores the encoded result of `task` as a record of its own, replacing the one there
    /// (the layout of every result before [`Storage::put_results`]; today a sample chunk's,
    /// whose stored form is replaced when it is merged).
    fn put_result(&self, task: &TaskId, output: &[u8]) -> Result<(), StoreError>;

    /// Stores the encoded results of several tasks of `job` as one record, a
    /// [`ResultBatch`]: one insert for the lot.
    fn put_results(&self, job: &JobId, results: Vec<StoredResult>) -> Result<(), StoreError>;

    /// Every stored result of `job`, from records of one result and of many alike.
    fn results_of(&self, job: &JobId) -> Result<ResultScan, StoreError>;

    /// Drops the task results of a job that ended (done, failed or cancelled).
    fn delete_results_of(&self, job: &JobId) -> Result<(), StoreError>;

    /// A persistent counter, incremented and flushed: the coordinator's epoch.
    fn next_epoch(&self) -> Result<u32, StoreError>;
}

/// A shared handle on the coordinator's storage.
pub type Store = Arc<dyn Storage>;

/// What a scan of the job records found.
#[derive(Debug, Default)]
pub struct JobScan {
    /// The records that decode.
    pub records: Vec<JobRecord>,
    /// The ones that do not: `(job id as stored, why)`. They are reported, never replayed,
    /// and their bytes are left alone.
    pub unreadable: Vec<(String, String)>,
}

/// What a job's stored results hold.
#[derive(Debug, Default, PartialEq)]
pub struct ResultScan {
    /// `(task, encoded output)`, those of one-result records first, in key order.
    pub results: Vec<(TaskId, Vec<u8>)>,
    /// Why each record of several results that does not decode cannot be read (its tasks
    /// are then unknown). Its bytes are left alone.
    pub unreadable: Vec<String>,
}

/// Checks the directory before sled touches it: it exists and is a directory, or it is
/// absent and its parent exists (then it is created).
fn prepare_dir(dir: &Path) -> Result<(), StoreError> {
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => Ok(()),
        Ok(_) => Err(fault(FaultKind::NotADirectory, dir, "")),
        Err(e) if e.kind() == ErrorKind::NotFound => {
            let parent = match dir.parent() {
                Some(p) if !p.as_os_str().is_empty() => p,
                _ => Path::new("."),
            };
            if !parent.is_dir() {
                return Err(fault(FaultKind::MissingParent, dir, ""));
            }
            std::fs::create_dir(dir).map_err(|e| fault(classify_io(&e), dir, e.to_string()))
        }
        Err(e) => Err(fault(classify_io(&e), dir, e.to_string())),
    }
}

/// Removes the snapshots sled started but never finished (`snap.<lsn>.generating`). sled
/// 0.34 writes a snapshot under that name and renames it when complete; a write cut short
/// (a full disk, a crash) leaves the partial file behind, and the next open takes it for
/// the newest snapshot and reports the whole database corrupt. The log is the source of
/// truth (an unfinished snapshot replaces nothing), so dropping the file loses nothing.
fn remove_unfinished_snapshots(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if name.starts_with("snap.") && name.ends_with(".generating") {
            match std::fs::remove_file(entry.path()) {
                Ok(()) => tracing::warn!(
                    db = %dir.display(), file = %name,
                    "removed an unfinished sled snapshot (a write cut short)"
                ),
                Err(e) => tracing::warn!(
                    db = %dir.display(), file = %name, error = %e,
                    "cannot remove an unfinished sled snapshot"
                ),
            }
        }
    }
}

/// Opens sled, catching its panics (it panics on some damaged files).
fn open_sled(cfg: &StoreConfig) -> Result<Trees, StoreError> {
    remove_unfinished_snapshots(&cfg.dir);
    let c = cfg.clone();
    let opened = std::panic::catch_unwind(move || {
        sled::Config::new()
            .path(&c.dir)
            .cache_capacity(c.cache_capacity_bytes)
            .open()
            .and_then(Trees::open)
    });
    match opened {
        Ok(Ok(t)) => Ok(t),
        Ok(Err(e)) => {
            let (kind, detail) = classify_sled(&e);
            Err(fault(kind, &cfg.dir, detail))
        }
        Err(_) => Err(fault(FaultKind::Corrupt, &cfg.dir, "sled panicked while opening it")),
    }
}

/// How long closing a failed sled handle may take before the store gives up on it.
const CLOSE_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// Drops `trees` (sled flushes on drop) on a thread of its own and waits at most `limit`;
/// `Err` when it did not finish (the thread is left behind, holding the handle).
fn close_within(trees: Trees, limit: std::time::Duration) -> Result<(), ()> {
    let (tx, rx) = std::sync::mpsc::channel();
    let spawned = std::thread::Builder::new().name("dnaas-sled-close".into()).spawn(move || {
        drop(trees);
        let _ = tx.send(());
    });
    match spawned {
        Ok(_) => rx.recv_timeout(limit).map_err(|_| ()),
        Err(_) => Err(()),
    }
}

/// Writes, syncs and removes a small file in `dir`: whether it takes writes at all.
fn probe_writable(dir: &Path) -> Result<(), std::io::Error> {
    let p = dir.join(".dnaas-write-probe");
    let r = std::fs::File::create(&p).and_then(|mut f| {
        f.write_all(&[0u8; 64 << 10])?;
        f.sync_all()
    });
    let _ = std::fs::remove_file(&p);
    r
}

impl SledStore {
    /// Opens (or creates) the database. Refuses (touching nothing) when the directory is
    /// unusable, full, not permitted or locked by another process; quarantines it only when
    /// sled reports corruption.
    pub fn open(cfg: &StoreConfig) -> Result<(Arc<SledStore>, OpenOutcome), StoreError> {
        let dir = &cfg.dir;
        prepare_dir(dir)?;
        let (trees, outcome) = match open_sled(cfg) {
            Ok(t) => (t, OpenOutcome::Opened),
            Err(e) if e.kind() == FaultKind::Corrupt => {
                // A panic or an I/O error while reading can also come from a full or
                // read-only disk: quarantine only a directory that takes writes.
                probe_writable(dir).map_err(|io| fault(classify_io(&io), dir, io.to_string()))?;
                let aside = quarantine_path(dir);
                std::fs::rename(dir, &aside)
                    .map_err(|io| fault(classify_io(&io), dir, io.to_string()))?;
                tracing::error!(
                    db = %dir.display(), error = %e, moved_to = %aside.display(),
                    "the database is corrupt: moved aside, starting with an empty one. To \
                     restore it, stop the coordinator, move {} away and rename {} back to {}",
                    dir.display(), aside.display(), dir.display()
                );
                prepare_dir(dir)?;
                (open_sled(cfg)?, OpenOutcome::Quarantined(aside))
            }
            Err(e) => return Err(e),
        };
        let store = SledStore {
            cfg: cfg.clone(),
            trees: RwLock::new(Some(trees)),
            fault: Mutex::new(None),
        };
        Ok((Arc::new(store), outcome))
    }

    fn fault_of(&self, e: StoreError) -> StoreError {
        match e {
            StoreError::Sled(s) => {
                let (kind, detail) = classify_sled(&s);
                fault(kind, &self.cfg.dir, detail)
            }
            other => other,
        }
    }

    fn read<T>(&self, f: impl FnOnce(&Trees) -> Result<T, StoreError>) -> Result<T, StoreError> {
        let g = self.trees.read().unwrap_or_else(PoisonError::into_inner);
        let Some(t) = g.as_ref() else { return Err(self.closed()) };
        f(t).map_err(|e| self.fault_of(e))
    }

    fn write<T>(&self, f: impl FnOnce(&Trees) -> Result<T, StoreError>) -> Result<T, StoreError> {
        if let Some(f) = self.fault() {
            return Err(StoreError::Fault(f));
        }
        let g = self.trees.read().unwrap_or_else(PoisonError::into_inner);
        let Some(t) = g.as_ref() else { return Err(self.closed()) };
        let r = f(t).map_err(|e| self.fault_of(e));
        if let Err(StoreError::Fault(f)) = &r {
            let mut slot = self.fault.lock().unwrap_or_else(PoisonError::into_inner);
            if slot.is_none() {
                tracing::error!(error = %f, "storage write failed: refusing writes until it is reopened");
                *slot = Some(f.clone());
            }
        }
        r
    }

    fn closed(&self) -> StoreError {
        StoreError::Fault(self.fault().unwrap_or_else(|| Fault {
            kind: FaultKind::Io,
            path: self.cfg.dir.clone(),
            detail: "the database is closed".into(),
        }))
    }
}

fn quarantine_path(dir: &Path) -> PathBuf {
    let mut n = 0;
    loop {
        let p = PathBuf::from(format!("{}.corrupt-{n}", dir.display()));
        if !p.exists() {
            return p;
        }
        n += 1;
    }
}

impl Storage for SledStore {
    fn flush(&self) -> Result<(), StoreError> {
        self.write(|t| {
            t.db.flush()?;
            Ok(())
        })
    }

    fn fault(&self) -> Option<Fault> {
        self.fault.lock().unwrap_or_else(PoisonError::into_inner).clone()
    }

    fn reopen(&self) -> Result<(), StoreError> {
        let mut g = self.trees.write().unwrap_or_else(PoisonError::into_inner);
        // sled's file lock is per open file: the old handle must be gone before reopening.
        if let Some(old) = g.take() {
            close_within(old, CLOSE_TIMEOUT).map_err(|()| {
                fault(
                    FaultKind::Stuck,
                    &self.cfg.dir,
                    format!("sled did not finish closing within {} s", CLOSE_TIMEOUT.as_secs()),
                )
            })?;
        }
        // A directory that takes no writes cannot be reopened usefully.
        probe_writable(&self.cfg.dir)
            .map_err(|io| fault(classify_io(&io), &self.cfg.dir, io.to_string()))?;
        // The lock of the handle just closed can outlive it for a moment: a process forked
        // meanwhile (any spawn in this process) holds its descriptor until it execs. So a
        // `Locked` right after closing is retried briefly before it counts.
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(1);
        let t = loop {
            match open_sled(&self.cfg) {
                Err(e) if e.kind() == FaultKind::Locked && std::time::Instant::now() < deadline => {
                    std::thread::sleep(std::time::Duration::from_millis(10));
                }
                other => break other?,
            }
        };
        *g = Some(t);
        *self.fault.lock().unwrap_or_else(PoisonError::into_inner) = None;
        Ok(())
    }

    fn put_mesh(&self, hash: &MeshHash, blob: &[u8]) -> Result<(), StoreError> {
        self.write(|t| t.mesh_values().insert(&hash.0, blob))
    }

    fn put_mesh_meta(&self, hash: &MeshHash, meta: &MeshMeta) -> Result<(), StoreError> {
        self.write(|t| {
            let _ =
                t.mesh_meta.compare_and_swap(hash.0, None::<&[u8]>, Some(encode_record(meta)))?;
            Ok(())
        })
    }

    fn put_mesh_name(&self, hash: &MeshHash, name: &str) -> Result<(), StoreError> {
        self.write(|t| {
            t.mesh_names.insert(hash.0, name.as_bytes())?;
            Ok(())
        })
    }

    fn mesh_name(&self, hash: &MeshHash) -> Result<Option<String>, StoreError> {
        self.read(|t| {
            // Written from a checked `&str`; a damaged value reads as no name.
            Ok(t.mesh_names.get(hash.0)?.and_then(|v| String::from_utf8(v.to_vec()).ok()))
        })
    }

    fn list_meshes(&self) -> Result<Vec<(MeshHash, Option<MeshMeta>)>, StoreError> {
        self.read(|t| {
            let mut out = Vec::new();
            for k in t.mesh_values().keys_with_prefix(&[])? {
                let Ok(bytes) = <[u8; 32]>::try_from(k.as_ref()) else { continue };
                let hash = MeshHash(bytes);
                let meta = match t.mesh_meta.get(hash.0)? {
                    Some(v) => Some(decode_record(&v).map_err(|source| StoreError::Decode {
                        key: format!("mesh_meta/{hash}"),
                        source,
                    })?),
                    None => None,
                };
                out.push((hash, meta));
            }
            Ok(out)
        })
    }

    fn has_mesh(&self, hash: &MeshHash) -> Result<bool, StoreError> {
        self.read(|t| t.mesh_values().contains(&hash.0))
    }

    fn get_mesh(&self, hash: &MeshHash) -> Result<Option<Vec<u8>>, StoreError> {
        self.read(|t| t.mesh_values().get(&hash.0))
    }

    fn put_grasp_set(
        &self,
        mesh: &MeshHash,
        params: &ParamsHash,
        job: &JobId,
        created_ms: u64,
        set: &[u8],
    ) -> Result<(), StoreError> {
        self.write(|t| {
            let k = set_key(mesh, params);
            t.set_values().insert(&k, set)?;
            t.set_meta.insert(&k, encode_record(&SetMeta { job: job.clone(), created_ms }))?;
            Ok(())
        })
    }

    fn get_grasp_set(
        &self,
        mesh: &MeshHash,
        params: &ParamsHash,
    ) -> Result<Option<Vec<u8>>, StoreError> {
        self.read(|t| t.set_values().get(&set_key(mesh, params)))
    }

    fn list_grasp_sets(&self, mesh: &MeshHash) -> Result<Vec<GraspSetEntry>, StoreError> {
        self.read(|t| {
            let mut out = Vec::new();
            for kv in t.set_meta.scan_prefix(mesh.0) {
                let (k, v) = kv?;
                let Ok(params_hash) = std::str::from_utf8(&k[32..]).map(str::to_string) else {
                    continue;
                };
                let Ok(params_hash) = ParamsHash::new(params_hash) else { continue };
                let meta: SetMeta = decode_record(&v).map_err(|source| StoreError::Decode {
                    key: "grasp_set_meta".into(),
                    source,
                })?;
                out.push(GraspSetEntry { params_hash, job: meta.job, created_ms: meta.created_ms });
            }
            Ok(out)
        })
    }

    fn put_job(&self, job: &JobRecord) -> Result<(), StoreError> {
        self.write(|t| {
            t.jobs.insert(job.id.as_str().as_bytes(), encode_record(job))?;
            Ok(())
        })
    }

    fn get_job(&self, job: &JobId) -> Result<Option<JobRecord>, StoreError> {
        self.read(|t| match t.jobs.get(job.as_str().as_bytes())? {
            None => Ok(None),
            Some(v) => decode_job(&v)
                .map(Some)
                .map_err(|source| StoreError::Decode { key: format!("jobs/{job}"), source }),
        })
    }

    fn delete_job(&self, job: &JobId) -> Result<(), StoreError> {
        self.write(|t| {
            t.jobs.remove(job.as_str().as_bytes())?;
            t.remove_results(job)
        })
    }

    fn jobs(&self) -> Result<JobScan, StoreError> {
        self.read(|t| {
            let mut out = JobScan::default();
            for kv in t.jobs.iter() {
                let (k, v) = kv?;
                match decode_job(&v) {
                    Ok(rec) => out.records.push(rec),
                    Err(e) => out
                        .unreadable
                        .push((String::from_utf8_lossy(&k).into_owned(), e.to_string())),
                }
            }
            Ok(out)
        })
    }

    fn put_result(&self, task: &TaskId, output: &[u8]) -> Result<(), StoreError> {
        self.write(|t| t.result_values().insert(&result_key(task), output))
    }

    fn put_results(&self, job: &JobId, results: Vec<StoredResult>) -> Result<(), StoreError> {
        self.write(|t| {
            let key = batch_key(job, t.db.generate_id()?);
            t.result_values().insert(&key, &encode_record(&ResultBatch { results }))
        })
    }

    fn results_of(&self, job: &JobId) -> Result<ResultScan, StoreError> {
        self.read(|t| {
            let prefix = results_prefix(job);
            let mut out = ResultScan::default();
            let values = t.result_values();
            for k in values.keys_with_prefix(&prefix)? {
                let rest = &k[prefix.len()..];
                if rest.first() == Some(&BATCH_MARK) {
                    let Some(v) = values.get(&k)? else { continue };
                    match decode_record::<ResultBatch>(&v) {
                        Ok(b) => {
                            out.results.extend(b.results.into_iter().map(|r| (r.task, r.output)))
                        }
                        Err(e) => out.unreadable.push(format!(
                            "a stored record of several task results cannot be read: {e}"
                        )),
                    }
                    continue;
                }
                let task: TaskId = decode_record(rest)
                    .map_err(|source| StoreError::Decode { key: "task_results".into(), source })?;
                if let Some(v) = values.get(&k)? {
                    out.results.push((task, v));
                }
            }
            out.results = latest_of_each(out.results);
            Ok(out)
        })
    }

    fn delete_results_of(&self, job: &JobId) -> Result<(), StoreError> {
        self.write(|t| t.remove_results(job))
    }

    fn size_on_disk(&self) -> Option<u64> {
        let g = self.trees.read().unwrap_or_else(PoisonError::into_inner);
        g.as_ref().and_then(|t| t.db.size_on_disk().ok())
    }

    fn next_epoch(&self) -> Result<u32, StoreError> {
        self.write(|t| {
            let old =
                t.db.get("epoch")?
                    .and_then(|v| v.as_ref().try_into().ok())
                    .map(u32::from_le_bytes)
                    .unwrap_or(0);
            let new = old.wrapping_add(1);
            t.db.insert("epoch", &new.to_le_bytes())?;
            t.db.flush()?;
            Ok(new)
        })
    }
}

#[cfg(test)]
mod tests {
    //! Opening: which failures refuse and which quarantine.

    use super::*;

    /// A task's result stored again is read back in its latest form, whichever layouts hold
    /// the forms (a record of one result from an older build, records of several), also
    /// after reopening; another task's and another job's results are untouched.
    #[test]
    fn the_latest_stored_form_of_a_result_is_the_one_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = StoreConfig::new(dir.path().join("db"));
        let job = JobId::new("j").unwrap();
        let task = |chunk| TaskId { job: job.clone(), stage: protocol::TaskStage::Noop, chunk };
        let one = |chunk, form: &[u8]| StoredResult { task: task(chunk), output: form.to_vec() };
        {
            let (store, _) = SledStore::open(&cfg).unwrap();
            store.put_result(&task(0), b"old layout").unwrap();
            store.put_results(&job, vec![one(1, b"raw"), one(2, b"only")]).unwrap();
            store.put_results(&job, vec![one(0, b"newer"), one(1, b"kept")]).unwrap();
            let other = JobId::new("k").unwrap();
            let theirs = StoredResult {
                task: TaskId { job: other.clone(), ..task(1) },
                output: b"x".to_vec(),
            };
            store.put_results(&other, vec![theirs]).unwrap();
            store.flush().unwrap();
        }
        let (store, _) = SledStore::open(&cfg).unwrap();
        let mut got = store.results_of(&job).unwrap().results;
        got.sort();
        let want: Vec<(TaskId, Vec<u8>)> = vec![
            (task(0), b"newer".to_vec()),
            (task(1), b"kept".to_vec()),
            (task(2), b"only".to_vec()),
        ];
        assert_eq!(got, want);
        assert_eq!(store.results_of(&JobId::new("k").unwrap()).unwrap().results.len(), 1);
    }

    #[test]
    fn a_second_open_of_a_locked_database_is_refused_and_moves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = StoreConfig::new(dir.path().join("db"));
        let (first, _) = SledStore::open(&cfg).unwrap();
        first.next_epoch().unwrap();
        let e = SledStore::open(&cfg).err().expect("a second open must fail");
        assert_eq!(e.kind(), FaultKind::Locked, "{e}");
        assert!(e.to_string().contains(&cfg.dir.display().to_string()), "{e}");
        assert!(!dir.path().join("db.corrupt-0").exists(), "the live database was moved aside");
        assert_eq!(first.next_epoch().unwrap(), 2, "the first handle lost its database");
    }

    /// The soak's finding F1: a snapshot cut short by a full disk (sled leaves
    /// `snap.<lsn>.generating` behind) made the next open report corruption and move the
    /// intact database aside.
    #[test]
    fn an_unfinished_snapshot_left_by_a_full_disk_hides_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = StoreConfig::new(dir.path().join("db"));
        {
            let (store, _) = SledStore::open(&cfg).unwrap();
            assert_eq!(store.next_epoch().unwrap(), 1);
            store.flush().unwrap();
        }
        // What ENOSPC leaves: a few bytes of a snapshot that was never renamed.
        std::fs::write(cfg.dir.join("snap.FFFFFFFFFFFFFFF0.generating"), [0u8; 7]).unwrap();
        let (store, outcome) = SledStore::open(&cfg).expect("reopen");
        assert_eq!(outcome, OpenOutcome::Opened, "the intact database was moved aside");
        assert_eq!(store.next_epoch().unwrap(), 2, "the stored epoch was lost");
        assert!(!cfg.dir.join("snap.FFFFFFFFFFFFFFF0.generating").exists());
    }

    #[test]
    fn a_missing_parent_or_a_file_path_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let e = SledStore::open(&StoreConfig::new(dir.path().join("no/such/db"))).err().unwrap();
        assert_eq!(e.kind(), FaultKind::MissingParent, "{e}");
        assert!(!dir.path().join("no").exists());
        let file = dir.path().join("file");
        std::fs::write(&file, b"x").unwrap();
        let e = SledStore::open(&StoreConfig::new(&file)).err().unwrap();
        assert_eq!(e.kind(), FaultKind::NotADirectory, "{e}");
        assert_eq!(std::fs::read(&file).unwrap(), b"x");
    }
}
