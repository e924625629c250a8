//! The checker, in the style of Jepsen's `total-queue`: it reads the clients' history, the
//! workers' view and the drained coordinator's final answers, and counts.
//!
//! Definitions (a job's *identity* is its no-op task count, unique per invocation, or its
//! planning case's (mesh hash, params hash)):
//! - **acknowledged submission lost**: an `ok` job id the coordinator no longer knows.
//! - **job never finished**: an `ok` job that is not `done` after the drain.
//! - **acknowledged result lost**: a task whose result a worker was told is recorded
//!   (`Accepted`, or `Duplicate` for the same attempt) at attempt `a`, and that was later
//!   leased again with an attempt `b > a` (attempts grow with every lease and every
//!   coordinator epoch, so `b` was granted after `a`'s result was accepted: the accepted
//!   result was forgotten and recomputed), or whose job did not end `done` (the result is
//!   missing from the merge).
//! - **grasp set differing from plan --local**: a `done` planning job whose stored set,
//!   without its timings, is not byte-for-byte the JSON of `dnaas plan --local` on the
//!   same file and flags.
//! - **ghost**: a job whose identity belongs only to refused (`fail`) invocations (and to
//!   no `info` one): a refused submission that ran anyway.
//! - **unexpected**: a job no invocation can account for.
//! - counted, not failures: **recovered** (jobs of `info` invocations), **re-executed
//!   tasks** (leased more than once), **stale** and **duplicate** result replies.

use std::collections::{BTreeMap, BTreeSet};

use protocol::msg::{JobState, JobStatus};

use crate::history::{Op, OpKind, Outcome, ResultReply, WorkerView};

/// What the drained coordinator says of a job.
#[derive(Debug, Clone)]
pub(crate) enum Final {
    /// It does not know the job.
    Unknown,
    /// Its status.
    Status(Box<JobStatus>),
    /// No answer (after retries).
    NoAnswer(String),
}

/// The expected result of a planning case.
#[derive(Debug, Clone)]
pub(crate) struct Expected {
    pub(crate) mesh_hash: String,
    pub(crate) params_hash: String,
    /// Canonical JSON bytes of `plan --local`'s set, without timings.
    pub(crate) bytes: Vec<u8>,
}

/// Everything the checker reads.
pub(crate) struct Inputs<'a> {
    pub(crate) ops: &'a [Op],
    pub(crate) view: &'a WorkerView,
    pub(crate) finals: &'a BTreeMap<String, Final>,
    pub(crate) expected: &'a [Expected],
    /// Canonical bytes of each `done` planning job's stored set (or why it was unreadable).
    pub(crate) sets: &'a BTreeMap<String, Result<Vec<u8>, String>>,
}

/// The counts (each failure list holds one line per case, for the report).
#[derive(Debug, Default)]
pub(crate) struct Verdict {
    pub(crate) invocations: usize,
    pub(crate) ok: usize,
    pub(crate) fail: usize,
    pub(crate) info: usize,
    pub(crate) acked_jobs: usize,
    pub(crate) plan_jobs_done: usize,
    pub(crate) tasks_done: u64,
    pub(crate) results_acked: usize,
    pub(crate) lost_submissions: Vec<String>,
    pub(crate) unfinished: Vec<String>,
    pub(crate) lost_results: Vec<String>,
    pub(crate) wrong_sets: Vec<String>,
    pub(crate) ghosts: Vec<String>,
    pub(crate) unexpected: Vec<String>,
    pub(crate) recovered: usize,
    pub(crate) re_executed: usize,
    pub(crate) stale_replies: usize,
    pub(crate) duplicate_replies: usize,
}

impl Verdict {
    /// No loss, no wrong answer, no ghost.
    pub(crate) fn valid(&self) -> bool {
        self.lost_submissions.is_empty()
            && self.unfinished.is_empty()
            && self.lost_results.is_empty()
            && self.wrong_sets.is_empty()
            && self.ghosts.is_empty()
            && self.unexpected.is_empty()
    }
}

#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
enum Identity {
    Noop(u32),
    Plan(usize),
}

fn identity(job: &str, f: &Final, inp: &Inputs<'_>) -> Option<Identity> {
    if let Final::Status(st) = f {
        let zero = st.mesh_hash.0 == [0; 32];
        if !zero {
            let (m, p) = (st.mesh_hash.to_string(), st.params_hash.to_string());
            return inp
                .expected
                .iter()
                .position(|e| e.mesh_hash == m && e.params_hash == p)
                .map(Identity::Plan);
        }
        if let Some(n) = st.progress.iter().find(|p| p.stage == "noop").map(|p| p.total)
            && n > 0
        {
            return Some(Identity::Noop(n));
        }
    }
    inp.view.jobs().get(job).map(|n| Identity::Noop(*n))
}

fn op_identity(op: &Op) -> Identity {
    match op.kind {
        OpKind::Noop { tasks } => Identity::Noop(tasks),
        OpKind::Plan { case } => Identity::Plan(case),
    }
}

