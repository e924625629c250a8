//! The dnaas coordinator: job intake, the lease-based task queue, merging, the sled cache,
//! and (optionally) in-process workers.
//!
//! Layout:
//! - [`engine`]: the pure scheduling state machine (events in, commands out).
//! - `actor`: the engine's thread: batches events, writes them to the store, answers leases.
//! - `commit`: the group-commit thread: one flush for the waiting batches, then their replies.
//! - `intake`: decode and validate submissions, answer cache hits.
//! - `pending`: meshes taken in whose write waits for their job's group commit.
//! - `uploads`: files recently taken in, by content, so a resubmitted one is not parsed again.
//! - `ops`: the operations both surfaces share (engine calls, store reads, intake).
//! - `serve`: the zenoh surface: queryables, liveliness subscriber and event publisher.
//! - [`http`]: the HTTP surface (axum): the API of DESIGN.md §6 and the embedded viewer.
//! - [`store`]: sled behind a small API, with quarantine of an unreadable database.
//! - [`run`](fn@run): wires them together on an injected session and shutdown future.

mod actor;
mod commit;
pub mod engine;
pub mod http;
mod intake;
mod ops;
mod pending;
pub mod run;
mod serve;
pub mod store;
mod uploads;

pub use run::{Coordinator, CoordinatorConfig, RunError, run};
