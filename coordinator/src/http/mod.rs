//! The HTTP API of DESIGN.md §6 (axum) and the embedded web viewer.
//!
//! Layout:
//! - `config`: [`HttpConfig`], the listener address and the transport limits.
//! - `state`: the handlers' shared state (the coordinator's `ops` context).
//! - `error`: `ApiError`, the one error type; every failure is `{"error": {code, message}}`.
//! - `body`: reading request bodies under a size limit and a deadline.
//! - `params`: the JSON params object and its mapping onto `PlanParams`.
//! - `routes`: the route table (the router and the OpenAPI test both walk it).
//! - `meshes`, `jobs`, `events`, `cluster`: the handlers.
//! - `metrics`: `GET /metrics` (Prometheus text) and the middleware that counts requests.
//! - `openapi`: the hand-written OpenAPI 3.1 document.
//! - `assets`: the viewer files embedded by `build.rs`.
//! - `server`: the accept loop (connection cap, header timeout, graceful drain).

mod assets;
mod body;
mod cluster;
mod config;
mod error;
mod events;
mod jobs;
mod meshes;
mod metrics;
mod openapi;
mod params;
mod routes;
mod server;
mod state;

pub use assets::viewer_embedded;
pub use config::{DEFAULT_ADDR, HttpConfig};
pub use routes::{router, routes};
pub use server::serve;
pub use state::AppState;

pub(crate) use error::ApiError;
