//! Multi-host tests on one machine: every "host" is a Linux network namespace with its own
//! address on a private bridge (see `net`), and the coordinator, workers and client are
//! real processes started inside them with `ip netns exec`. The coordinator is on h1
//! (10.77.0.1; it routes zenoh itself, or sits behind `dnaas-router` on the same host in
//! case c), workers on h2 and h3 (and h5, the late joiner), the client on h4.
//!
//! Cases: (a) a job across hosts equals `plan --local`; (b) a worker host's link is cut mid
//! job: the job finishes on the other host, the cut worker's late results are refused as
//! stale when the link comes back, and it rejoins and takes work again; (c) TLS only, mutual
//! TLS and deploy/'s ACL: no certificate or another CA's gets no session, a client
//! certificate cannot claim or post results, a worker certificate cannot submit or cancel
//! (in `tls`); (d) a worker on a new host takes part of a running job; (e) the coordinator
//! is killed and restarted while the remote workers keep running: they reconnect and the
//! job finishes.
//!
//! Needs root (namespaces). Without root it skips with a message, except under CI
//! (`CI=true`), where it fails. The cases run one at a time (they share the machine's two
//! cores), each prints its timing, and each removes its namespaces, links and bridge when
//! it ends, fails or is interrupted.

mod lab;
mod net;
mod probe;
mod tls;

use std::sync::{Mutex, MutexGuard, OnceLock};
use std::time::{Duration, Instant};

use lab::Lab;

/// The job every case runs: about 250 tasks, ~5.5 CPU-seconds in all (robust quality of
/// 1000 grasps with up to 1000 Monte-Carlo samples each is most of it; measured with
/// `dnaas plan --local --threads 1`), so long enough on two one-thread workers to cut a
/// link, add a worker or kill the coordinator in the middle of it.
const MESH: &str = "example:box";
const PARAMS: &[&str] = &["--seed", "11", "--grasps", "1000", "--samples", "1000"];

/// Bound of a whole job.
const JOB: Duration = Duration::from_secs(240);
/// Bound of a membership change (join, leave).
const MEMBERSHIP: Duration = Duration::from_secs(60);
/// Bound of a reconnection after a cut link comes back: a TCP connect zenoh started while
/// the link was down may only be retried by the kernel's SYN backoff (1, 2, 4, ... 32 s).
const RECONNECT: Duration = Duration::from_secs(150);

static SERIAL: Mutex<()> = Mutex::new(());

fn effective_uid() -> Option<u32> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("Uid:"))?;
    line.split_whitespace().nth(2)?.parse().ok()
}

fn under_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

/// Skips (returns `None`) when namespaces cannot be made here, or fails under CI; else
/// takes the one-case-at-a-time lock, installs the signal cleanup and removes leftovers of
/// crashed runs.
fn setup(case: &str) -> Option<MutexGuard<'static, ()>> {
    let guard = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    let why = if effective_uid() != Some(0) {
        Some("not running as root".to_string())
    } else {
        let probe = format!("dnmh-{}-probe", std::process::id());
        match net::ip(&["netns", "add", &probe]) {
            Ok(()) => {
                let _ = net::ip(&["netns", "del", &probe]);
                None
            }
            Err(e) => Some(format!("cannot create a network namespace ({e})")),
        }
    };
    if let Some(why) = why {
        assert!(!under_ci(), "multihost case {case}: {why}; CI must run this test as root");
        eprintln!("SKIPPED multihost case {case}: {why} (network namespaces need root)");
        return None;
    }
    net::install_signal_cleanup();
    net::preclean();
    Some(guard)
}

/// The grasp set `dnaas plan --local` gives for the job (computed once per run).
fn reference() -> &'static serde_json::Value {
    static REF: OnceLock<serde_json::Value> = OnceLock::new();
    REF.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        dnaas_tests::plan_local(MESH, PARAMS, &dir.path().join("local.json"))
    })
}

/// Prints a case's timing straight to stderr (not through the test harness's capture, so
/// it shows in CI logs of passing runs too).
fn report(case: &str, started: Instant, note: &str) {
    use std::io::Write;
    let line = format!("multihost case {case}: {:.1} s{note}\n", started.elapsed().as_secs_f64());
    let _ = std::io::stderr().write_all(line.as_bytes());
}

fn job_args<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec![MESH];
    v.extend_from_slice(PARAMS);
    v.extend_from_slice(extra);
    v
}

/// Waits until every worker in `ids` is listed alive by `dnaas workers`.
fn wait_alive(lab: &Lab, ids: &[&str]) {
    lab.wait(MEMBERSHIP, &format!("{ids:?} are listed alive by `dnaas workers`"), |l| {
        let w = l.workers()?;
        ids.iter().all(|id| w.get(*id).is_some_and(|e| e["alive"] == true)).then_some(())
    });
}

/// Waits until `job` has done some tasks but is not finished.
fn wait_mid_job(lab: &Lab, job: &str) {
    lab.wait(JOB, &format!("job {job} has progress"), |l| {
        let (done, finished) = l.progress(job)?;
        assert!(!finished, "job {job} finished before the fault was injected: make it longer");
        (done > 0).then_some(())
    });
}

