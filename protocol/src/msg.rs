//! Message types: every request and reply on the cluster's keys, the task specs handed out
//! in leases and the results workers return.

use planner::mesh::{MeshHash, MeshReport};
use planner::output::GraspSet;
use planner::params::PlanParams;

use crate::payload::{Candidate, Collision, Grasp, Pose, Prepared, Quality, RobustInput};
use serde::{Deserialize, Serialize};

use crate::ids::{JobId, ParamsHash, TaskId, WorkerId};

/// Where the mesh of a submission comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum MeshSource {
    /// The file's bytes (OBJ or STL, detected unless `obj` is set).
    Bytes {
        /// File contents.
        #[serde(with = "crate::bytes")]
        data: Vec<u8>,
        /// The file is OBJ (skips detection).
        obj: bool,
    },
    /// A mesh the coordinator already stores.
    Hash(MeshHash),
}

/// `jobs/submit` request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubmitRequest {
    /// The mesh.
    pub mesh: MeshSource,
    /// Effective parameters.
    pub params: PlanParams,
}

/// What `jobs/submit` accepts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Submission {
    /// A planning request.
    Plan(SubmitRequest),
    /// A benchmark job of `tasks` no-op tasks (measures the queue, not the planner).
    Noop {
        /// Task count.
        tasks: u32,
    },
}

/// Why a request was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Refusal {
    /// The mesh failed validation.
    InvalidMesh,
    /// A parameter is out of range.
    InvalidParams,
    /// No mesh with that hash is stored.
    UnknownMesh,
    /// No such job.
    UnknownJob,
    /// The queue is full: retry later.
    QueueFull,
    /// The message could not be decoded.
    BadRequest,
    /// The coordinator failed internally.
    Internal,
    /// The disk holding the coordinator's database is full: nothing was recorded; retry
    /// once space is freed (the coordinator recovers by itself).
    StorageFull,
    /// The coordinator's database failed (an I/O error other than a full disk): nothing was
    /// recorded; the coordinator reopens it and replays, so retrying later may succeed.
    StorageFailed,
    /// The mesh is stored but no grasp set is cached for these params.
    UnknownGraspSet,
}

impl Refusal {
    /// Stable snake-case code (the HTTP API's `error.code`).
    pub fn code(self) -> &'static str {
        match self {
            Refusal::InvalidMesh => "invalid_mesh",
            Refusal::InvalidParams => "invalid_params",
            Refusal::UnknownMesh => "unknown_mesh",
            Refusal::UnknownJob => "unknown_job",
            Refusal::QueueFull => "queue_full",
            Refusal::BadRequest => "bad_request",
            Refusal::Internal => "internal",
            Refusal::StorageFull => "storage_full",
            Refusal::StorageFailed => "storage_failed",
            Refusal::UnknownGraspSet => "unknown_grasp_set",
        }
    }
}

/// A refusal with its reason.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Refused {
    /// Class of the refusal.
    pub code: Refusal,
    /// What is wrong, for a person.
    pub message: String,
    /// When set, retrying after this many milliseconds may succeed.
    pub retry_after_ms: Option<u64>,
}

/// `jobs/submit` reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum SubmitReply {
    /// Queued as a new job.
    Accepted {
        /// The job.
        job: JobId,
        /// Canonical mesh hash.
        mesh_hash: MeshHash,
        /// Params hash.
        params_hash: ParamsHash,
        /// Loader warnings about the mesh.
        warnings: Vec<String>,
    },
    /// Already computed: the cached grasp set.
    Cached {
        /// The job that computed it.
        job: JobId,
        /// The grasp set.
        set: Box<GraspSet>,
    },
    /// Refused.
    Refused(Refused),
}

/// Lifecycle state of a job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum JobState {
    /// Accepted, no task leased yet.
    Queued,
    /// Tasks are being computed.
    Running,
    /// The grasp set is persisted.
    Done,
    /// Failed; see the error.
    Failed,
    /// Cancelled by a user.
    Cancelled,
}

