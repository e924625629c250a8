//! Job intake, task queue, merge, cache and HTTP API of the dnaas cluster.
//!
//! Thin until the cluster issue lands; see ARCHITECTURE.md.