fn state_of(f: Option<&Final>) -> String {
    match f {
        None => "never queried".into(),
        Some(Final::Unknown) => "unknown to the coordinator".into(),
        Some(Final::NoAnswer(e)) => format!("no answer: {e}"),
        Some(Final::Status(s)) => match &s.error {
            Some(e) => format!("{} ({e})", s.state.name()),
            None => s.state.name().to_string(),
        },
    }
}

fn is_done(f: Option<&Final>) -> bool {
    matches!(f, Some(Final::Status(s)) if s.state == JobState::Done)
}

/// Runs the checker.
pub(crate) fn check(inp: &Inputs<'_>) -> Verdict {
    let mut v = Verdict { invocations: inp.ops.len(), ..Verdict::default() };
    let mut acked: BTreeSet<&str> = BTreeSet::new();
    for op in inp.ops {
        match &op.outcome {
            Outcome::Ok(j) => {
                v.ok += 1;
                acked.insert(j);
            }
            Outcome::Fail(_) => v.fail += 1,
            Outcome::Info(_) => v.info += 1,
        }
    }
    v.acked_jobs = acked.len();
    for job in &acked {
        match inp.finals.get(*job) {
            Some(Final::Unknown) => {
                v.lost_submissions.push(format!("{job}: acknowledged, now unknown"))
            }
            f if !is_done(f) => v.unfinished.push(format!("{job}: {}", state_of(f))),
            _ => {}
        }
    }
    // Jobs nobody was given: recovered, ghosts or unexpected.
    for (job, f) in inp.finals {
        if acked.contains(job.as_str()) || matches!(f, Final::Unknown) {
            continue;
        }
        let Some(id) = identity(job, f, inp) else {
            v.unexpected
                .push(format!("{job}: no invocation has its identity ({})", state_of(Some(f))));
            continue;
        };
        let ops: Vec<&Op> = inp.ops.iter().filter(|o| op_identity(o) == id).collect();
        if ops.iter().any(|o| matches!(o.outcome, Outcome::Info(_))) {
            v.recovered += 1;
        } else if let Some(o) = ops.iter().find(|o| matches!(o.outcome, Outcome::Fail(_))) {
            let why = match &o.outcome {
                Outcome::Fail(w) => w.as_str(),
                _ => "",
            };
            v.ghosts.push(format!(
                "{job} ({id:?}, {}): its submission by {} at t={} ms was refused: {why}",
                state_of(Some(f)),
                o.client,
                o.start_ms
            ));
        } else {
            v.unexpected.push(format!("{job} ({id:?}): every invocation of it got another job id"));
        }
    }
    // Results.
    for (task, log) in &inp.view.tasks {
        v.stale_replies += log.replies.iter().filter(|r| r.1 == ResultReply::Stale).count();
        v.duplicate_replies += log.replies.iter().filter(|r| r.1 == ResultReply::Duplicate).count();
        let distinct: BTreeSet<u32> = log.leases.iter().copied().collect();
        if distinct.len() > 1 {
            v.re_executed += 1;
        }
        let Some(a) = log.acked_attempt() else { continue };
        v.results_acked += 1;
        let name = format!("{}/{}/{}", task.stage, task.job, task.chunk);
        if let Some(b) = distinct.iter().find(|b| **b > a) {
            v.lost_results.push(format!(
                "{name}: acknowledged at attempt {a:#x}, leased again as attempt {b:#x}"
            ));
        } else if !is_done(inp.finals.get(&task.job)) {
            v.lost_results.push(format!(
                "{name}: acknowledged at attempt {a:#x}, but its job is {}",
                state_of(inp.finals.get(&task.job))
            ));
        }
    }
    // Finished work and grasp sets.
    let per_job = inp.view.jobs();
    for (job, f) in inp.finals {
        if !is_done(Some(f)) {
            continue;
        }
        match identity(job, f, inp) {
            Some(Identity::Noop(n)) => v.tasks_done += n as u64,
            Some(Identity::Plan(case)) => {
                v.plan_jobs_done += 1;
                v.tasks_done += inp.view.tasks.keys().filter(|k| &k.job == job).count() as u64;
                match inp.sets.get(job) {
                    Some(Ok(b)) if *b == inp.expected[case].bytes => {}
                    Some(Ok(_)) => v.wrong_sets.push(format!(
                        "{job} (case {case}): the stored grasp set differs from plan --local"
                    )),
                    Some(Err(e)) => {
                        v.wrong_sets.push(format!("{job} (case {case}): unreadable: {e}"))
                    }
                    None => v.wrong_sets.push(format!("{job} (case {case}): not fetched")),
                }
            }
            None => {
                // A done job of no known identity is reported above as unexpected (when
                // nobody was given it); an acknowledged one still counts its tasks.
                v.tasks_done += per_job.get(job).copied().unwrap_or(0) as u64;
            }
        }
    }
    v
}

