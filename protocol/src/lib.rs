//! Wire contract of the dnaas cluster: typed key expressions, validated ids, message types
//! and their versioned codec. Nobody outside this crate formats a key string.
//!
//! Layout:
//! - [`ids`]: `JobId`, `WorkerId`, `TaskId`, `TaskStage`, `ParamsHash`; ids reject the
//!   characters that would break a key expression (`/ * $ # ? @`).
//! - [`keys`]: the [`keys::KeySpace`] (prefix, default `dnaas`) that formats and parses
//!   every key.
//! - [`msg`]: requests, replies, task specs and results, job events.
//! - [`payload`]: the grasps, poses and qualities inside task specs and results, as this
//!   crate's own types (converted to and from the planner's at the two ends).
//! - [`codec`]: bincode 2 behind a one-byte format version; [`bytes`] writes a byte vector
//!   as one string.
//! - [`session`]: zenoh session configuration shared by every binary (mode, endpoints,
//!   TLS; a `--zenoh-config` file's endpoints win over the defaults).
//! - `cli` (feature `cli`, on by default): the shared clap flags and range-checked parsers.
//! - [`rpc`]: request/reply over `get` with the settings every caller needs.
//!
//! `keys`, `session` and `rpc` need zenoh and are behind the default-on `zenoh` feature;
//! without it the crate is the wire types and codec alone (what the fuzz targets use).
#![warn(missing_docs)]

pub mod bytes;
#[cfg(feature = "cli")]
pub mod cli;
pub mod codec;
pub mod ids;
#[cfg(feature = "zenoh")]
pub mod keys;
pub mod msg;
pub mod payload;
#[cfg(feature = "zenoh")]
pub mod rpc;
#[cfg(feature = "zenoh")]
pub mod session;

pub use codec::{
    CodecError, FORMAT_VERSION, RECORD_VERSION, decode, decode_record, encode, encode_record,
    record_to_wire,
};
pub use ids::{IdError, JobId, ParamsHash, TaskId, TaskStage, WorkerId};
#[cfg(feature = "zenoh")]
pub use keys::KeySpace;