fn completed(workers: &std::collections::BTreeMap<String, serde_json::Value>, id: &str) -> u64 {
    workers.get(id).and_then(|w| w["completed"].as_u64()).unwrap_or(0)
}

/// Lines of `log` that contain every one of `parts`.
fn count_lines(log: &str, parts: &[&str]) -> usize {
    log.lines().filter(|l| parts.iter().all(|p| l.contains(p))).count()
}

#[test]
fn a_job_across_hosts_equals_plan_local() {
    let Some(_serial) = setup("a") else { return };
    let want = reference();
    let started = Instant::now();
    let mut lab = Lab::new();
    let h2 = lab.net.add_host("h2", 2);
    let h3 = lab.net.add_host("h3", 3);
    lab.start_coordinator(&[]);
    lab.start_worker(&h2, "w-h2", 2);
    lab.start_worker(&h3, "w-h3", 2);
    wait_alive(&lab, &["w-h2", "w-h3"]);
    let out = lab.path("a.json");
    let out_s = out.display().to_string();
    let mut args = vec!["submit"];
    args.extend(job_args(&["--wait", "--out", &out_s]));
    let o = lab.client(&args, JOB);
    assert_eq!(o.code(), 0, "submit --wait failed: {}\n{}", o.stderr, lab.all_logs());
    assert!(
        dnaas_tests::read_set(&out) == *want,
        "the cross-host grasp set differs from plan --local"
    );
    let w = lab.workers().expect("dnaas workers");
    let (c2, c3) = (completed(&w, "w-h2"), completed(&w, "w-h3"));
    assert!(c2 > 0 && c3 > 0, "both remote hosts should have worked: w-h2 {c2}, w-h3 {c3}");
    report(
        "a (job across hosts = plan --local)",
        started,
        &format!("; tasks: w-h2 {c2}, w-h3 {c3}"),
    );
}

#[test]
fn a_cut_worker_link_mid_job_finishes_elsewhere_and_the_late_results_are_stale() {
    let Some(_serial) = setup("b") else { return };
    let want = reference();
    let started = Instant::now();
    let mut lab = Lab::new();
    let h2 = lab.net.add_host("h2", 2);
    let h3 = lab.net.add_host("h3", 3);
    // A long lease: the cut worker renews rarely, so after the link comes back it usually
    // offers its late result before a renewal tells it the lease is gone. (A worker that
    // vanishes loses its leases after the grace period whatever their length.)
    lab.start_coordinator(&["--lease-ms", "30000"]);
    lab.start_worker(&h2, "w-h2", 2);
    // w-h3 holds each task 2 s longer (the worker's test-only delay), so when the
    // coordinator lists it busy it is almost surely computing a lease it received, not
    // waiting for a claim reply the cut would swallow.
    lab.start_worker_env(&h3, "w-h3", 2, &[], &[("DNAAS_TEST_TASK_DELAY_MS", "2000")]);
    wait_alive(&lab, &["w-h2", "w-h3"]);
    let job = lab.submit(&job_args(&[]));
    // Cut h3 while its worker computes a lease of the running job (it has delivered one
    // result already, so it holds the mesh and is in its steady claim-compute cycle).
    lab.wait(JOB, "w-h3 has completed a task and holds a lease", |l| {
        let (_, finished) = l.progress(&job)?;
        assert!(!finished, "the job finished before w-h3 took a lease: make it longer");
        let w = l.workers()?;
        let w3 = w.get("w-h3")?;
        (w3["completed"].as_u64()? > 0 && w3["busy"].as_u64()? > 0).then_some(())
    });
    let cut_at = Instant::now();
    lab.net.cut(&h3);
    lab.wait(MEMBERSHIP, "the coordinator sees w-h3 leave", |l| {
        (count_lines(&l.log("coordinator"), &["worker left", "worker=w-h3"]) > 0).then_some(())
    });
    let left_after = cut_at.elapsed();
    let at_leave = completed(&lab.workers().expect("dnaas workers"), "w-h3");
    lab.wait_done(&job, JOB);
    let done_after = cut_at.elapsed();
    // Nothing came from h3 since it left: the job finished on h2 alone.
    let at_done = completed(&lab.workers().expect("dnaas workers"), "w-h3");
    assert_eq!(at_leave, at_done, "w-h3 completed tasks while its link was down");
    let got = lab.grasps(&job, "b.json");
    assert!(got == *want, "the grasp set after the cut differs from plan --local");
    let restored_at = Instant::now();
    lab.net.restore(&h3);
    // Its late results are refused by attempt number: the coordinator answers `Stale` to
    // the result, or tells the renewal the lease is gone (the worker then drops it).
    let how = lab.wait(RECONNECT, "w-h3's late result is refused as stale", |l| {
        let log = l.log("w-h3");
        if count_lines(&log, &["result not used", "reply=Stale"]) > 0 {
            Some("result answered Stale")
        } else if count_lines(&log, &["lease lost"]) > 0 {
            Some("renewal refused (lease lost), result dropped")
        } else {
            None
        }
    });
    let stale_after = restored_at.elapsed();
    // It rejoins: its liveliness token is back and it is listed alive again.
    lab.wait(RECONNECT, "w-h3 joins a second time", |l| {
        (count_lines(&l.log("coordinator"), &["worker joined", "worker=w-h3"]) >= 2).then_some(())
    });
    wait_alive(&lab, &["w-h3"]);
    let rejoined_after = restored_at.elapsed();
    // And takes work again: with h2's worker gone, a new job can only finish on h3.
    let before = completed(&lab.workers().expect("dnaas workers"), "w-h3");
    lab.kill("w-h2");
    let o = lab
        .client(&["submit", "example:tetrahedron", "--seed", "3", "--grasps", "5", "--wait"], JOB);
    assert_eq!(
        o.code(),
        0,
        "the rejoined worker did not finish a job: {}\n{}",
        o.stderr,
        lab.all_logs()
    );
    let after = completed(&lab.workers().expect("dnaas workers"), "w-h3");
    assert!(after > before, "w-h3 completed nothing after rejoining ({before} -> {after})");
    report(
        "b (link cut mid-job)",
        started,
        &format!(
            "; left after {:.1} s, job done {:.1} s after the cut; after restore: {how} in {:.1} s, rejoined in {:.1} s",
            left_after.as_secs_f64(),
            done_after.as_secs_f64(),
            stale_after.as_secs_f64(),
            rejoined_after.as_secs_f64()
        ),
    );
}

