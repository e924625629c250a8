//! The planning pipeline as chunkable stages (DESIGN.md §2).
//!
//! - [`prepare`](fn@prepare): one task per request: mass properties, hull, stable poses.
//! - sampling: [`crate::sample::sample_chunk`] over ranges of surface points, merged in
//!   point order by [`merge_sampling`] (or chunk by chunk, [`merge_sampling_chunk`]); a
//!   round's later points are not sampled once the pool is full.
//! - [`collide_chunk`]: gripper collision and crane grasps for a list of grasps.
//! - [`crate::robust::robust_chunk`]: Monte-Carlo quality for a list of grasps.
//! - [`assemble`](fn@assemble): rank, attach crane lists, build the [`crate::output::GraspSet`].
//!
//! [`local::plan`] runs all of them in process on the caller's rayon pool; the cluster runs
//! the same functions on workers and merges in the same order, so both give the same bytes.

mod assemble;
mod collide_stage;
mod error;
pub mod local;
mod prepare;
mod sampling;

pub use assemble::{ALGORITHM_VERSION, assemble, params_hash};
pub use collide_stage::{CollideResult, collide_chunk, select_free};
pub use error::PlanError;
pub use prepare::{PoseInfo, PrepareOutput, PreparedMesh, prepare};
pub use sampling::{SamplingState, merge_sampling, merge_sampling_chunk};
