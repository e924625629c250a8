//! The coordinator's operations, shared by its two surfaces: the zenoh queryables (`serve`)
//! and the HTTP API (`http`). Each operation is one engine call or one store read (blocking
//! work on `spawn_blocking`), and fails with the protocol's [`Refused`], which both surfaces
//! translate (a zenoh reply, an HTTP status). Nothing here knows about either transport.

use std::sync::Arc;

use planner::mesh::{LoadOptions, MeshHash};
use planner::output::{GraspSet, MeshSummary};
use protocol::msg::{
    GraspSetEntry, GraspsReply, JobEvent, JobList, JobStatus, MeshBlob, Refusal, Refused,
    StatusReply, Submission, SubmitReply, WorkerList,
};
use protocol::{JobId, KeySpace, ParamsHash, decode, decode_record, record_to_wire};
use tokio::sync::broadcast;
use zenoh::Session;

use crate::actor::{EngineHandle, Gone};
use crate::engine::status_of_record;
use crate::intake::{self, Intake};
use crate::pending::PendingMeshes;
use crate::store::{MeshMeta, Store, StoreError};
use crate::uploads::Uploads;

/// Shared state of both surfaces.
pub(crate) struct Ctx {
    pub(crate) session: Session,
    pub(crate) keys: KeySpace,
    pub(crate) engine: EngineHandle,
    pub(crate) store: Store,
    /// Long-poll length of a claim with no work (ms).
    pub(crate) claim_wait_ms: u64,
    pub(crate) origin: std::time::Instant,
    /// Every job event, as published on zenoh (in-process subscribers: HTTP SSE).
    pub(crate) events: broadcast::Sender<(JobId, JobEvent)>,
    /// The in-process workers' mesh cache (none without in-process workers): every mesh
    /// intake loads is offered to it, so they neither fetch nor re-verify it.
    pub(crate) meshes: Option<worker::SharedMeshes>,
    /// Files recently taken in, by content (a resubmitted file is not parsed again).
    pub(crate) uploads: Arc<Uploads>,
    /// Meshes taken in whose write waits for their job's group commit (served from here).
    pub(crate) pending: Arc<PendingMeshes>,
}

impl Ctx {
    /// What intake calls with each mesh it loads: an offer to the in-process workers (if
    /// any), for the blocking closure that loads it.
    fn offer(&self) -> impl Fn(MeshHash, planner::mesh::LoadedMesh) + Send + Sync + 'static {
        let meshes = self.meshes.clone();
        move |hash, loaded| {
            if let Some(m) = &meshes {
                m.offer(hash, loaded);
            }
        }
    }

    pub(crate) fn now(&self) -> u64 {
        self.origin.elapsed().as_millis() as u64
    }
}

pub(crate) fn refused(code: Refusal, message: impl Into<String>) -> Refused {
    Refused { code, message: message.into(), retry_after_ms: None }
}

/// The engine thread has stopped: only while the coordinator shuts down.
fn gone(_: Gone) -> Refused {
    Refused {
        code: Refusal::Internal,
        message: "the coordinator is shutting down".into(),
        retry_after_ms: Some(1000),
    }
}

/// A storage failure as the refusal both surfaces send (`storage_full`, `storage_failed`).
fn storage(e: StoreError) -> Refused {
    e.refused()
}

fn internal(e: impl std::fmt::Display) -> Refused {
    refused(Refusal::Internal, e.to_string())
}

/// Runs blocking store or planner work off the executor.
pub(crate) async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, Refused> + Send + 'static,
) -> Result<T, Refused> {
    tokio::task::spawn_blocking(f).await.map_err(|e| internal(format!("blocking task: {e}")))?
}

/// Validates a submission and queues it (or answers from the cache).
pub(crate) async fn submit(ctx: &Arc<Ctx>, sub: Submission) -> SubmitReply {
    let (store, uploads, offer) = (ctx.store.clone(), ctx.uploads.clone(), ctx.offer());
    let pending = ctx.pending.clone();
    let outcome = tokio::task::spawn_blocking(move || {
        intake::intake(&store, sub, &uploads, &offer, &pending)
    })
    .await;
    queue(ctx, outcome).await
}

/// As [`submit`], from a zenoh payload (decoded on the blocking pool with the rest).
pub(crate) async fn submit_bytes(ctx: &Arc<Ctx>, payload: Vec<u8>) -> SubmitReply {
    let (store, uploads, offer) = (ctx.store.clone(), ctx.uploads.clone(), ctx.offer());
    let pending = ctx.pending.clone();
    let outcome = tokio::task::spawn_blocking(move || {
        intake::intake_bytes(&store, &payload, &uploads, &offer, &pending)
    })
    .await;
    queue(ctx, outcome).await
}

