//! Job intake: decode a submission, parse and validate the mesh with the planner (behind
//! its panic boundary, off the async executor), hash it, answer from the cache when the
//! (mesh, params) pair is known, else queue the job with the mesh's write, which the commit
//! thread makes with the job's record (`pending`). A mesh just loaded is handed to the
//! in-process workers (the `offer`) at once, so that they index it while the store works; a
//! mesh the store already holds is not written again, and a file uploaded again is not even
//! parsed again (`uploads`).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use planner::math::Point3;
use planner::mesh::{LoadOptions, LoadedMesh, Mesh, MeshFormat, MeshHash, load};
use planner::output::MeshSummary;
use planner::params::PlanParams;
use protocol::msg::{
    GraspsReply, JobState, MeshBlob, MeshSource, Refusal, Refused, Submission, SubmitReply,
};
use protocol::{JobId, ParamsHash, decode, decode_record, encode_record};

use crate::engine::{JobKind, JobRecord};
use crate::pending::{MeshWrite, PendingMeshes};
use crate::store::{MeshMeta, Store};
use crate::uploads::{UploadKey, Uploads};

fn refused(code: Refusal, message: impl Into<String>) -> Refused {
    Refused { code, message: message.into(), retry_after_ms: None }
}

/// What intake does with a mesh it has just loaded and hashed, before storing it: offer it
/// to the in-process workers (or nothing, without them).
pub(crate) type Offer<'a> = &'a (dyn Fn(MeshHash, LoadedMesh) + Sync);

/// A validated submission, ready for the engine, or an immediate answer.
pub(crate) enum Intake {
    /// Queue this job, and write its mesh with its record (`None`: the store holds it).
    Queue(Box<JobRecord>, Option<Box<MeshWrite>>),
    /// Answer now (cache hit or refusal).
    Answer(SubmitReply),
}

static COUNTER: AtomicU64 = AtomicU64::new(0);

fn now_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as u64)
        .unwrap_or(0)
}

/// A fresh job id: time, a process-wide counter and the process id, in hex.
pub(crate) fn new_job_id() -> JobId {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let id = format!("j{:x}-{:x}-{n:x}", now_ms(), std::process::id());
    // ok: hex digits and dashes are always a valid id.
    JobId::new(id).expect("generated ids are valid")
}

fn summary(mesh: &Mesh, hash: MeshHash, report: &planner::mesh::MeshReport) -> MeshSummary {
    let (lo, hi) = mesh.bounds().unwrap_or_default();
    MeshSummary {
        hash,
        vertices: mesh.vertices.len(),
        faces: mesh.faces.len(),
        closed: report.closed,
        bounds: [[lo.x, lo.y, lo.z], [hi.x, hi.y, hi.z]],
        warnings: report.warnings.clone(),
    }
}

/// Encodes a loaded mesh as the blob workers fetch.
pub(crate) fn blob_of(loaded: &LoadedMesh, hash: MeshHash) -> MeshBlob {
    MeshBlob {
        hash,
        vertices: loaded.mesh.vertices.iter().map(|p| [p.x, p.y, p.z]).collect(),
        faces: loaded.mesh.faces.clone(),
        report: loaded.report.clone(),
    }
}

/// Parses and validates uploaded bytes (blocking: call off the executor).
pub(crate) fn load_mesh(
    data: &[u8],
    obj: bool,
    params: &PlanParams,
) -> Result<(LoadedMesh, MeshHash), Refused> {
    let opts = LoadOptions {
        format: obj.then_some(MeshFormat::Obj),
        units: params.units,
        ..LoadOptions::default()
    };
    load_with(data, &opts)
}

/// Parses and validates uploaded bytes with explicit options (blocking).
pub(crate) fn load_with(
    data: &[u8],
    opts: &LoadOptions,
) -> Result<(LoadedMesh, MeshHash), Refused> {
    let loaded = load(data, opts).map_err(|e| refused(Refusal::InvalidMesh, e.to_string()))?;
    let hash = loaded.mesh.hash();
    Ok((loaded, hash))
}

/// A loaded mesh's summary, its blob record unless the store holds it already, and its
/// listing facts; `offer` gets the mesh once its blob is encoded.
fn encode_mesh(
    store: &Store,
    loaded: LoadedMesh,
    hash: MeshHash,
    offer: Offer<'_>,
) -> Result<(MeshSummary, Option<Vec<u8>>, MeshMeta), crate::store::StoreError> {
    let s = summary(&loaded.mesh, hash, &loaded.report);
    // A mesh's blob is a function of its hash: a stored one is never rewritten.
    let blob = match store.has_mesh(&hash)? {
        true => None,
        false => Some(encode_record(&blob_of(&loaded, hash))),
    };
    offer(hash, loaded);
    let meta = MeshMeta {
        vertices: s.vertices,
        faces: s.faces,
        closed: s.closed,
        bounds: s.bounds,
        created_ms: now_ms(),
    };
    Ok((s, blob, meta))
}

