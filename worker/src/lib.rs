//! Stateless compute node of the dnaas cluster.
//!
//! A worker pulls leases from the coordinator (`queue/claim`, long-poll), fetches each
//! task's mesh once by content hash and keeps an LRU of prepared meshes (BVH built), computes
//! on its own rayon pool (never in a zenoh callback or on a tokio thread), renews its leases,
//! and delivers its results, many per `queue/complete` request, until each is acknowledged. It holds no
//! state that matters: killing it at any instant loses no work.
//!
//! Layout:
//! - [`compute`]: the pure function from task spec to task output.
//! - `mesh_cache`: fetch-once LRU of prepared meshes, shareable in one process
//!   ([`SharedMeshes`]).
//! - `outbox`: results waiting for their acknowledgement, delivered in batches.
//! - `round_draws`: a sampling round's even samples, drawn once for the chunks that start
//!   together.
//! - [`run`](fn@run): the claim / compute / renew / complete loops.

pub mod compute;
mod mesh_cache;
mod outbox;
mod round_draws;
pub mod run;

pub use mesh_cache::SharedMeshes;
pub use run::{Faults, Timeouts, WorkerConfig, run};