async fn queue(ctx: &Arc<Ctx>, outcome: Result<Intake, tokio::task::JoinError>) -> SubmitReply {
    match outcome {
        Ok(Intake::Answer(a)) => a,
        Ok(Intake::Queue(record, mesh)) => {
            tracing::info!(job = %record.id, "job accepted");
            let reply = ctx.engine.submit(*record, mesh).await;
            reply.unwrap_or_else(|g| SubmitReply::Refused(gone(g)))
        }
        Err(e) => SubmitReply::Refused(internal(format!("intake failed: {e}"))),
    }
}

/// A status reply, or for a job no longer in the engine (finished past its retention) its
/// stored record.
async fn status_or_stored(
    ctx: &Ctx,
    job: JobId,
    r: Result<StatusReply, Gone>,
) -> Result<JobStatus, Refused> {
    match r.map_err(gone)? {
        StatusReply::Status(s) => Ok(s),
        StatusReply::Refused(r) if r.code == Refusal::UnknownJob => {
            let store = ctx.store.clone();
            blocking(move || match store.get_job(&job) {
                Ok(Some(rec)) => Ok(status_of_record(&rec)),
                Ok(None) => Err(r),
                // Replay left it out (and said so in the log); the bytes stay for inspection.
                Err(StoreError::Decode { source, .. }) => Err(internal(format!(
                    "the stored record of job {job} cannot be read ({source}): the job does \
                     not run; its record is kept as it is"
                ))),
                Err(e) => Err(storage(e)),
            })
            .await
        }
        StatusReply::Refused(r) => Err(r),
    }
}

/// A job's status.
pub(crate) async fn status(ctx: &Ctx, job: JobId) -> Result<JobStatus, Refused> {
    let r = ctx.engine.status(job.clone()).await;
    status_or_stored(ctx, job, r).await
}

/// Cancels a job; its status afterwards (a job no longer in the engine has finished).
pub(crate) async fn cancel(ctx: &Ctx, job: JobId) -> Result<JobStatus, Refused> {
    let r = ctx.engine.cancel(job.clone()).await;
    status_or_stored(ctx, job, r).await
}

/// Recent jobs.
pub(crate) async fn list(ctx: &Ctx) -> Result<JobList, Refused> {
    ctx.engine.list().await.map_err(gone)?
}

/// Known workers.
pub(crate) async fn workers(ctx: &Ctx) -> Result<WorkerList, Refused> {
    ctx.engine.workers().await.map_err(gone)?
}

/// The `MeshBlob` of a stored mesh as a wire message (what workers fetch).
pub(crate) async fn mesh_blob(ctx: &Ctx, hash: MeshHash) -> Result<Vec<u8>, Refused> {
    // A mesh whose write is waiting is served from memory (then the store has it: the
    // commit thread drops the pending blob only after writing it).
    if let Some(b) = ctx.pending.get(&hash) {
        tracing::debug!(mesh = %hash, "mesh served from memory: its write is waiting");
        return record_to_wire(&b).map_err(internal);
    }
    let store = ctx.store.clone();
    blocking(move || match store.get_mesh(&hash) {
        Ok(Some(b)) => record_to_wire(&b).map_err(internal),
        Ok(None) => Err(refused(Refusal::UnknownMesh, format!("no mesh {hash} is stored"))),
        Err(e) => Err(storage(e)),
    })
    .await
}

/// A stored mesh as OBJ text.
pub(crate) async fn mesh_obj(ctx: &Ctx, hash: MeshHash) -> Result<String, Refused> {
    let bytes = mesh_blob(ctx, hash).await?;
    blocking(move || {
        let blob: MeshBlob = decode(&bytes).map_err(internal)?;
        let mesh = planner::mesh::Mesh {
            vertices: blob
                .vertices
                .iter()
                .map(|v| planner::math::Point3::new(v[0], v[1], v[2]))
                .collect(),
            faces: blob.faces,
        };
        Ok(mesh.to_obj())
    })
    .await
}