/// Stores a loaded mesh now (its blob, unless the store holds it already, and its listing
/// facts) and returns its summary. `offer` gets the mesh once its blob is encoded, before
/// the write.
pub(crate) fn store_mesh(
    store: &Store,
    loaded: LoadedMesh,
    hash: MeshHash,
    offer: Offer<'_>,
) -> Result<MeshSummary, crate::store::StoreError> {
    let (s, blob, meta) = encode_mesh(store, loaded, hash, offer)?;
    write_mesh(store, &hash, blob.as_deref(), &meta)?;
    Ok(s)
}

/// Writes a mesh's blob record (`None`: the store holds it) and its listing facts, not
/// flushed: now for an upload, or by the commit thread for a submission ([`MeshWrite`]).
pub(crate) fn write_mesh(
    store: &Store,
    hash: &MeshHash,
    blob: Option<&[u8]>,
    meta: &MeshMeta,
) -> Result<(), crate::store::StoreError> {
    if let Some(blob) = blob {
        store.put_mesh(hash, blob)?;
    }
    store.put_mesh_meta(hash, meta)
}

/// Decodes a zenoh submission payload and handles it (blocking: see [`intake`]).
pub(crate) fn intake_bytes(
    store: &Store,
    payload: &[u8],
    uploads: &Uploads,
    offer: Offer<'_>,
    pending: &Arc<PendingMeshes>,
) -> Intake {
    match decode::<Submission>(payload) {
        Ok(sub) => intake(store, sub, uploads, offer, pending),
        Err(e) => Intake::Answer(SubmitReply::Refused(refused(Refusal::BadRequest, e.to_string()))),
    }
}

/// Handles a decoded submission (blocking: parses meshes and reads the store).
pub(crate) fn intake(
    store: &Store,
    sub: Submission,
    uploads: &Uploads,
    offer: Offer<'_>,
    pending: &Arc<PendingMeshes>,
) -> Intake {
    let req = match sub {
        Submission::Noop { tasks } => {
            let record = JobRecord {
                id: new_job_id(),
                kind: JobKind::Noop { tasks: tasks.clamp(1, 1_000_000) },
                state: JobState::Queued,
                error: None,
                created_ms: now_ms(),
                progress: Vec::new(),
            };
            return Intake::Queue(Box::new(record), None);
        }
        Submission::Plan(r) => r,
    };
    if let Err(e) = req.params.validate() {
        return Intake::Answer(SubmitReply::Refused(refused(
            Refusal::InvalidParams,
            e.to_string(),
        )));
    }
    let params_hash = match ParamsHash::new(planner::pipeline::params_hash(&req.params)) {
        Ok(h) => h,
        Err(e) => {
            return Intake::Answer(SubmitReply::Refused(refused(Refusal::Internal, e.to_string())));
        }
    };
    let (summary, write) = match &req.mesh {
        MeshSource::Bytes { data, obj } => {
            let taken = take_in_bytes(store, data, *obj, &req.params, &params_hash, uploads);
            match taken.and_then(|t| t.write_to(store, uploads, offer, pending)) {
                Ok(s) => s,
                Err(answer) => return Intake::Answer(answer),
            }
        }
        MeshSource::Hash(hash) => {
            if let Some(hit) = cached(store, hash, &params_hash) {
                return Intake::Answer(hit);
            }
            let blob = match store.get_mesh(hash) {
                Ok(Some(b)) => b,
                Ok(None) => {
                    return Intake::Answer(SubmitReply::Refused(refused(
                        Refusal::UnknownMesh,
                        format!("no mesh {hash} is stored: upload it first"),
                    )));
                }
                Err(e) => return Intake::Answer(SubmitReply::Refused(e.refused())),
            };
            let blob: MeshBlob = match decode_record(&blob) {
                Ok(b) => b,
                Err(e) => {
                    return Intake::Answer(SubmitReply::Refused(refused(
                        Refusal::Internal,
                        e.to_string(),
                    )));
                }
            };
            let mesh = Mesh {
                vertices: blob.vertices.iter().map(|v| Point3::new(v[0], v[1], v[2])).collect(),
                faces: blob.faces.clone(),
            };
            (summary(&mesh, *hash, &blob.report), None)
        }
    };
    let record = JobRecord {
        id: new_job_id(),
        kind: JobKind::Plan { mesh: summary, params: req.params, params_hash },
        state: JobState::Queued,
        error: None,
        created_ms: now_ms(),
        progress: Vec::new(),
    };
    Intake::Queue(Box::new(record), write)
}