/// The report table (Markdown).
pub(crate) fn table(v: &Verdict) -> String {
    let mut t = String::new();
    let mut row = |what: &str, n: String, rule: &str| {
        t.push_str(&format!("| {what} | {n} | {rule} |\n"));
    };
    row("submit invocations", v.invocations.to_string(), "");
    row("  ok (acknowledged with a job id)", v.ok.to_string(), "");
    row("  fail (clear refusal)", v.fail.to_string(), "");
    row("  info (outcome unknown)", v.info.to_string(), "");
    row("acknowledged jobs", v.acked_jobs.to_string(), "");
    row("tasks of finished jobs", v.tasks_done.to_string(), "");
    row("results acknowledged to workers", v.results_acked.to_string(), "");
    row("planning jobs done (sets compared)", v.plan_jobs_done.to_string(), "");
    row("**acknowledged submissions lost**", v.lost_submissions.len().to_string(), "must be 0");
    row("**acknowledged results lost**", v.lost_results.len().to_string(), "must be 0");
    row("**jobs never finished**", v.unfinished.len().to_string(), "must be 0");
    row("**grasp sets differing from plan --local**", v.wrong_sets.len().to_string(), "must be 0");
    row("**ghosts (refused, ran anyway)**", v.ghosts.len().to_string(), "must be 0");
    row("**unexpected jobs**", v.unexpected.len().to_string(), "must be 0");
    row("recovered (unknown outcome, ran)", v.recovered.to_string(), "counted");
    row("duplicates: tasks leased more than once", v.re_executed.to_string(), "counted");
    row("duplicates: stale result replies", v.stale_replies.to_string(), "counted");
    row("duplicates: duplicate result replies", v.duplicate_replies.to_string(), "counted");
    format!("| check | count | rule |\n|---|---:|---|\n{t}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use planner::mesh::MeshHash;
    use protocol::msg::StageProgress;
    use protocol::{JobId, ParamsHash};

    fn noop_status(job: &str, tasks: u32, state: JobState) -> Final {
        Final::Status(Box::new(JobStatus {
            job: JobId::new(job).unwrap(),
            state,
            progress: vec![StageProgress { stage: "noop".into(), done: tasks, total: tasks }],
            error: None,
            mesh_hash: MeshHash([0; 32]),
            params_hash: ParamsHash::zero(),
            created_ms: 0,
        }))
    }

    fn op(kind: OpKind, outcome: Outcome) -> Op {
        Op { client: "c".into(), kind, start_ms: 0, end_ms: 1, outcome }
    }

    #[test]
    fn a_clean_history_passes_and_each_kind_of_loss_is_counted() {
        let ops = vec![
            op(OpKind::Noop { tasks: 2 }, Outcome::Ok("ja".into())),
            op(OpKind::Noop { tasks: 3 }, Outcome::Fail("queue_full".into())),
            op(OpKind::Noop { tasks: 4 }, Outcome::Info("timeout".into())),
        ];
        let mut view = WorkerView::default();
        view.add_log(
            "x DEBUG task{task=noop/ja/0 attempt=65537}: worker::run: leased\n\
             x DEBUG task{task=noop/ja/0 attempt=65537}: worker::run: result acknowledged\n\
             x DEBUG task{task=noop/ja/1 attempt=65537}: worker::run: leased\n\
             x DEBUG task{task=noop/ja/1 attempt=65537}: worker::run: result acknowledged\n\
             x DEBUG task{task=noop/jc/0 attempt=65537}: worker::run: leased\n",
        );
        let mut finals = BTreeMap::new();
        finals.insert("ja".to_string(), noop_status("ja", 2, JobState::Done));
        finals.insert("jc".to_string(), noop_status("jc", 4, JobState::Done));
        let sets = BTreeMap::new();
        let inp = Inputs { ops: &ops, view: &view, finals: &finals, expected: &[], sets: &sets };
        let v = check(&inp);
        assert!(v.valid(), "{v:?}");
        assert_eq!((v.ok, v.fail, v.info, v.recovered, v.results_acked), (1, 1, 1, 1, 2));
        assert_eq!(v.tasks_done, 6);

        // The refused invocation's job exists: a ghost.
        finals.insert("jb".to_string(), noop_status("jb", 3, JobState::Running));
        // An acknowledged result re-leased after a restart (epoch 2).
        view.add_log("x DEBUG task{task=noop/ja/1 attempt=131073}: worker::run: leased\n");
        let inp = Inputs { ops: &ops, view: &view, finals: &finals, expected: &[], sets: &sets };
        let v = check(&inp);
        assert_eq!(v.ghosts.len(), 1, "{v:?}");
        assert_eq!(v.lost_results.len(), 1, "{v:?}");
        assert_eq!(v.re_executed, 1);

        // The acknowledged job is forgotten.
        finals.insert("ja".to_string(), Final::Unknown);
        let inp = Inputs { ops: &ops, view: &view, finals: &finals, expected: &[], sets: &sets };
        let v = check(&inp);
        assert_eq!(v.lost_submissions.len(), 1);
        assert!(!v.valid());
    }
}
