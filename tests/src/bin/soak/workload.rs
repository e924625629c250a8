//! The workload: concurrent clients submitting no-op jobs (volume: every invocation asks
//! for a task count no other invocation uses, so a job's task count names its invocation)
//! and real planning jobs on small generated meshes (each case a distinct mesh, seed and
//! grasp count, checked later against `dnaas plan --local`). Each client records every
//! invocation in the [`History`]. Submissions are paced so that they spread over the
//! nemesis' whole run.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use planner::shapes::{cuboid, cylinder, icosphere, regular_tetrahedron};
use protocol::msg::{Submission, SubmitReply};
use protocol::{KeySpace, rpc};

use crate::history::{History, Op, OpKind, Outcome};
use crate::rng::Rng;

/// One planning request of the workload.
#[derive(Debug, Clone)]
pub(crate) struct PlanCase {
    /// What the mesh is, for people.
    pub(crate) shape: String,
    /// The OBJ file.
    pub(crate) file: PathBuf,
    /// `--seed` and `--grasps`.
    pub(crate) seed: u64,
    pub(crate) grasps: u32,
}

impl PlanCase {
    /// The request flags (the same for `submit` and `plan --local`).
    pub(crate) fn flags(&self) -> Vec<String> {
        vec!["--seed".into(), self.seed.to_string(), "--grasps".into(), self.grasps.to_string()]
    }
}

/// `n` planning cases on generated meshes of varied shape and size, written into `dir`.
pub(crate) fn plan_cases(rng: &mut Rng, n: usize, dir: &Path) -> std::io::Result<Vec<PlanCase>> {
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let cm = |rng: &mut Rng, lo: f64, hi: f64| (rng.float(lo, hi) * 1e4).round() / 1e6;
        let (shape, mesh) = match rng.range(0, 3) {
            0 => {
                let (a, b, c) = (cm(rng, 2.0, 5.0), cm(rng, 2.0, 5.0), cm(rng, 3.0, 9.0));
                (format!("box {a}x{b}x{c} m"), cuboid(a, b, c))
            }
            1 => {
                let r = cm(rng, 2.5, 5.0);
                (format!("tetrahedron r={r} m"), regular_tetrahedron(r))
            }
            2 => {
                let (r, h, sides) = (cm(rng, 1.0, 2.5), cm(rng, 3.0, 9.0), rng.range(8, 16) as u32);
                (format!("cylinder r={r} h={h} m, {sides} sides"), cylinder(r, h, sides))
            }
            _ => {
                let r = cm(rng, 1.5, 3.0);
                (format!("icosphere r={r} m, level 1"), icosphere(r, 1))
            }
        };
        let file = dir.join(format!("case-{i}.obj"));
        std::fs::write(&file, mesh.to_obj())?;
        out.push(PlanCase {
            shape,
            file,
            seed: rng.range(0, 1 << 40),
            grasps: rng.range(4, 10) as u32,
        });
    }
    Ok(out)
}

/// What the clients share with the nemesis and the driver.
pub(crate) struct Control {
    pub(crate) started: Instant,
    /// No-op tasks of acknowledged jobs to reach.
    pub(crate) target_tasks: u64,
    /// Task count of the first no-op invocation (later ones add their sequence number).
    pub(crate) noop_base: u32,
    pub(crate) noop_seq: AtomicU32,
    /// Kill points done and planned (for pacing).
    pub(crate) points_done: AtomicU64,
    pub(crate) points_total: u64,
    /// Expected length of the fault phase before any point is done, ms.
    pub(crate) estimate_ms: u64,
    pub(crate) nemesis_done: AtomicBool,
    /// Clients stop now (drain or abort).
    pub(crate) stop: AtomicBool,
    /// Planning cases not submitted yet.
    pub(crate) cases: Mutex<VecDeque<usize>>,
    pub(crate) noop_clients: usize,
    pub(crate) plan_clients: usize,
}

impl Control {
    /// A pause before the next submission, so that `remaining` more submissions by
    /// `clients` clients spread over what is left of the fault phase.
    fn pace(&self, rng: &mut Rng, remaining: u64, clients: usize) -> Duration {
        if self.nemesis_done.load(Ordering::Relaxed) {
            return Duration::from_millis(20);
        }
        let elapsed = self.started.elapsed().as_millis() as u64;
        let done = self.points_done.load(Ordering::Relaxed);
        let left_ms = match elapsed.checked_div(done) {
            None => self.estimate_ms.saturating_sub(elapsed),
            Some(per_point) => per_point * self.points_total.saturating_sub(done),
        };
        let per = left_ms.saturating_mul(clients as u64) / remaining.max(1);
        Duration::from_millis(((per as f64) * rng.float(0.5, 1.5)).min(5_000.0) as u64)
    }

    fn sleep_unless_stopped(&self, d: Duration) {
        let end = Instant::now() + d;
        while Instant::now() < end && !self.stop.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(20).min(end - Instant::now())); // ok: the fault and workload schedule
        }
    }
}