/// An uploaded file's mesh, as intake found it.
enum Taken {
    /// Known by its bytes, and stored.
    Known(MeshSummary),
    /// Loaded now.
    Loaded(UploadKey, LoadedMesh, MeshHash),
}

impl Taken {
    /// The mesh's summary and, for a mesh loaded now, its write (for the job's commit).
    fn write_to(
        self,
        store: &Store,
        uploads: &Uploads,
        offer: Offer<'_>,
        pending: &Arc<PendingMeshes>,
    ) -> Result<(MeshSummary, Option<Box<MeshWrite>>), SubmitReply> {
        match self {
            Taken::Known(s) => Ok((s, None)),
            Taken::Loaded(key, loaded, hash) => {
                let started = std::time::Instant::now();
                let (s, blob, meta) = encode_mesh(store, loaded, hash, offer)
                    .map_err(|e| SubmitReply::Refused(e.refused()))?;
                tracing::debug!(
                    mesh = %hash,
                    encode_ms = started.elapsed().as_secs_f64() * 1e3,
                    "mesh encoded; it is written with the job's record"
                );
                let write = MeshWrite::new(pending, hash, blob, meta);
                uploads.put(key, hash, s.clone());
                Ok((s, Some(Box::new(write))))
            }
        }
    }
}

/// An uploaded file's mesh: remembered from an earlier upload of the same bytes (see
/// [`Uploads`]) while the store holds it, else loaded. `Err` is the immediate answer: a
/// cache hit or a refusal.
fn take_in_bytes(
    store: &Store,
    data: &[u8],
    obj: bool,
    params: &PlanParams,
    params_hash: &ParamsHash,
    uploads: &Uploads,
) -> Result<Taken, SubmitReply> {
    let key = UploadKey::new(data, obj, params.units);
    if let Some((hash, summary)) = uploads.get(&key) {
        if let Some(hit) = cached(store, &hash, params_hash) {
            return Err(hit);
        }
        match store.has_mesh(&hash) {
            Ok(true) => {
                tracing::debug!(bytes = data.len(), mesh = %hash, "mesh known by its bytes");
                return Ok(Taken::Known(summary));
            }
            Ok(false) => uploads.forget(&key),
            Err(e) => return Err(SubmitReply::Refused(e.refused())),
        }
    }
    let started = std::time::Instant::now();
    let (loaded, hash) = load_mesh(data, obj, params).map_err(SubmitReply::Refused)?;
    tracing::debug!(
        bytes = data.len(),
        load_ms = started.elapsed().as_secs_f64() * 1e3,
        "mesh loaded"
    );
    if let Some(hit) = cached(store, &hash, params_hash) {
        return Err(hit);
    }
    Ok(Taken::Loaded(key, loaded, hash))
}

