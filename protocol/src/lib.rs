//! Wire contract of the dnaas cluster: key expressions, ids, messages and their codec.
//!
//! Thin until the cluster issue lands; see ARCHITECTURE.md.
