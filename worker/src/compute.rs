//! What a worker computes for each task: a pure function of the task spec and the prepared
//! mesh, run on the worker's rayon pool. Also used by the coordinator's engine tests.

use planner::grasp::Grasp;
use planner::gripper::GripperModel;
use planner::math::Point3;
use planner::pipeline::{PoseInfo, PreparedMesh, collide_chunk, prepare};
use planner::robust::{RobustContext, RobustInput, robust_chunk};
use planner::sample::sample_chunk;
use protocol::msg::{TaskOutput, TaskSpec};

/// A task that could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct TaskFailure {
    /// Retrying elsewhere may help (false for bad input: the job fails at once).
    pub retryable: bool,
    /// Why.
    pub message: String,
}

impl TaskFailure {
    /// The compute pool stopped before the work ran (retryable elsewhere).
    pub(crate) fn pool_stopped() -> TaskFailure {
        TaskFailure { retryable: true, message: "compute pool stopped".into() }
    }
}

/// Runs `job` on `pool`, never on a tokio thread, and waits for it without blocking the
/// executor; `None` when the pool stopped before the job ran.
pub(crate) async fn on_pool<T: Send + 'static>(
    pool: &rayon::ThreadPool,
    job: impl FnOnce() -> T + Send + 'static,
) -> Option<T> {
    let (tx, rx) = tokio::sync::oneshot::channel();
    pool.spawn(move || {
        let _ = tx.send(job());
    });
    rx.await.ok()
}

/// The mesh a spec works on, if any.
pub fn spec_mesh(spec: &TaskSpec) -> Option<planner::mesh::MeshHash> {
    match spec {
        TaskSpec::Prepare { mesh, .. }
        | TaskSpec::Sample { mesh, .. }
        | TaskSpec::Collide { mesh, .. }
        | TaskSpec::Robust { mesh, .. } => Some(*mesh),
        TaskSpec::Noop => None,
    }
}

/// Computes `spec` on `mesh` (required for every spec but `Noop`). Runs on the current
/// rayon pool; a panic inside the planner is caught and reported as a non-retryable failure.
pub fn compute(spec: &TaskSpec, mesh: Option<&PreparedMesh>) -> Result<TaskOutput, TaskFailure> {
    let need =
        || TaskFailure { retryable: true, message: "the task's mesh is not available".into() };
    let run = || -> Result<TaskOutput, TaskFailure> {
        match spec {
            TaskSpec::Noop => Ok(TaskOutput::Noop),
            TaskSpec::Prepare { params, .. } => {
                let m = mesh.ok_or_else(need)?;
                prepare(m, params)
                    .map(|p| TaskOutput::Prepare((&p).into()))
                    .map_err(|e| TaskFailure { retryable: false, message: e.to_string() })
            }
            TaskSpec::Sample { params, round, start, end, .. } => {
                let m = mesh.ok_or_else(need)?;
                let settings = params.settings();
                let cands =
                    sample_chunk(&m.object, &m.surface, params, &settings, *round, *start..*end);
                Ok(TaskOutput::Sample(cands.iter().map(Into::into).collect()))
            }
            TaskSpec::Collide { params, poses, items, .. } => {
                let m = mesh.ok_or_else(need)?;
                let settings = params.settings();
                let gripper = GripperModel::new(&params.gripper);
                let poses: Vec<PoseInfo> = poses.iter().map(Into::into).collect();
                let items: Vec<(u32, Grasp)> = items.iter().map(|(i, g)| (*i, g.into())).collect();
                let out = collide_chunk(&m.object, &gripper, &poses, &settings, &items);
                Ok(TaskOutput::Collide(out.iter().map(Into::into).collect()))
            }
            TaskSpec::Robust { params, com, inputs, .. } => {
                let m = mesh.ok_or_else(need)?;
                let settings = params.settings();
                let gripper = GripperModel::new(&params.gripper);
                let ctx = RobustContext {
                    object: &m.object,
                    gripper: &gripper,
                    com: Point3::new(com[0], com[1], com[2]),
                    params,
                    settings: &settings,
                };
                let inputs: Vec<RobustInput> = inputs.iter().map(Into::into).collect();
                let out = robust_chunk(&ctx, &inputs);
                Ok(TaskOutput::Robust(out.iter().map(Into::into).collect()))
            }
        }
    };
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(run)) {
        Ok(r) => r,
        Err(_) => Err(TaskFailure {
            retryable: false,
            message: "the planner panicked on this task (a bug: please report the mesh)".into(),
        }),
    }
}