impl JobState {
    /// Lowercase name (the HTTP API's `state`).
    pub fn name(self) -> &'static str {
        match self {
            JobState::Queued => "queued",
            JobState::Running => "running",
            JobState::Done => "done",
            JobState::Failed => "failed",
            JobState::Cancelled => "cancelled",
        }
    }

    /// No further change will happen.
    pub fn is_terminal(self) -> bool {
        matches!(self, JobState::Done | JobState::Failed | JobState::Cancelled)
    }
}

/// Progress of one stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageProgress {
    /// `prepare`, `sample`, `collide` or `robust`.
    pub stage: String,
    /// Tasks finished.
    pub done: u32,
    /// Tasks known so far (grows while sampling rounds are added).
    pub total: u32,
}

/// `jobs/<job>/status` reply body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobStatus {
    /// The job.
    pub job: JobId,
    /// State.
    pub state: JobState,
    /// Per-stage progress, in pipeline order.
    pub progress: Vec<StageProgress>,
    /// Failure reason.
    pub error: Option<String>,
    /// Mesh hash.
    pub mesh_hash: MeshHash,
    /// Params hash.
    pub params_hash: ParamsHash,
    /// Milliseconds since the Unix epoch at submission.
    pub created_ms: u64,
}

/// `jobs/<job>/status` or `cancel` reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum StatusReply {
    /// The job's status.
    Status(JobStatus),
    /// Refused (unknown job...).
    Refused(Refused),
}

/// `jobs/list` reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobList {
    /// Recent jobs, newest first.
    pub jobs: Vec<JobStatus>,
}

/// Publications on `jobs/<job>/events`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum JobEvent {
    /// A task finished.
    Progress(Vec<StageProgress>),
    /// The grasp set is persisted.
    Done {
        /// Mesh hash.
        mesh_hash: MeshHash,
        /// Params hash.
        params_hash: ParamsHash,
    },
    /// The job failed.
    Failed {
        /// Why.
        reason: String,
    },
    /// The job was cancelled.
    Cancelled,
}

/// `queue/claim` request: a worker with free slots asks for leases.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClaimRequest {
    /// The worker.
    pub worker: WorkerId,
    /// Leases it can take now (its free slots, plus any it leases ahead of them); the
    /// coordinator grants at most [`MAX_LEASES_PER_CLAIM`].
    pub slots: u32,
    /// Total slots of the worker (for `dnaas workers`).
    pub capacity: u32,
}

/// Most leases one claim is granted.
pub const MAX_LEASES_PER_CLAIM: u32 = 1024;

/// The work of one task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum TaskSpec {
    /// Mass properties and stable poses.
    Prepare {
        /// Mesh.
        mesh: MeshHash,
        /// Parameters.
        params: PlanParams,
    },
    /// Sampling of surface points `[start, end)` of a round.
    Sample {
        /// Mesh.
        mesh: MeshHash,
        /// Parameters.
        params: PlanParams,
        /// Round.
        round: u32,
        /// First point.
        start: u64,
        /// One past the last point.
        end: u64,
    },
    /// Collision checks of pool grasps.
    Collide {
        /// Mesh.
        mesh: MeshHash,
        /// Parameters.
        params: PlanParams,
        /// Stable poses (for crane grasps).
        poses: Vec<Pose>,
        /// `(pool index, grasp)`.
        items: Vec<(u32, Grasp)>,
    },
    /// Robust quality of free grasps.
    Robust {
        /// Mesh.
        mesh: MeshHash,
        /// Parameters.
        params: PlanParams,
        /// Effective centre of mass.
        com: [f64; 3],
        /// The grasps.
        inputs: Vec<RobustInput>,
    },
    /// Benchmark: no work besides the round trip.
    Noop,
}

/// A lease on a task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Lease {
    /// The task.
    pub task: TaskId,
    /// Attempt number (fencing token): results of other attempts are dropped.
    pub attempt: u32,
    /// Lease length; renew before it runs out.
    pub lease_ms: u64,
    /// The work.
    pub spec: TaskSpec,
}

/// `queue/claim` reply (possibly no leases, after the long-poll timeout).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClaimReply {
    /// Granted leases.
    pub leases: Vec<Lease>,
}

/// `queue/renew` request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RenewRequest {
    /// The worker.
    pub worker: WorkerId,
    /// `(task, attempt)` of every lease it holds.
    pub leases: Vec<(TaskId, u32)>,
}

