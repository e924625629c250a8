//! The `dnaas-coordinator` binary's command line (and cargo builds the binary for the
//! multi-process tests in `tests/`).

use std::process::Command;

#[test]
fn help_names_the_flags_and_bad_flags_exit_2() {
    let o = Command::new(env!("CARGO_BIN_EXE_dnaas-coordinator")).arg("--help").output().unwrap();
    assert!(o.status.success());
    let help = String::from_utf8_lossy(&o.stdout);
    for flag in ["--listen", "--connect", "--db", "--workers", "--zenoh-config"] {
        assert!(help.contains(flag), "--help lacks {flag}");
    }
    let o = Command::new(env!("CARGO_BIN_EXE_dnaas-coordinator"))
        .arg("--workers")
        .arg("many")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = Command::new(env!("CARGO_BIN_EXE_dnaas-coordinator"))
        .args(["--listen", "tcp/127.0.0.1:1", "--connect", "tcp/127.0.0.1:2"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "--listen and --connect together must be refused");
}