/// Parses, validates and stores an uploaded mesh file (durable before it returns).
pub(crate) async fn upload_mesh(
    ctx: &Ctx,
    bytes: Vec<u8>,
    opts: LoadOptions,
    name: Option<String>,
) -> Result<MeshSummary, Refused> {
    let (store, offer) = (ctx.store.clone(), ctx.offer());
    blocking(move || {
        let (loaded, hash) = intake::load_with(&bytes, &opts)?;
        let summary = intake::store_mesh(&store, loaded, hash, &offer).map_err(storage)?;
        if let Some(name) = &name {
            store.put_mesh_name(&hash, name).map_err(storage)?;
        }
        store.flush().map_err(storage)?;
        Ok(summary)
    })
    .await
}

/// Every stored mesh with its listing facts and the file name it was last uploaded under.
pub(crate) async fn list_meshes(
    ctx: &Ctx,
) -> Result<Vec<(MeshHash, MeshMeta, Option<String>)>, Refused> {
    let store = ctx.store.clone();
    blocking(move || {
        let mut out = Vec::new();
        for (hash, meta) in store.list_meshes().map_err(storage)? {
            let meta = match meta {
                Some(m) => m,
                // Stored before listing facts existed: decode the blob once.
                None => {
                    let Some(bytes) = store.get_mesh(&hash).map_err(storage)? else { continue };
                    let Ok(blob) = decode_record::<MeshBlob>(&bytes) else { continue };
                    let mut lo = [f64::INFINITY; 3];
                    let mut hi = [f64::NEG_INFINITY; 3];
                    for v in &blob.vertices {
                        for k in 0..3 {
                            lo[k] = lo[k].min(v[k]);
                            hi[k] = hi[k].max(v[k]);
                        }
                    }
                    MeshMeta {
                        vertices: blob.vertices.len(),
                        faces: blob.faces.len(),
                        closed: blob.report.closed,
                        bounds: if blob.vertices.is_empty() { [[0.0; 3]; 2] } else { [lo, hi] },
                        created_ms: 0,
                    }
                }
            };
            let name = store.mesh_name(&hash).map_err(storage)?;
            out.push((hash, meta, name));
        }
        Ok(out)
    })
    .await
}

/// The stored grasp set of (mesh, params), if any, as a `GraspsReply::Set` wire message.
pub(crate) async fn grasp_set_bytes(
    ctx: &Ctx,
    mesh: MeshHash,
    params: ParamsHash,
) -> Result<Option<Vec<u8>>, Refused> {
    let store = ctx.store.clone();
    blocking(move || match store.get_grasp_set(&mesh, &params).map_err(storage)? {
        Some(b) => record_to_wire(&b).map(Some).map_err(internal),
        None => Ok(None),
    })
    .await
}

/// The grasp set of (mesh, params), decoded.
pub(crate) async fn grasp_set(
    ctx: &Ctx,
    mesh: MeshHash,
    params: ParamsHash,
) -> Result<Box<GraspSet>, Refused> {
    let Some(bytes) = grasp_set_bytes(ctx, mesh, params.clone()).await? else {
        return Err(no_grasp_set(ctx, mesh, &params).await);
    };
    blocking(move || match decode::<GraspsReply>(&bytes).map_err(internal)? {
        GraspsReply::Set(s) => Ok(s),
        _ => Err(internal("a stored grasp set does not decode as one")),
    })
    .await
}

/// Why (mesh, params) has no grasp set: `unknown_grasp_set` for a stored mesh, else
/// `unknown_mesh`.
pub(crate) async fn no_grasp_set(ctx: &Ctx, mesh: MeshHash, params: &ParamsHash) -> Refused {
    match has_mesh(ctx, mesh).await {
        Ok(true) => refused(
            Refusal::UnknownGraspSet,
            format!("no grasp set for mesh {mesh} with params {params}"),
        ),
        Ok(false) => refused(
            Refusal::UnknownMesh,
            format!("no grasp set for mesh {mesh} with params {params}: no such mesh is stored"),
        ),
        Err(r) => r,
    }
}

/// The grasp sets cached for a mesh.
pub(crate) async fn grasp_sets(ctx: &Ctx, mesh: MeshHash) -> Result<Vec<GraspSetEntry>, Refused> {
    let store = ctx.store.clone();
    blocking(move || store.list_grasp_sets(&mesh).map_err(storage)).await
}

/// Whether a mesh is stored (a cheap key lookup).
pub(crate) async fn has_mesh(ctx: &Ctx, mesh: MeshHash) -> Result<bool, Refused> {
    let store = ctx.store.clone();
    blocking(move || store.has_mesh(&mesh).map_err(storage)).await
}
