//! The one gate of every test that reads `../shared` (the reference meshes beside the
//! worktree, never committed). Where it is absent a test may skip, printing `SKIP`, but
//! not under CI: `.ci/run` sets `DNAAS_REQUIRE_SHARED=1` and then an absent `../shared` is
//! a failure, not a vacuous pass. Included with `#[path]` by the planner's test files and
//! its unit tests, so there is one copy.
//!
//! - `DNAAS_REQUIRE_SHARED=1` (or unset with `CI=true`): absent is a failure.
//! - `DNAAS_REQUIRE_SHARED=0` or unset: absent prints `SKIP` and the caller returns.
//! - `DNAAS_SHARED_DIR`: where `shared` is (default: `../shared` beside the worktree).
#![allow(dead_code)]

use std::path::PathBuf;

/// Whether an absent `../shared` fails the test.
pub(crate) fn shared_required() -> bool {
    match std::env::var("DNAAS_REQUIRE_SHARED").as_deref() {
        Ok("1") | Ok("true") => true,
        Ok(_) => false,
        Err(_) => std::env::var("CI").is_ok_and(|v| v == "true" || v == "1"),
    }
}

/// The `shared` directory (present or not).
pub(crate) fn shared_dir() -> PathBuf {
    match std::env::var_os("DNAAS_SHARED_DIR") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared")),
    }
}

/// `shared/meshes`, or `None` (after printing `SKIP: ...` for `test`) when it is absent
/// and not required. Panics when it is absent and required.
pub(crate) fn shared_meshes(test: &str) -> Option<PathBuf> {
    let dir = shared_dir().join("meshes");
    if dir.is_dir() {
        return Some(dir);
    }
    assert!(
        !shared_required(),
        "{test}: {} is absent and DNAAS_REQUIRE_SHARED (or CI) requires it",
        dir.display()
    );
    println!("SKIP: {test}: {} absent", dir.display());
    None
}

/// The bytes of `shared/meshes/<name>`: `None` when the directory is absent and not
/// required (see [`shared_meshes`]). A file missing from a present directory panics.
pub(crate) fn read_shared_mesh(name: &str) -> Option<Vec<u8>> {
    let path = shared_meshes(name)?.join(name);
    Some(std::fs::read(&path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display())))
}
