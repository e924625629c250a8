//! The `dnaas-worker` binary's command line (and cargo builds the binary for the
//! multi-process tests in `tests/`).

use std::process::Command;

#[test]
fn help_names_the_flags_and_a_bad_id_is_refused() {
    let o = Command::new(env!("CARGO_BIN_EXE_dnaas-worker")).arg("--help").output().unwrap();
    assert!(o.status.success());
    let help = String::from_utf8_lossy(&o.stdout);
    for flag in ["--connect", "--threads", "--slots", "--zenoh-config"] {
        assert!(help.contains(flag), "--help lacks {flag}");
    }
    let o =
        Command::new(env!("CARGO_BIN_EXE_dnaas-worker")).args(["--id", "a/b"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("'/'"));
}
