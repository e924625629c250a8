//! The nemesis: at each of `points` kill points (seeded, so a printed seed replays the
//! schedule) it SIGKILLs or SIGSTOPs (then SIGCONTs after a while) the coordinator or a
//! worker, restarting what it killed; between some points it fills the database's disk
//! and frees it again. Faults are sequential; a process that exits by itself is noted and
//! restarted.

use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use dnaas_tests::{Cluster, try_signal};

use crate::disk::Disk;
use crate::rng::Rng;
use crate::workload::Control;

/// What the nemesis did.
#[derive(Debug, Default)]
pub(crate) struct NemesisReport {
    pub(crate) coordinator_kills: u32,
    pub(crate) coordinator_stops: u32,
    pub(crate) worker_kills: u32,
    pub(crate) worker_stops: u32,
    pub(crate) disk_fills: u32,
    /// Bytes the filler could write (the disk's free space at each fill).
    pub(crate) disk_fill_bytes: Vec<u64>,
    /// Processes that exited without being killed (with their exit status).
    pub(crate) self_exits: Vec<String>,
    /// Coordinator restarts, ms from spawn until it answered.
    pub(crate) restart_ms: Vec<u64>,
    /// Restarts that did not answer within the bound (a liveness failure).
    pub(crate) failed_restarts: Vec<String>,
    /// What each coordinator start on a full disk did (answered, or exited with a status).
    pub(crate) full_disk_starts: Vec<String>,
    /// One line per fault: `t=<ms> <what>`.
    pub(crate) log: Vec<String>,
}

impl NemesisReport {
    pub(crate) fn kill_points(&self) -> u32 {
        self.coordinator_kills + self.coordinator_stops + self.worker_kills + self.worker_stops
    }
}

/// Fault kinds, in the order of [`WEIGHTS`].
const KINDS: [&str; 4] = ["kill coordinator", "stop coordinator", "kill worker", "stop worker"];
const WEIGHTS: [u64; 4] = [20, 15, 35, 30];

/// How long the nemesis waits for a restarted coordinator to answer.
const READY_BOUND: Duration = Duration::from_secs(60);

fn lock(c: &Mutex<Cluster>) -> MutexGuard<'_, Cluster> {
    c.lock().unwrap_or_else(|p| p.into_inner())
}

/// Settings of one nemesis run.
pub(crate) struct Plan {
    pub(crate) points: u32,
    /// Mean pause between faults.
    pub(crate) mean_gap_ms: u64,
    /// Longest SIGSTOP.
    pub(crate) max_stop_ms: u64,
    pub(crate) disk_fills: u32,
    /// Vacuity check: delete this database while the coordinator is down after each
    /// SIGKILL (a deliberate loss the checker must report).
    pub(crate) sabotage_db: Option<std::path::PathBuf>,
}

/// Runs the nemesis to the end of `plan` (or until `ctl.stop`). `ready` answers whether
/// the coordinator serves requests.
pub(crate) fn run(
    cluster: &Arc<Mutex<Cluster>>,
    disk: Option<&Disk>,
    plan: &Plan,
    ctl: &Control,
    ready: &dyn Fn() -> bool,
    mut rng: Rng,
) -> NemesisReport {
    let mut rep = NemesisReport::default();
    let t0 = Instant::now();
    let at = |t0: Instant| t0.elapsed().as_millis();
    // The kill points after which the disk is filled (distinct, spread by the seed).
    let mut fill_after: Vec<u32> = Vec::new();
    if disk.is_some() {
        while (fill_after.len() as u32) < plan.disk_fills.min(plan.points) {
            let p = rng.range(plan.points as u64 / 10, plan.points as u64 - 1) as u32;
            if !fill_after.contains(&p) {
                fill_after.push(p);
            }
        }
    }
    for point in 0..plan.points {
        if ctl.stop.load(Ordering::Relaxed) {
            break;
        }
        std::thread::sleep(Duration::from_millis(rng.range(50, 2 * plan.mean_gap_ms))); // ok: the fault and workload schedule
        revive(cluster, &mut rep, ready, t0);
        let kind = rng.weighted(&WEIGHTS);
        let workers = lock(cluster).workers.len() as u64;
        let w = rng.range(0, workers.saturating_sub(1)) as usize;
        match kind {
            0 => {
                lock(cluster).kill_coordinator();
                let down = rng.range(0, 800);
                std::thread::sleep(Duration::from_millis(down)); // ok: the fault and workload schedule
                if let Some(db) = &plan.sabotage_db {
                    let _ = std::fs::remove_dir_all(db);
                }
                rep.log.push(format!("t={} kill coordinator (down {down} ms)", at(t0)));
                restart_coordinator(cluster, &mut rep, ready);
                rep.coordinator_kills += 1;
            }
            1 => {
                let held = rng.range(200, plan.max_stop_ms);
                let pid = lock(cluster).coordinator.as_ref().map(|c| c.id());
                if let Some(pid) = pid {
                    try_signal(pid, "STOP");
                    std::thread::sleep(Duration::from_millis(held)); // ok: the fault and workload schedule
                    try_signal(pid, "CONT");
                }
                rep.log.push(format!("t={} stop coordinator {held} ms", at(t0)));
                rep.coordinator_stops += 1;
            }
            2 => {
                {
                    let mut c = lock(cluster);
                    try_signal(c.workers[w].id(), "KILL");
                    let _ = c.workers[w].wait();
                }
                let down = rng.range(0, 800);
                std::thread::sleep(Duration::from_millis(down)); // ok: the fault and workload schedule
                lock(cluster).restart_worker(w);
                rep.log.push(format!("t={} kill worker w{w} (down {down} ms)", at(t0)));
                rep.worker_kills += 1;
            }
            _ => {
                let held = rng.range(200, plan.max_stop_ms);
                let pid = lock(cluster).workers[w].id();
                try_signal(pid, "STOP");
                std::thread::sleep(Duration::from_millis(held)); // ok: the fault and workload schedule
                try_signal(pid, "CONT");
                rep.log.push(format!("t={} stop worker w{w} {held} ms", at(t0)));
                rep.worker_stops += 1;
            }
        }
        debug_assert!(kind < KINDS.len());
        if let Some(d) = disk
            && fill_after.contains(&point)
        {
            let held = rng.range(1_000, 4_000);
            let crash = rng.range(0, 1) == 1;
            match d.fill() {
                Ok(bytes) => {
                    rep.disk_fill_bytes.push(bytes);
                    let start = Instant::now();
                    let mut what = String::new();
                    if crash {
                        // A crash and a restart while the disk is still full: the restart
                        // may refuse to start (exit 2), never hide the database.
                        lock(cluster).kill_coordinator();
                        lock(cluster).spawn_coordinator();
                        what = full_disk_start(cluster, ready);
                        rep.full_disk_starts.push(what.clone());
                    }
                    std::thread::sleep(Duration::from_millis(held).saturating_sub(start.elapsed())); // ok: the fault and workload schedule
                    if let Err(e) = d.free() {
                        rep.failed_restarts.push(format!("cannot free the disk: {e}"));
                    }
                    if crash && !ready() {
                        lock(cluster).kill_coordinator();
                        restart_coordinator(cluster, &mut rep, ready);
                    }
                    rep.log.push(format!(
                        "t={} disk full ({bytes} B) for {held} ms{}",
                        at(t0),
                        if crash {
                            format!("; coordinator killed and started: {what}")
                        } else {
                            String::new()
                        }
                    ));
                    rep.disk_fills += 1;
                }
                Err(e) => rep.failed_restarts.push(format!("cannot fill the disk: {e}")),
            }
        }
        ctl.points_done.fetch_add(1, Ordering::Relaxed);
    }
    revive(cluster, &mut rep, ready, t0);
    rep
}