#[test]
fn a_worker_on_a_new_host_takes_part_of_a_running_job() {
    let Some(_serial) = setup("d") else { return };
    let want = reference();
    let started = Instant::now();
    let mut lab = Lab::new();
    let h2 = lab.net.add_host("h2", 2);
    lab.start_coordinator(&[]);
    lab.start_worker(&h2, "w-h2", 2);
    wait_alive(&lab, &["w-h2"]);
    let job = lab.submit(&job_args(&[]));
    wait_mid_job(&lab, &job);
    // A host that did not exist when the job started.
    let joined_at = Instant::now();
    let h5 = lab.net.add_host("h5", 5);
    lab.start_worker(&h5, "w-h5", 2);
    wait_alive(&lab, &["w-h5"]);
    let listed_after = joined_at.elapsed();
    lab.wait_done(&job, JOB);
    let w = lab.workers().expect("dnaas workers");
    let c5 = completed(&w, "w-h5");
    assert!(c5 > 0, "the worker on the new host did no task of the running job");
    let got = lab.grasps(&job, "d.json");
    assert!(got == *want, "the grasp set differs from plan --local");
    report(
        "d (worker on a new host mid-job)",
        started,
        &format!(
            "; listed {:.1} s after start; tasks: w-h2 {}, w-h5 {c5}",
            listed_after.as_secs_f64(),
            completed(&w, "w-h2")
        ),
    );
}

#[test]
fn the_coordinator_host_restarts_and_remote_workers_reconnect_and_finish_the_job() {
    let Some(_serial) = setup("e") else { return };
    let want = reference();
    let started = Instant::now();
    let mut lab = Lab::new();
    let h2 = lab.net.add_host("h2", 2);
    let h3 = lab.net.add_host("h3", 3);
    lab.start_coordinator(&[]);
    lab.start_worker(&h2, "w-h2", 2);
    lab.start_worker(&h3, "w-h3", 2);
    wait_alive(&lab, &["w-h2", "w-h3"]);
    let job = lab.submit(&job_args(&[]));
    wait_mid_job(&lab, &job);
    let killed_at = Instant::now();
    lab.kill("coordinator");
    lab.restart_coordinator();
    let up_after = killed_at.elapsed();
    // The same worker processes, never restarted, are back with the new coordinator.
    wait_alive(&lab, &["w-h2", "w-h3"]);
    let reconnected_after = killed_at.elapsed();
    lab.wait_done(&job, JOB);
    let done_after = killed_at.elapsed();
    assert!(lab.running("w-h2") && lab.running("w-h3"), "a worker process exited");
    let w = lab.workers().expect("dnaas workers");
    let since = completed(&w, "w-h2") + completed(&w, "w-h3");
    assert!(since > 0, "no task was completed by the remote workers after the restart");
    assert!(
        lab.log("coordinator").contains("resumed=1"),
        "the restarted coordinator did not resume the job:\n{}",
        lab.log("coordinator")
    );
    let got = lab.grasps(&job, "e.json");
    assert!(got == *want, "the grasp set after the restart differs from plan --local");
    report(
        "e (coordinator killed and restarted)",
        started,
        &format!(
            "; serving again {:.1} s after the kill, both workers listed at {:.1} s, job done at {:.1} s; {since} tasks after the restart",
            up_after.as_secs_f64(),
            reconnected_after.as_secs_f64(),
            done_after.as_secs_f64()
        ),
    );
}