/// `queue/renew` reply: parallel to the request; `false` = lease lost, stop the task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RenewReply {
    /// Whether each lease is still held.
    pub valid: Vec<bool>,
}

/// The result of a task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum TaskOutput {
    /// Prepare result.
    Prepare(Prepared),
    /// Sampled candidates, in point order.
    Sample(Vec<Candidate>),
    /// Collision results, parallel to the items.
    Collide(Vec<Collision>),
    /// Robust qualities, parallel to the inputs.
    Robust(Vec<Quality>),
    /// No-op.
    Noop,
}

/// How a task ended on the worker.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum TaskOutcome {
    /// Computed.
    Done(TaskOutput),
    /// Could not be computed.
    Failed {
        /// `false` when retrying cannot help (bad input): the job fails at once.
        retryable: bool,
        /// Why.
        message: String,
    },
    /// Handed back unfinished (worker shutting down).
    Released,
}

/// One task's result, as delivered in a [`CompleteRequest`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskResult {
    /// The task.
    pub task: TaskId,
    /// Attempt of the lease this result belongs to.
    pub attempt: u32,
    /// Outcome.
    pub outcome: TaskOutcome,
}

/// The stored results of several tasks of one job: one record in the coordinator's
/// database per job and group commit, where one record per task made the store's inserts
/// the largest part of the coordinator's work per short task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResultBatch {
    /// The results, in the order they were accepted.
    pub results: Vec<StoredResult>,
}

/// One task's result in a [`ResultBatch`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoredResult {
    /// The task.
    pub task: TaskId,
    /// Its [`TaskOutput`] as a record of its own (`encode_record`), so that one that does
    /// not decode names its task.
    #[serde(with = "crate::bytes")]
    pub output: Vec<u8>,
}

/// `queue/complete` request: every result a worker has ready, in one message (one group
/// commit acknowledges them all).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompleteRequest {
    /// The worker.
    pub worker: WorkerId,
    /// The results, at most [`MAX_RESULTS_PER_REQUEST`].
    pub results: Vec<TaskResult>,
}

/// Most results one `queue/complete` request may carry; a longer request is refused whole.
pub const MAX_RESULTS_PER_REQUEST: usize = 1024;

/// What the coordinator did with one result.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ResultAck {
    /// Recorded.
    Accepted,
    /// From a stale attempt (the task was re-leased): acknowledged and dropped.
    Stale,
    /// The task already has a result: acknowledged and dropped.
    Duplicate,
    /// No such task (job gone or cancelled): acknowledged and dropped.
    Unknown,
}

/// `queue/complete` reply, sent only after every result it acknowledges is persisted.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CompleteReply {
    /// One per result, in request order.
    pub acks: Vec<ResultAck>,
}

/// `meshes/<hash>` reply: the canonical mesh.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshBlob {
    /// Its hash.
    pub hash: MeshHash,
    /// Vertices.
    pub vertices: Vec<[f64; 3]>,
    /// Faces.
    pub faces: Vec<[u32; 3]>,
    /// Loader report.
    pub report: MeshReport,
}

/// One entry of a mesh's cached grasp sets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspSetEntry {
    /// Params hash.
    pub params_hash: ParamsHash,
    /// Job that computed it.
    pub job: JobId,
    /// Milliseconds since the Unix epoch at completion.
    pub created_ms: u64,
}

/// `grasps/<mesh>/<params>` or `grasps/<mesh>/*` reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum GraspsReply {
    /// One grasp set.
    Set(Box<GraspSet>),
    /// The sets cached for a mesh.
    List(Vec<GraspSetEntry>),
    /// Not found or refused.
    Refused(Refused),
}

/// One worker, as the coordinator sees it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorkerInfo {
    /// Id.
    pub worker: WorkerId,
    /// Its liveliness token is present.
    pub alive: bool,
    /// Its compute slots (the worker's `--slots`), as it reported them when it claimed.
    pub slots: u32,
    /// Leases it holds now (more than `slots` while it leases ahead of very short tasks).
    pub busy: u32,
    /// Tasks it completed.
    pub completed: u64,
}

/// `cluster/workers` reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorkerList {
    /// Known workers.
    pub workers: Vec<WorkerInfo>,
}
