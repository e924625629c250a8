//! Stateless compute node of the dnaas cluster.
//!
//! Thin until the cluster issue lands; see ARCHITECTURE.md.
