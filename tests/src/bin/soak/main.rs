//! `soak`: a kill-point soak of the whole cluster in the Jepsen style (issue 7).
//!
//! Real processes on loopback: one `dnaas-coordinator` (no in-process workers) and several
//! `dnaas-worker`s. Concurrent clients submit no-op jobs (volume) and planning jobs on
//! small generated meshes, recording every invocation as ok / fail / info; a seeded
//! nemesis SIGKILLs and SIGSTOPs the coordinator and the workers at `--kill-points` random
//! points, restarting what it killed, and (with `--disk-faults N`) fills the database's
//! tmpfs and frees it N times. When the faults stop the cluster drains, the coordinator is
//! killed and restarted once more, and the checker (`checker.rs`) counts what was lost,
//! wrong, or ran without being acknowledged. Exit status 0 only when every loss and
//! wrong-answer count is 0; 1 when one is not; 2 when the soak itself could not run.
//!
//! Binaries are taken from the folder of this one (`cargo test --workspace` builds them).

mod checker;
mod disk;
mod history;
mod nemesis;
mod proc;
mod rng;
mod workload;

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow};
use clap::Parser;
use dnaas_tests::{Cluster, plan_local};
use protocol::msg::{GraspsReply, JobList, JobState, StatusReply};
use protocol::session::{Program, SessionSpec, resolve};
use protocol::{JobId, KeySpace, ParamsHash, rpc};

use checker::{Expected, Final, Inputs};
use disk::Disk;
use history::{History, Outcome, WorkerView};
use rng::Rng;
use workload::Control;

/// Kill-point soak: faults at random points under a concurrent workload, then a checker.
#[derive(Debug, Parser)]
#[command(name = "soak")]
struct Args {
    /// Faults to inject (SIGKILL or SIGSTOP of the coordinator or of a worker).
    #[arg(long, default_value_t = 200)]
    kill_points: u32,
    /// No-op tasks of acknowledged jobs to reach (at least).
    #[arg(long, default_value_t = 10_000)]
    tasks: u64,
    /// Planning jobs on generated meshes, each compared with `dnaas plan --local`.
    #[arg(long, default_value_t = 24)]
    plan_jobs: usize,
    /// Seed of the fault schedule and the workload (default: from the clock; printed).
    #[arg(long)]
    seed: Option<u64>,
    /// Worker processes.
    #[arg(long, default_value_t = 3)]
    workers: usize,
    /// Slots of each worker.
    #[arg(long, default_value_t = 4)]
    slots: u32,
    /// Concurrent clients submitting no-op jobs (each its own zenoh session).
    #[arg(long, default_value_t = 3)]
    noop_clients: usize,
    /// Concurrent clients submitting planning jobs (`dnaas submit` processes).
    #[arg(long, default_value_t = 2)]
    plan_clients: usize,
    /// Mean pause between two faults, ms.
    #[arg(long, default_value_t = 500)]
    mean_gap_ms: u64,
    /// Longest SIGSTOP, ms (some exceed the lease, so leases expire under a stopped worker).
    #[arg(long, default_value_t = 3_000)]
    max_stop_ms: u64,
    /// The coordinator's lease length, ms.
    #[arg(long, default_value_t = 2_000)]
    lease_ms: u64,
    /// Times the database's disk is filled and freed again (a tmpfs is mounted for the
    /// run, which needs root). 0: no disk faults.
    #[arg(long, default_value_t = 0)]
    disk_faults: u32,
    /// Size of that tmpfs, MiB.
    #[arg(long, default_value_t = 16)]
    tmpfs_mb: u64,
    /// Delay of every task on the workers, ms (so that faults find leases held).
    #[arg(long, default_value_t = 20)]
    task_delay_ms: u64,
    /// Longest wait for the cluster to drain after the faults, s.
    #[arg(long, default_value_t = 600)]
    drain_secs: u64,
    /// Vacuity check of the checker: delete the database after every SIGKILL of the
    /// coordinator. The checker must then report losses (and the soak exit 1).
    #[arg(long)]
    sabotage_wipe_db: bool,
    /// Print the result as one JSON object on stdout (the table goes to stderr).
    #[arg(long)]
    json: bool,
    /// Keep the run's folder (logs, database) even when the checker passes.
    #[arg(long)]
    keep: bool,
}