/// The cached grasp set for (mesh, params), as a submit reply.
fn cached(store: &Store, mesh: &MeshHash, params: &ParamsHash) -> Option<SubmitReply> {
    let bytes = store.get_grasp_set(mesh, params).ok()??;
    let GraspsReply::Set(set) = decode_record::<GraspsReply>(&bytes).ok()? else { return None };
    let job = store.list_grasp_sets(mesh).ok()?.into_iter().find(|e| &e.params_hash == params)?.job;
    Some(SubmitReply::Cached { job, set })
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicUsize, Ordering};

    use planner::mesh::Units;

    use super::*;
    use crate::store::{SledStore, StoreConfig};

    fn obj() -> Vec<u8> {
        planner::shapes::cuboid(0.03, 0.045, 0.1).to_obj().into_bytes()
    }

    fn open(dir: &std::path::Path) -> Store {
        let store: Store = SledStore::open(&StoreConfig::new(dir)).expect("open").0;
        store
    }

    fn hash_of(r: &JobRecord) -> MeshHash {
        match &r.kind {
            JobKind::Plan { mesh, .. } => mesh.hash,
            JobKind::Noop { .. } => panic!("a no-op job"),
        }
    }

    /// Submits `data` and makes the mesh's write as the commit thread does; the queued
    /// job's mesh summary (panics on any other answer).
    fn submit(
        store: &Store,
        uploads: &Uploads,
        offers: &AtomicUsize,
        data: &[u8],
        params: PlanParams,
    ) -> MeshSummary {
        let pending = Arc::new(PendingMeshes::default());
        let sub = Submission::Plan(protocol::msg::SubmitRequest {
            mesh: MeshSource::Bytes { data: data.to_vec(), obj: true },
            params,
        });
        let offer = |_: MeshHash, _: LoadedMesh| {
            offers.fetch_add(1, Ordering::Relaxed);
        };
        match intake(store, sub, uploads, &offer, &pending) {
            Intake::Queue(r, write) => {
                if let Some(w) = write {
                    w.write(store).expect("write");
                }
                assert!(pending.get(&hash_of(&r)).is_none());
                match r.kind {
                    JobKind::Plan { mesh, .. } => mesh,
                    JobKind::Noop { .. } => panic!("a no-op job"),
                }
            }
            Intake::Answer(a) => panic!("answered: {a:?}"),
        }
    }

    /// Intake writes nothing: the mesh's write goes with the job (the commit thread makes
    /// it before the flush that answers the submission), and until it is made the blob is
    /// served from memory.
    #[test]
    fn a_new_mesh_is_written_with_its_job_and_served_from_memory_until_then() {
        let dir = tempfile::tempdir().expect("tempdir");
        let store = open(&dir.path().join("a"));
        let pending = Arc::new(PendingMeshes::default());
        let sub = Submission::Plan(protocol::msg::SubmitRequest {
            mesh: MeshSource::Bytes { data: obj(), obj: true },
            params: seed(1, Units::M),
        });
        let Intake::Queue(record, Some(write)) =
            intake(&store, sub.clone(), &Uploads::default(), &|_, _| {}, &pending)
        else {
            panic!("not queued with a write");
        };
        let hash = hash_of(&record);
        assert!(!store.has_mesh(&hash).expect("read"), "intake wrote the mesh");
        let served = pending.get(&hash).expect("served while the write waits");
        let blob: MeshBlob = decode_record(&served).expect("a blob record");
        assert_eq!(blob.hash, hash);
        write.write(&store).expect("write");
        drop(write);
        assert!(pending.get(&hash).is_none());
        assert_eq!(store.get_mesh(&hash).expect("read").as_deref(), Some(&served[..]));
        // Stored now, so a second job of the same mesh has no blob to write.
        let Intake::Queue(_, Some(again)) =
            intake(&store, sub, &Uploads::default(), &|_, _| {}, &pending)
        else {
            panic!("not queued with a write");
        };
        assert!(again.blob.is_none() && pending.get(&hash).is_none());
    }

    fn seed(seed: u64, units: Units) -> PlanParams {
        PlanParams { seed, units, ..PlanParams::default() }
    }

    #[test]
    fn a_file_submitted_again_is_not_loaded_again_while_its_mesh_is_stored() {
        let dir = tempfile::tempdir().expect("tempdir");
        let store = open(&dir.path().join("a"));
        let (uploads, offers) = (Uploads::default(), AtomicUsize::new(0));
        let data = obj();
        // Every load offers the mesh to the workers: the count is the loads.
        let first = submit(&store, &uploads, &offers, &data, seed(1, Units::M));
        assert_eq!(offers.load(Ordering::Relaxed), 1);
        assert!(store.has_mesh(&first.hash).expect("read"));
        let again = submit(&store, &uploads, &offers, &data, seed(2, Units::M));
        assert_eq!(again, first, "the remembered summary is the loaded one");
        assert_eq!(offers.load(Ordering::Relaxed), 1, "the same bytes were loaded again");

        // Other units or other bytes are other uploads.
        let mm = submit(&store, &uploads, &offers, &data, seed(2, Units::Mm));
        assert_eq!(offers.load(Ordering::Relaxed), 2);
        assert_ne!(mm.hash, first.hash);
        let mut edited = data.clone();
        edited.extend_from_slice(b"# a comment\n");
        let same_mesh = submit(&store, &uploads, &offers, &edited, seed(2, Units::M));
        assert_eq!(offers.load(Ordering::Relaxed), 3);
        assert_eq!(same_mesh, first, "a comment does not change the mesh");

        // A store without the mesh (another database): the file is loaded and stored again.
        let other = open(&dir.path().join("b"));
        let reloaded = submit(&other, &uploads, &offers, &data, seed(3, Units::M));
        assert_eq!(offers.load(Ordering::Relaxed), 4);
        assert_eq!(reloaded, first);
        assert!(other.has_mesh(&first.hash).expect("read"), "the mesh was stored again");
    }
}