/// The fault kinds and their weights, for the report.
pub(crate) fn mix() -> String {
    let total: u64 = WEIGHTS.iter().sum();
    KINDS
        .iter()
        .zip(WEIGHTS)
        .map(|(k, w)| format!("{k} {}%", w * 100 / total))
        .collect::<Vec<_>>()
        .join(", ")
}

fn restart_coordinator(
    cluster: &Arc<Mutex<Cluster>>,
    rep: &mut NemesisReport,
    ready: &dyn Fn() -> bool,
) {
    for _ in 0..3 {
        let start = Instant::now();
        lock(cluster).spawn_coordinator();
        let mut exited = false;
        while start.elapsed() < READY_BOUND {
            if ready() {
                rep.restart_ms.push(start.elapsed().as_millis() as u64);
                return;
            }
            let status =
                lock(cluster).coordinator.as_mut().and_then(|c| c.try_wait().ok().flatten());
            if let Some(status) = status {
                rep.self_exits.push(format!("coordinator exited during start-up: {status}"));
                exited = true;
                break;
            }
            std::thread::sleep(Duration::from_millis(100)); // ok: the fault and workload schedule
        }
        if !exited {
            rep.failed_restarts
                .push(format!("the coordinator did not answer within {READY_BOUND:?} of a start"));
        }
        lock(cluster).kill_coordinator();
        std::thread::sleep(Duration::from_millis(500)); // ok: the fault and workload schedule
    }
}

/// Waits (at most 10 s) for a coordinator started on a full disk to answer or exit.
fn full_disk_start(cluster: &Arc<Mutex<Cluster>>, ready: &dyn Fn() -> bool) -> String {
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(10) {
        let status = lock(cluster).coordinator.as_mut().and_then(|c| c.try_wait().ok().flatten());
        if let Some(status) = status {
            lock(cluster).coordinator = None;
            return format!("exited ({status}) after {} ms", start.elapsed().as_millis());
        }
        if ready() {
            return format!("answered after {} ms", start.elapsed().as_millis());
        }
        std::thread::sleep(Duration::from_millis(100)); // ok: the fault and workload schedule
    }
    "neither answered nor exited within 10 s".into()
}

/// Restarts any process that exited without being killed.
fn revive(
    cluster: &Arc<Mutex<Cluster>>,
    rep: &mut NemesisReport,
    ready: &dyn Fn() -> bool,
    t0: Instant,
) {
    let exited = lock(cluster).coordinator.as_mut().and_then(|c| c.try_wait().ok().flatten());
    if let Some(status) = exited {
        rep.self_exits.push(format!("t={} coordinator: {status}", t0.elapsed().as_millis()));
        lock(cluster).coordinator = None;
        restart_coordinator(cluster, rep, ready);
    }
    let n = lock(cluster).workers.len();
    for i in 0..n {
        let mut c = lock(cluster);
        if let Ok(Some(status)) = c.workers[i].try_wait() {
            rep.self_exits.push(format!("t={} worker w{i}: {status}", t0.elapsed().as_millis()));
            c.restart_worker(i);
        }
    }
}