/// The cluster and its disk; the cluster (its processes) goes first when dropped, then
/// the tmpfs is unmounted.
struct Rig {
    cluster: Arc<Mutex<Cluster>>,
    disk: Option<Arc<Disk>>,
}

fn lock(c: &Mutex<Cluster>) -> std::sync::MutexGuard<'_, Cluster> {
    c.lock().unwrap_or_else(|p| p.into_inner())
}

fn clock_seed() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(1)
}

async fn open_session(endpoint: &str) -> Result<zenoh::Session> {
    // Long-lived sessions that reconnect across coordinator restarts, as a worker's do.
    let spec = SessionSpec { connect: vec![endpoint.to_string()], ..SessionSpec::default() };
    let cfg = resolve(Program::Worker, &spec)?.config;
    zenoh::open(cfg).await.map_err(|e| anyhow!("zenoh: {e}"))
}

async fn status(s: &zenoh::Session, keys: &KeySpace, job: &str) -> Final {
    let Ok(id) = JobId::new(job) else { return Final::NoAnswer(format!("bad job id {job:?}")) };
    let mut last = String::new();
    for _ in 0..5 {
        match rpc::call::<_, StatusReply>(s, &keys.job_status(&id), &(), Duration::from_secs(5))
            .await
        {
            Ok(StatusReply::Status(st)) => return Final::Status(Box::new(st)),
            Ok(StatusReply::Refused(r)) if r.code == protocol::msg::Refusal::UnknownJob => {
                return Final::Unknown;
            }
            Ok(StatusReply::Refused(r)) => last = format!("{}: {}", r.code.code(), r.message),
            Err(e) => last = e.to_string(),
        }
        tokio::time::sleep(Duration::from_millis(500)).await; // ok: poll interval
    }
    Final::NoAnswer(last)
}

async fn listed_jobs(s: &zenoh::Session, keys: &KeySpace) -> Vec<String> {
    match rpc::call::<_, JobList>(s, &keys.jobs_list(), &(), Duration::from_secs(5)).await {
        Ok(l) => l.jobs.into_iter().map(|j| j.job.to_string()).collect(),
        Err(_) => Vec::new(),
    }
}

fn worker_view(cluster: &Mutex<Cluster>) -> WorkerView {
    let c = lock(cluster);
    let mut v = WorkerView::default();
    for i in 0..c.workers.len() {
        v.add_log(&c.worker_log(i));
    }
    v
}

/// The bytes compared of a grasp set file as `dnaas` writes it (pretty JSON): everything
/// before `timings_ms`, its last field and the only one that is not deterministic.
fn canonical(text: &[u8]) -> Result<Vec<u8>, String> {
    let key = b"\"timings_ms\"";
    let at = text
        .windows(key.len())
        .rposition(|w| w == key)
        .ok_or("no timings_ms field: not a grasp set file")?;
    Ok(text[..at].to_vec())
}

async fn fetch_set(s: &zenoh::Session, keys: &KeySpace, f: &Final) -> Result<Vec<u8>, String> {
    let Final::Status(st) = f else { return Err("no status".into()) };
    let ph = ParamsHash::new(st.params_hash.to_string()).map_err(|e| e.to_string())?;
    let mut last = String::new();
    for _ in 0..5 {
        match rpc::call::<_, GraspsReply>(
            s,
            &keys.grasps(&st.mesh_hash, &ph),
            &(),
            Duration::from_secs(10),
        )
        .await
        {
            Ok(GraspsReply::Set(set)) => {
                // The bytes `dnaas grasps --out` writes.
                let text = serde_json::to_vec_pretty(&*set).map_err(|e| e.to_string())?;
                return canonical(&text);
            }
            Ok(other) => last = format!("{other:?}"),
            Err(e) => last = e.to_string(),
        }
        tokio::time::sleep(Duration::from_millis(500)).await; // ok: poll interval
    }
    Err(last)
}

