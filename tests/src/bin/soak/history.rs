//! The history the checker reads: every submit invocation with its outcome (recorded by
//! the clients as it happens), and what the workers saw (parsed from their debug logs
//! after the run: each lease taken and each result reply).
//!
//! Outcomes follow Jepsen: `ok` = acknowledged with a job id; `fail` = a clear refusal
//! (the request certainly did not create a job); `info` = unknown (timeout, connection
//! lost, coordinator killed mid-request): either outcome is correct for it.

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::time::Instant;

/// What a submit asked for.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum OpKind {
    /// A no-op job of this many tasks (unique per invocation: the job's identity).
    Noop { tasks: u32 },
    /// A planning job of workload case `case` (its mesh and params are its identity).
    Plan { case: usize },
}

/// How a submit ended.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Outcome {
    /// Acknowledged with this job id.
    Ok(String),
    /// Refused with a reason.
    Fail(String),
    /// Unknown.
    Info(String),
}

/// One submit invocation.
#[derive(Debug, Clone)]
pub(crate) struct Op {
    pub(crate) client: String,
    pub(crate) kind: OpKind,
    /// Milliseconds since the soak started, at invocation and at completion.
    pub(crate) start_ms: u64,
    pub(crate) end_ms: u64,
    pub(crate) outcome: Outcome,
}

/// The clients' shared history.
pub(crate) struct History {
    origin: Instant,
    ops: Mutex<Vec<Op>>,
}

impl History {
    pub(crate) fn new(origin: Instant) -> History {
        History { origin, ops: Mutex::new(Vec::new()) }
    }

    pub(crate) fn now_ms(&self) -> u64 {
        self.origin.elapsed().as_millis() as u64
    }

    pub(crate) fn record(&self, op: Op) {
        self.ops.lock().unwrap_or_else(|p| p.into_inner()).push(op);
    }

    pub(crate) fn ops(&self) -> Vec<Op> {
        self.ops.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    /// Tasks of acknowledged no-op jobs so far.
    pub(crate) fn acked_noop_tasks(&self) -> u64 {
        self.ops
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .iter()
            .filter_map(|o| match (&o.kind, &o.outcome) {
                (OpKind::Noop { tasks }, Outcome::Ok(_)) => Some(*tasks as u64),
                _ => None,
            })
            .sum()
    }
}

/// One line per invocation: `client start..end kind outcome`.
pub(crate) fn dump(ops: &[Op]) -> String {
    let mut out = String::new();
    for o in ops {
        out.push_str(&format!(
            "{} {}..{} ms {:?} {:?}\n",
            o.client, o.start_ms, o.end_ms, o.kind, o.outcome
        ));
    }
    out
}

/// A task as the worker logs name it: `stage/job/chunk`.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub(crate) struct TaskKey {
    pub(crate) job: String,
    pub(crate) stage: String,
    pub(crate) chunk: u32,
}

impl TaskKey {
    fn parse(s: &str) -> Option<TaskKey> {
        let mut it = s.splitn(3, '/');
        let stage = it.next()?.to_string();
        let job = it.next()?.to_string();
        let chunk = it.next()?.parse().ok()?;
        Some(TaskKey { job, stage, chunk })
    }
}

/// What one result delivery was answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ResultReply {
    Accepted,
    Duplicate,
    Stale,
    Unknown,
}

/// Everything the workers' logs say about one task.
#[derive(Debug, Default, Clone)]
pub(crate) struct TaskLog {
    /// Attempt numbers of every lease taken (any worker, in log order per worker).
    pub(crate) leases: Vec<u32>,
    /// `(attempt, reply)` of every answered result delivery.
    pub(crate) replies: Vec<(u32, ResultReply)>,
}

impl TaskLog {
    /// The earliest attempt whose result a worker was told is recorded (`Accepted`, or
    /// `Duplicate`, which says the same result is already there).
    pub(crate) fn acked_attempt(&self) -> Option<u32> {
        self.replies
            .iter()
            .filter(|(_, r)| matches!(r, ResultReply::Accepted | ResultReply::Duplicate))
            .map(|(a, _)| *a)
            .min()
    }
}

/// The workers' view: every task seen, by key.
#[derive(Debug, Default)]
pub(crate) struct WorkerView {
    pub(crate) tasks: BTreeMap<TaskKey, TaskLog>,
    /// Log lines that named a lease or reply but did not parse (should be 0).
    pub(crate) unparsed: usize,
}

fn field<'a>(line: &'a str, name: &str) -> Option<&'a str> {
    let at = line.find(name)? + name.len();
    let rest = &line[at..];
    let end = rest.find([' ', '}', ',']).unwrap_or(rest.len());
    Some(&rest[..end])
}

impl WorkerView {
    /// Adds the lines of one worker log (tracing's default format: the `task` span's
    /// fields `task=` and `attempt=` come first on the line).
    pub(crate) fn add_log(&mut self, text: &str) {
        for line in text.lines() {
            let kind = if line.contains("worker::run: leased") {
                None
            } else if line.contains("worker::run: result acknowledged") {
                Some(ResultReply::Accepted)
            } else if line.contains("worker::run: result not used") {
                match field(line, "reply=") {
                    Some("Duplicate") => Some(ResultReply::Duplicate),
                    Some("Stale") => Some(ResultReply::Stale),
                    Some("Unknown") => Some(ResultReply::Unknown),
                    _ => {
                        self.unparsed += 1;
                        continue;
                    }
                }
            } else {
                continue;
            };
            let task = field(line, "task=").and_then(TaskKey::parse);
            let attempt = field(line, "attempt=").and_then(|a| a.parse::<u32>().ok());
            let (Some(task), Some(attempt)) = (task, attempt) else {
                self.unparsed += 1;
                continue;
            };
            let log = self.tasks.entry(task).or_default();
            match kind {
                None => log.leases.push(attempt),
                Some(r) => log.replies.push((attempt, r)),
            }
        }
    }

    /// Job ids that any worker saw a task of.
    pub(crate) fn jobs(&self) -> BTreeMap<String, u32> {
        let mut out: BTreeMap<String, u32> = BTreeMap::new();
        for k in self.tasks.keys() {
            let n = out.entry(k.job.clone()).or_default();
            *n = (*n).max(k.chunk + 1);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_worker_debug_lines() {
        let log = "\
2026-12-15T20:41:45.123456Z DEBUG task{task=noop/j1-2-3/7 attempt=65537}: worker::run: leased lease_ms=2000
2026-12-15T20:41:45.223456Z DEBUG task{task=noop/j1-2-3/7 attempt=65537}: worker::run: result acknowledged task=noop/j1-2-3/7 attempt=65537
2026-12-15T20:41:46.123456Z  INFO task{task=sample-0/j1-2-3/0 attempt=131073}: worker::run: result not used task=sample-0/j1-2-3/0 attempt=131073 reply=Duplicate
2026-12-15T20:41:46.123456Z  INFO worker::run: worker started worker=w0 slots=4
";
        let mut v = WorkerView::default();
        v.add_log(log);
        assert_eq!(v.unparsed, 0);
        let k = TaskKey { job: "j1-2-3".into(), stage: "noop".into(), chunk: 7 };
        assert_eq!(v.tasks[&k].leases, vec![65537]);
        assert_eq!(v.tasks[&k].acked_attempt(), Some(65537));
        let s = TaskKey { job: "j1-2-3".into(), stage: "sample-0".into(), chunk: 0 };
        assert_eq!(v.tasks[&s].replies, vec![(131073, ResultReply::Duplicate)]);
        assert_eq!(v.jobs()["j1-2-3"], 8);
    }
}