/// A client of no-op jobs on its own zenoh session.
pub(crate) async fn noop_client(
    name: String,
    session: zenoh::Session,
    keys: KeySpace,
    history: Arc<History>,
    ctl: Arc<Control>,
    mut rng: Rng,
) {
    let clients = ctl.noop_clients;
    let avg = (ctl.noop_base as u64 + 10).max(1);
    loop {
        if ctl.stop.load(Ordering::Relaxed) {
            return;
        }
        let acked = history.acked_noop_tasks();
        if acked >= ctl.target_tasks {
            if ctl.nemesis_done.load(Ordering::Relaxed) {
                return;
            }
            tokio::time::sleep(Duration::from_millis(200)).await; // ok: the fault and workload schedule
            continue;
        }
        let tasks = ctl.noop_base + ctl.noop_seq.fetch_add(1, Ordering::Relaxed);
        let start_ms = history.now_ms();
        let r = rpc::call::<_, SubmitReply>(
            &session,
            &keys.jobs_submit(),
            &Submission::Noop { tasks },
            Duration::from_secs(5),
        )
        .await;
        let mut wait = None;
        let outcome = match r {
            Ok(SubmitReply::Accepted { job, .. }) => Outcome::Ok(job.to_string()),
            Ok(SubmitReply::Cached { job, .. }) => Outcome::Ok(job.to_string()),
            Ok(SubmitReply::Refused(r)) => {
                wait = r.retry_after_ms;
                Outcome::Fail(format!("{}: {}", r.code.code(), r.message))
            }
            Err(e) => {
                wait = Some(300);
                Outcome::Info(e.to_string())
            }
        };
        history.record(Op {
            client: name.clone(),
            kind: OpKind::Noop { tasks },
            start_ms,
            end_ms: history.now_ms(),
            outcome,
        });
        let remaining = ctl.target_tasks.saturating_sub(history.acked_noop_tasks()) / avg + 1;
        let pause = ctl.pace(&mut rng, remaining, clients);
        let pause = pause.max(Duration::from_millis(wait.unwrap_or(0).min(5_000)));
        tokio::time::sleep(pause).await; // ok: the fault and workload schedule
    }
}

/// Runs `dnaas submit` for a case: ok with the job id (new or cached), fail on exit 1,
/// info otherwise (connection error, killed after `timeout`).
fn submit_case(dnaas: &Path, endpoint: &str, case: &PlanCase, timeout: Duration) -> Outcome {
    let child = Command::new(dnaas)
        .arg("submit")
        .arg(&case.file)
        .args(case.flags())
        .arg("--compact")
        .arg("--connect")
        .arg(endpoint)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn();
    let child = match child {
        Ok(c) => c,
        Err(e) => return Outcome::Info(format!("cannot start dnaas: {e}")),
    };
    let o = match crate::proc::wait_bounded(child, timeout) {
        Ok(o) => o,
        Err(e) => return Outcome::Info(e),
    };
    let stderr = o.stderr.trim().to_string();
    match o.status.code() {
        Some(0) => {
            let cached = stderr
                .lines()
                .find_map(|l| l.strip_prefix("cached: grasp set of job "))
                .map(|j| j.trim().to_string());
            match cached {
                Some(j) => Outcome::Ok(j),
                None if !o.stdout.trim().is_empty() => Outcome::Ok(o.stdout.trim().to_string()),
                None => Outcome::Info(format!("exit 0 without a job id; stderr: {stderr}")),
            }
        }
        Some(1) => Outcome::Fail(stderr),
        other => Outcome::Info(format!("exit {other:?}: {stderr}")),
    }
}

/// A client of planning jobs (`dnaas submit` processes): takes cases from the shared queue
/// and retries a case (as a new invocation) after a refusal or an unknown outcome.
pub(crate) fn plan_client(
    name: String,
    dnaas: PathBuf,
    endpoint: String,
    cases: Arc<Vec<PlanCase>>,
    history: Arc<History>,
    ctl: Arc<Control>,
    mut rng: Rng,
) {
    let clients = ctl.plan_clients;
    loop {
        let next = ctl.cases.lock().unwrap_or_else(|p| p.into_inner()).pop_front();
        let Some(i) = next else { return };
        let remaining = ctl.cases.lock().unwrap_or_else(|p| p.into_inner()).len() as u64 + 1;
        ctl.sleep_unless_stopped(ctl.pace(&mut rng, remaining, clients));
        for _try in 0..8 {
            if ctl.stop.load(Ordering::Relaxed) {
                return;
            }
            let start_ms = history.now_ms();
            let outcome = submit_case(&dnaas, &endpoint, &cases[i], Duration::from_secs(60));
            let ok = matches!(outcome, Outcome::Ok(_));
            history.record(Op {
                client: name.clone(),
                kind: OpKind::Plan { case: i },
                start_ms,
                end_ms: history.now_ms(),
                outcome,
            });
            if ok {
                break;
            }
            ctl.sleep_unless_stopped(Duration::from_millis(rng.range(300, 1500)));
        }
    }
}
