//! The `../shared` gate (`support/shared.rs`) as CI sees it: this test binary runs its own
//! reader test again with `../shared` pointed at a missing directory, and that run must
//! fail when `DNAAS_REQUIRE_SHARED=1` (what `.ci/run` sets) and skip (pass, printing SKIP)
//! when it is `0`.

#[path = "support/shared.rs"]
mod shared;

use std::process::Command;

/// The subject: a test that reads a shared mesh the way every such test does.
#[test]
fn reads_a_shared_mesh() {
    let Some(bytes) = shared::read_shared_mesh("meshpy_tetrahedron.obj") else { return };
    assert!(!bytes.is_empty());
}

fn run_subject(require: &str) -> std::process::Output {
    let missing = tempfile_path();
    Command::new(std::env::current_exe().unwrap())
        .args(["reads_a_shared_mesh", "--exact", "--nocapture", "--test-threads", "1"])
        .env("DNAAS_SHARED_DIR", &missing)
        .env("DNAAS_REQUIRE_SHARED", require)
        .output()
        .unwrap()
}

fn tempfile_path() -> std::path::PathBuf {
    std::env::temp_dir().join(format!("dnaas-no-shared-{}", std::process::id()))
}

#[test]
fn an_absent_shared_fails_when_required_and_skips_otherwise() {
    assert!(!tempfile_path().exists());
    let required = run_subject("1");
    let out = String::from_utf8_lossy(&required.stdout).into_owned()
        + &String::from_utf8_lossy(&required.stderr);
    assert!(!required.status.success(), "a required, absent ../shared passed:\n{out}");
    assert!(out.contains("DNAAS_REQUIRE_SHARED"), "{out}");

    let optional = run_subject("0");
    let out = String::from_utf8_lossy(&optional.stdout).into_owned();
    assert!(optional.status.success(), "{out}");
    assert!(out.contains("SKIP"), "{out}");
}