/// `<db>.corrupt-N` folders beside the database.
fn quarantined(db: &std::path::Path) -> Vec<String> {
    let (Some(parent), Some(name)) = (db.parent(), db.file_name()) else { return Vec::new() };
    let prefix = format!("{}.corrupt", name.to_string_lossy());
    std::fs::read_dir(parent)
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(&prefix))
                .collect()
        })
        .unwrap_or_default()
}

fn median(v: &[u64]) -> u64 {
    let mut v = v.to_vec();
    v.sort_unstable();
    v.get(v.len() / 2).copied().unwrap_or(0)
}

async fn run(args: &Args) -> Result<bool> {
    let seed = args.seed.unwrap_or_else(clock_seed);
    eprintln!("soak: seed {seed} (replay: soak --seed {seed} with the same flags)");
    let root = Rng::new(seed);
    let t0 = Instant::now();
    let mut cluster = Cluster::new();
    let disk = if args.disk_faults > 0 {
        let d = Disk::mount(&cluster.path("disk"), args.tmpfs_mb).map_err(|e| anyhow!(e))?;
        cluster.db = d.path().join("db");
        Some(Arc::new(d))
    } else {
        None
    };
    let lease = args.lease_ms.to_string();
    cluster.start_coordinator(&[
        "--workers",
        "0",
        "--lease-ms",
        &lease,
        "--worker-grace-ms",
        "500",
        "--max-attempts",
        "20",
        "--queue-capacity",
        "16",
        "--claim-wait-ms",
        "1000",
    ]);
    let delay = args.task_delay_ms.to_string();
    let slots = args.slots.to_string();
    for _ in 0..args.workers.max(1) {
        cluster.start_worker(
            &[
                ("RUST_LOG", "info,zenoh=warn,worker::run=debug"),
                ("DNAAS_TEST_TASK_DELAY_MS", &delay),
            ],
            &["--slots", &slots],
        );
    }
    let endpoint = cluster.endpoint();
    let dir = cluster.dir.path().to_path_buf();
    let rig = Rig { cluster: Arc::new(Mutex::new(cluster)), disk };
    eprintln!("soak: cluster in {}", dir.display());
    let cases = Arc::new(workload::plan_cases(&mut root.fork(1), args.plan_jobs, &dir)?);
    let session = open_session(&endpoint).await?;
    let keys = KeySpace::new("dnaas")?;

    // Faults under load.
    let history = Arc::new(History::new(Instant::now()));
    let est_point_ms = args.mean_gap_ms + 1_200;
    let ctl = Arc::new(Control {
        started: Instant::now(),
        target_tasks: args.tasks,
        noop_base: (args.tasks / 100).clamp(10, 1_000) as u32,
        noop_seq: AtomicU32::new(0),
        points_done: AtomicU64::new(0),
        points_total: args.kill_points as u64,
        estimate_ms: args.kill_points as u64 * est_point_ms,
        nemesis_done: AtomicBool::new(false),
        stop: AtomicBool::new(false),
        cases: Mutex::new((0..cases.len()).collect::<VecDeque<_>>()),
        noop_clients: args.noop_clients.max(1),
        plan_clients: args.plan_clients.max(1),
    });
    let mut noop = Vec::new();
    for i in 0..args.noop_clients.max(1) {
        let s = open_session(&endpoint).await?;
        noop.push(tokio::spawn(workload::noop_client(
            format!("noop-{i}"),
            s,
            keys.clone(),
            history.clone(),
            ctl.clone(),
            root.fork(100 + i as u64),
        )));
    }
    let mut plan = Vec::new();
    let dnaas = dnaas_tests::bin("dnaas");
    for i in 0..args.plan_clients.max(1) {
        let (d, e, c, h, k) =
            (dnaas.clone(), endpoint.clone(), cases.clone(), history.clone(), ctl.clone());
        let r = root.fork(200 + i as u64);
        plan.push(std::thread::spawn(move || {
            workload::plan_client(format!("plan-{i}"), d, e, c, h, k, r)
        }));
    }
    let nplan = nemesis::Plan {
        points: args.kill_points,
        mean_gap_ms: args.mean_gap_ms.max(50),
        max_stop_ms: args.max_stop_ms.max(200),
        disk_fills: args.disk_faults,
        sabotage_db: args.sabotage_wipe_db.then(|| lock(&rig.cluster).db.clone()),
    };
    let faults_started = Instant::now();
    let report = {
        let handle = tokio::runtime::Handle::current();
        let (c, k, ctl2) = (rig.cluster.clone(), keys.clone(), ctl.clone());
        let s = session.clone();
        let disk = rig.disk.clone();
        let r = root.fork(2);
        let plan = nplan;
        tokio::task::spawn_blocking(move || {
            let ready = || {
                handle
                    .block_on(rpc::call::<_, JobList>(
                        &s,
                        &k.jobs_list(),
                        &(),
                        Duration::from_secs(2),
                    ))
                    .is_ok()
            };
            nemesis::run(&c, disk.as_deref(), &plan, &ctl2, &ready, r)
        })
        .await
        .context("the nemesis panicked")?
    };
    let faults_s = faults_started.elapsed().as_secs_f64();
    ctl.nemesis_done.store(true, Ordering::Relaxed);
    eprintln!(
        "soak: {} kill points in {faults_s:.0} s ({} noop tasks acknowledged so far)",
        report.kill_points(),
        history.acked_noop_tasks()
    );

    // Let the clients finish the workload without faults (bounded), then drain.
    let drain_started = Instant::now();
    let client_deadline = Instant::now() + Duration::from_secs(300);
    for h in noop {
        let left = client_deadline.saturating_duration_since(Instant::now());
        if tokio::time::timeout(left, h).await.is_err() {
            ctl.stop.store(true, Ordering::Relaxed);
        }
    }
    while plan.iter().any(|h| !h.is_finished()) {
        if Instant::now() > client_deadline {
            ctl.stop.store(true, Ordering::Relaxed);
        }
        tokio::time::sleep(Duration::from_millis(100)).await; // ok: poll interval
    }
    for h in plan {
        let _ = h.join();
    }
    let ops = history.ops();
    let mut universe: BTreeSet<String> = ops
        .iter()
        .filter_map(|o| match &o.outcome {
            Outcome::Ok(j) => Some(j.clone()),
            _ => None,
        })
        .collect();
    let drain_deadline = Instant::now() + Duration::from_secs(args.drain_secs);
    loop {
        universe.extend(worker_view(&rig.cluster).jobs().into_keys());
        universe.extend(listed_jobs(&session, &keys).await);
        let mut open = 0;
        for j in &universe {
            if let Final::Status(st) = status(&session, &keys, j).await
                && !st.state.is_terminal()
            {
                open += 1;
            }
        }
        if open == 0 || Instant::now() > drain_deadline {
            break;
        }
        tokio::time::sleep(Duration::from_secs(1)).await; // ok: poll interval
    }
    let drain_s = drain_started.elapsed().as_secs_f64();

    // One more crash after the drain: everything acknowledged must survive it.
    let check_started = Instant::now();
    {
        let mut c = lock(&rig.cluster);
        c.kill_coordinator();
        c.restart_coordinator();
    }
    let view = worker_view(&rig.cluster);
    universe.extend(view.jobs().into_keys());
    universe.extend(listed_jobs(&session, &keys).await);
    let mut finals = BTreeMap::new();
    for j in &universe {
        finals.insert(j.clone(), status(&session, &keys, j).await);
    }
    let mut sets = BTreeMap::new();
    for (j, f) in &finals {
        if let Final::Status(st) = f
            && st.state == JobState::Done
            && st.mesh_hash.0 != [0; 32]
        {
            let got = fetch_set(&session, &keys, f).await;
            if let Ok(b) = &got {
                let _ = std::fs::write(dir.join(format!("cluster-{j}.json")), b);
            }
            sets.insert(j.clone(), got);
        }
    }
    let expected = tokio::task::spawn_blocking({
        let cases = cases.clone();
        let dir = dir.clone();
        move || {
            std::thread::scope(|s| {
                let hs: Vec<_> = cases
                    .iter()
                    .enumerate()
                    .map(|(i, c)| {
                        let out = dir.join(format!("local-{i}.json"));
                        s.spawn(move || {
                            let flags: Vec<String> = c.flags();
                            let flags: Vec<&str> = flags.iter().map(String::as_str).collect();
                            let v = plan_local(&c.file.to_string_lossy(), &flags, &out);
                            let text = std::fs::read(&out).unwrap_or_default();
                            Expected {
                                mesh_hash: v["mesh"]["hash"].as_str().unwrap_or("").to_string(),
                                params_hash: v["params_hash"].as_str().unwrap_or("").to_string(),
                                bytes: canonical(&text).unwrap_or_default(),
                            }
                        })
                    })
                    .collect();
                hs.into_iter().map(|h| h.join()).collect::<Result<Vec<_>, _>>()
            })
        }
    })
    .await?
    .map_err(|_| anyhow!("dnaas plan --local failed"))?;
    let verdict = checker::check(&Inputs {
        ops: &ops,
        view: &view,
        finals: &finals,
        expected: &expected,
        sets: &sets,
    });
    let check_s = check_started.elapsed().as_secs_f64();
    let total_s = t0.elapsed().as_secs_f64();

    // Verdict.
    let mut problems: Vec<String> = Vec::new();
    problems.extend(
        verdict.lost_submissions.iter().map(|s| format!("acknowledged submission lost: {s}")),
    );
    problems.extend(verdict.lost_results.iter().map(|s| format!("acknowledged result lost: {s}")));
    problems.extend(verdict.unfinished.iter().map(|s| format!("job never finished: {s}")));
    problems.extend(verdict.wrong_sets.iter().map(|s| format!("wrong grasp set: {s}")));
    problems.extend(verdict.ghosts.iter().map(|s| format!("ghost: {s}")));
    problems.extend(verdict.unexpected.iter().map(|s| format!("unexpected job: {s}")));
    problems.extend(report.failed_restarts.iter().cloned());
    // Nothing durable is moved aside without a real corruption (there is none here).
    let quarantined = quarantined(&lock(&rig.cluster).db);
    problems.extend(quarantined.iter().map(|q| format!("database moved aside: {q}")));
    if view.unparsed > 0 {
        problems.push(format!("{} worker log lines did not parse", view.unparsed));
    }
    let acked_noop = history.acked_noop_tasks();
    if acked_noop < args.tasks {
        problems.push(format!(
            "workload short: {acked_noop} of {} no-op tasks acknowledged",
            args.tasks
        ));
    }
    if report.kill_points() < args.kill_points {
        problems.push(format!(
            "only {} of {} kill points ran",
            report.kill_points(),
            args.kill_points
        ));
    }
    let valid = verdict.valid() && problems.is_empty();

    let table = checker::table(&verdict);
    let faults = format!(
        "| kill points | {} | coordinator {} SIGKILL + {} SIGSTOP, workers {} SIGKILL + {} SIGSTOP |\n\
         | disk fills | {} | {} with a coordinator crash and start on the full disk |\n\
         | **databases moved aside** | {} | must be 0 |\n\
         | processes that exited by themselves | {} | counted |\n",
        report.kill_points(),
        report.coordinator_kills,
        report.coordinator_stops,
        report.worker_kills,
        report.worker_stops,
        report.disk_fills,
        report.full_disk_starts.len(),
        quarantined.len(),
        report.self_exits.len(),
    );
    let text = format!(
        "\n## Soak (seed {seed})\n\n{table}{faults}\nfault mix: {}; coordinator restart to first answer: median {} ms, max {} ms\n\
         time: faults {faults_s:.0} s, finish + drain {drain_s:.0} s, final restart + check {check_s:.0} s, total {total_s:.0} s\n\
         verdict: {}\n",
        nemesis::mix(),
        median(&report.restart_ms),
        report.restart_ms.iter().max().copied().unwrap_or(0),
        if valid { "valid (0 lost, 0 wrong)" } else { "INVALID" },
    );
    let keep = args.keep || !valid;
    if args.json {
        eprint!("{text}");
    } else {
        print!("{text}");
    }
    for p in problems.iter().take(40) {
        eprintln!("  {p}");
    }
    for s in &report.self_exits {
        eprintln!("  self exit: {s}");
    }
    for s in &report.full_disk_starts {
        eprintln!("  start on a full disk: {s}");
    }
    if keep {
        let mut c = lock(&rig.cluster);
        let d = std::mem::replace(&mut c.dir, tempfile::tempdir()?);
        eprintln!("soak: kept {} (logs; nemesis.log, history.txt, cases.txt)", d.path().display());
        let kept = d.keep();
        let _ = std::fs::write(kept.join("nemesis.log"), report.log.join("\n"));
        let _ = std::fs::write(kept.join("history.txt"), history::dump(&ops));
        let cases: Vec<String> = cases
            .iter()
            .enumerate()
            .map(|(i, c)| {
                format!("case {i}: {} {} {}", c.file.display(), c.shape, c.flags().join(" "))
            })
            .collect();
        let _ = std::fs::write(kept.join("cases.txt"), cases.join("\n"));
        if let Some(d) = &rig.disk {
            // The tmpfs goes away with the run: keep a copy of the database(s) on it.
            let _ = std::process::Command::new("cp")
                .arg("-a")
                .arg(d.path())
                .arg(kept.join("disk-copy"))
                .status();
        }
    }
    if args.json {
        let j = serde_json::json!({
            "seed": seed,
            "valid": valid,
            "kill_points": report.kill_points(),
            "coordinator_kills": report.coordinator_kills,
            "coordinator_stops": report.coordinator_stops,
            "worker_kills": report.worker_kills,
            "worker_stops": report.worker_stops,
            "disk_fills": report.disk_fills,
            "disk_fill_bytes": report.disk_fill_bytes,
            "full_disk_starts": report.full_disk_starts,
            "quarantined": quarantined,
            "self_exits": report.self_exits,
            "restart_ms_median": median(&report.restart_ms),
            "restart_ms_max": report.restart_ms.iter().max().copied().unwrap_or(0),
            "invocations": verdict.invocations,
            "ok": verdict.ok,
            "fail": verdict.fail,
            "info": verdict.info,
            "acked_jobs": verdict.acked_jobs,
            "acked_noop_tasks": acked_noop,
            "tasks_done": verdict.tasks_done,
            "results_acked": verdict.results_acked,
            "plan_jobs_done": verdict.plan_jobs_done,
            "lost_submissions": verdict.lost_submissions.len(),
            "lost_results": verdict.lost_results.len(),
            "unfinished": verdict.unfinished.len(),
            "wrong_sets": verdict.wrong_sets.len(),
            "ghosts": verdict.ghosts.len(),
            "unexpected": verdict.unexpected.len(),
            "recovered": verdict.recovered,
            "re_executed": verdict.re_executed,
            "stale_replies": verdict.stale_replies,
            "duplicate_replies": verdict.duplicate_replies,
            "problems": problems,
            "seconds": {"faults": faults_s, "drain": drain_s, "check": check_s, "total": total_s},
        });
        println!("{j}");
    }
    drop(rig);
    Ok(valid)
}

fn main() -> ExitCode {
    let args = Args::parse();
    let rt =
        match tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build() {
            Ok(rt) => rt,
            Err(e) => {
                eprintln!("soak: cannot start the async runtime: {e}");
                return ExitCode::from(2);
            }
        };
    match rt.block_on(run(&args)) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("soak: {e:#}");
            ExitCode::from(2)
        }
    }
}
