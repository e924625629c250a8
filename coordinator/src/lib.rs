//! The dnaas coordinator: job intake, the lease-based task queue, merging, the sled cache,
//! and (optionally) in-process workers.
//!
//! Layout:
//! - [`engine`]: the pure scheduling state machine (events in, commands out).
//! - `actor`: the engine's thread: batches events, group-commits to the store, then replies.
//! - `intake`: decode and validate submissions, answer cache hits.
//! - `serve`: the zenoh queryables, liveliness subscriber and event publisher.
//! - [`store`]: sled behind a small API, with quarantine of an unreadable database.
//! - [`run`]: wires them together on an injected session and shutdown future.

mod actor;
pub mod engine;
mod intake;
pub mod run;
mod serve;
pub mod store;

pub use run::{CoordinatorConfig, run};
