//! The CI variant of the kill-point soak: about 20 faults (SIGKILL and SIGSTOP of the
//! coordinator and the workers) under a concurrent workload of no-op and planning jobs,
//! then the Jepsen-style checker. It runs the `soak` binary built beside the test (and
//! the cluster binaries `cargo test --workspace` builds) and asserts its verdict and that
//! the faults really happened (a soak that never killed anything proves nothing).
//!
//! The seed comes from `DNAAS_SOAK_SEED` or the clock and is printed, so a failure can be
//! replayed with `soak --seed S` and the same flags.

use std::process::{Command, Stdio};
use std::time::Duration;

use dnaas_tests::{bin, wait_output};

fn seed() -> String {
    let seed = std::env::var("DNAAS_SOAK_SEED").ok().unwrap_or_else(|| {
        let t = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap();
        (t.as_nanos() as u64 % 1_000_000_007).to_string()
    });
    eprintln!("soak seed {seed}");
    seed
}

#[test]
fn twenty_kill_points_lose_nothing_and_run_no_ghost() {
    soak(&seed(), &[]);
}

/// The same with three disk fills (a tmpfs `--db`, root only), one of them with a
/// coordinator crash and start on the full disk. (Seed 5 found F1 here: a sled snapshot cut
/// short by the full disk made the next start quarantine the intact database.)
#[test]
fn twenty_kill_points_and_disk_fills_lose_nothing() {
    // Mounting a tmpfs needs root.
    let root = Command::new("id").arg("-u").output().map(|o| o.stdout == b"0\n").unwrap_or(false);
    if !root {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "the disk-fault soak needs root under CI"
        );
        eprintln!("SKIP: the disk-fault soak mounts a tmpfs and needs root");
        return;
    }
    let v = soak(&seed(), &["--disk-faults", "3"]);
    assert!(v["disk_fills"].as_u64().unwrap_or(0) >= 3, "{v}");
}

fn soak(seed: &str, extra: &[&str]) -> serde_json::Value {
    let seed = seed.to_string();
    let child = Command::new(bin("soak"))
        .args(["--kill-points", "20", "--tasks", "1500", "--plan-jobs", "4", "--seed", &seed])
        .args(["--drain-secs", "90", "--json"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn soak");
    let o = wait_output(child, Duration::from_secs(170), "soak");
    eprintln!("{}", o.stderr);
    let v: serde_json::Value = serde_json::from_str(o.stdout.trim())
        .unwrap_or_else(|e| panic!("soak printed no JSON ({e}); seed {seed}:\n{}", o.stdout));
    let n = |k: &str| v[k].as_u64().unwrap_or_else(|| panic!("{k} missing: {v}"));
    for k in
        ["lost_submissions", "lost_results", "unfinished", "wrong_sets", "ghosts", "unexpected"]
    {
        assert_eq!(n(k), 0, "{k} is not 0 (seed {seed}): {}", v["problems"]);
    }
    assert!(v["valid"].as_bool().unwrap_or(false), "soak invalid (seed {seed}): {}", v["problems"]);
    assert_eq!(o.code(), 0, "soak exit status (seed {seed})");
    // The faults and the work really happened.
    assert!(n("kill_points") >= 20, "{v}");
    assert!(
        n("coordinator_kills") + n("coordinator_stops") >= 1,
        "the coordinator was never hit: {v}"
    );
    assert!(n("worker_kills") >= 1, "no worker was killed: {v}");
    assert!(n("tasks_done") >= 1500, "{v}");
    assert!(n("results_acked") >= 1000, "{v}");
    assert!(n("plan_jobs_done") >= 4, "not every planning job was compared: {v}");
    v
}
