//! The scheduling engine: a pure state machine (events in, commands out) that owns every
//! job, task, lease and worker of the coordinator. It reads no clock (every event carries
//! `now`), does no I/O and never blocks, so it is tested without Zenoh or sled
//! (`engine/tests.rs`), and the actor thread (`actor.rs`) only moves bytes.
//!
//! The queue (DESIGN.md §4): tasks wait in a FIFO; a claim takes up to its free slots or
//! parks until work arrives or its long-poll deadline passes; a lease carries an attempt
//! number (fencing token: epoch in the high 16 bits, lease count in the low 16); a result
//! is accepted only from the current attempt; expired leases and failed attempts are
//! retried with exponential backoff up to `max_attempts`; a non-retryable failure fails the
//! job at once.
//!
//! Stored results: every accepted result is persisted in the form its job's pipeline
//! reports (`job::Stored`: a merged sample chunk only as its kept candidates), before any
//! command that follows from it, since writing a job's terminal record deletes its
//! results. A restart replays them (`on_recover`) in key order.
//!
//! Bounded state: at most `max_active_jobs` jobs queued or running; finished jobs leave the
//! engine after `finished_retention_ms` or beyond `max_finished_jobs` (their records stay in
//! the store); leases are indexed per worker; parked claims and remembered workers are
//! capped. Every handler below is one event.

mod job;
mod metrics;
mod stage;
#[cfg(test)]
mod tests;
mod types;

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use protocol::msg::{
    ClaimReply, CompleteReply, CompleteRequest, JobEvent, JobList, JobState, JobStatus, Lease,
    Refusal, Refused, RenewReply, RenewRequest, ResultAck, StatusReply, SubmitReply, TaskOutcome,
    TaskOutput, TaskResult, TaskSpec, WorkerInfo, WorkerList,
};
use protocol::{JobId, ParamsHash, TaskId, TaskStage, WorkerId};

use job::{Next, Pipeline};
pub use metrics::{Counters, EngineMetrics};
pub use stage::Stage;
pub use types::{Command, EngineConfig, Event, JobKind, JobRecord, Reply, Token, decode_job};

/// How many jobs `list` returns, newest first.
pub const LIST_LEN: usize = 200;

/// Where a lease's expiry sits in the deadline index.
type DeadlineKey = (u64, u64);

#[derive(Debug, Clone, PartialEq)]
enum TaskState {
    Ready,
    Delayed { until: u64 },
    Leased { worker: WorkerId, attempt: u32, deadline: DeadlineKey },
    Done,
}

#[derive(Debug, Clone)]
struct Task {
    spec: TaskSpec,
    state: TaskState,
    leases: u32,
    failures: u32,
    /// The attempt whose result was accepted (a repeat of it is a duplicate, any other
    /// attempt's result is stale).
    done_attempt: Option<u32>,
}

#[derive(Debug)]
struct Job {
    record: JobRecord,
    pipeline: Pipeline,
    tasks: BTreeMap<(TaskStage, u32), Task>,
    /// Submission order (the list's order).
    seq: u64,
    /// Engine time of submission (or of recovery).
    started: u64,
    /// Engine time at which each stage's last result arrived.
    stage_done: BTreeMap<Stage, u64>,
    /// The job's tracing span: the engine's lines about the job are logged in it.
    span: tracing::Span,
}

#[derive(Debug, Default, Clone)]
struct Worker {
    alive: bool,
    capacity: u32,
    completed: u64,
    /// Its current leases (the per-worker index).
    leases: BTreeSet<TaskId>,
}

#[derive(Debug)]
struct ParkedClaim {
    token: Token,
    worker: WorkerId,
    slots: u32,
    wait_until: u64,
}

/// The coordinator's brain. See the module docs.
#[derive(Debug)]
pub struct Engine {
    cfg: EngineConfig,
    epoch: u32,
    jobs: BTreeMap<JobId, Job>,
    /// Jobs in memory by submission order.
    order: BTreeMap<u64, JobId>,
    /// Finished jobs in memory, in the order they finished: `(engine time, job)`.
    finished: VecDeque<(u64, JobId)>,
    ready: VecDeque<TaskId>,
    delayed: BTreeMap<(u64, u64), TaskId>,
    deadlines: BTreeMap<DeadlineKey, (TaskId, u32)>,
    parked: VecDeque<ParkedClaim>,
    workers: BTreeMap<WorkerId, Worker>,
    seq: u64,
    out: Vec<Command>,
    counters: Counters,
}

fn key(t: &TaskId) -> (TaskStage, u32) {
    (t.stage, t.chunk)
}

fn refused(code: Refusal, message: impl Into<String>) -> Refused {
    Refused { code, message: message.into(), retry_after_ms: None }
}

fn unknown_job(job: &JobId) -> StatusReply {
    StatusReply::Refused(refused(Refusal::UnknownJob, format!("no job {job}")))
}

impl Engine {
    /// A new engine; `epoch` must grow across coordinator restarts (it fences stale leases).
    pub fn new(cfg: EngineConfig, epoch: u32) -> Engine {
        Engine {
            cfg,
            epoch,
            jobs: BTreeMap::new(),
            order: BTreeMap::new(),
            finished: VecDeque::new(),
            ready: VecDeque::new(),
            delayed: BTreeMap::new(),
            deadlines: BTreeMap::new(),
            parked: VecDeque::new(),
            workers: BTreeMap::new(),
            seq: 0,
            out: Vec::new(),
            counters: Counters::default(),
        }
    }

    /// Commands emitted since the last call, in order.
    pub fn take_commands(&mut self) -> Vec<Command> {
        std::mem::take(&mut self.out)
    }

    /// Jobs queued or running.
    pub fn active_jobs(&self) -> usize {
        self.jobs.len() - self.finished.len()
    }

    /// Jobs held in memory (active and recently finished).
    pub fn jobs_in_memory(&self) -> usize {
        self.jobs.len()
    }

    /// The earliest time at which [`Engine::tick`] has something to do.
    pub fn next_wakeup(&self) -> Option<u64> {
        let a = self.delayed.keys().next().map(|k| k.0);
        let b = self.deadlines.keys().next().map(|k| k.0);
        let c = self.parked.iter().map(|p| p.wait_until).min();
        let d = self.finished.front().map(|(t, _)| t + self.cfg.finished_retention_ms);
        [a, b, c, d].into_iter().flatten().min()
    }

    fn next_seq(&mut self) -> u64 {
        self.seq += 1;
        self.seq
    }

    fn reply(&mut self, token: Token, reply: Reply) {
        self.out.push(Command::Reply { token, reply });
    }

    /// Handles one event at time `now` (ms; any monotonic origin shared by all events).
    pub fn handle(&mut self, now: u64, event: Event) {
        match event {
            Event::Submit { token, record } => self.on_submit(now, token, record),
            Event::Claim { token, worker, slots, capacity, wait_until } => {
                self.on_claim(now, token, worker, slots, capacity, wait_until)
            }
            Event::Renew { token, req } => self.on_renew(now, token, req),
            Event::Complete { token, req } => self.on_complete(now, token, *req),
            Event::Cancel { token, job } => self.on_cancel(now, token, job),
            Event::Status { token, job } => self.on_status(token, job),
            Event::List { token } => self.on_list(token),
            Event::Workers { token } => self.on_workers(token),
            Event::WorkerUp(w) => self.on_worker_up(w),
            Event::WorkerDown(w) => self.on_worker_down(now, w),
            Event::Recover { record, results } => self.on_recover(now, record, results),
            Event::RecoverFailed { record, reason } => self.on_recover_failed(now, record, reason),
        }
        self.serve_parked(now);
        self.evict_finished(now);
    }

    /// Expires leases, releases backoffs, answers long-polls whose time has come and lets
    /// finished jobs past their retention leave.
    pub fn tick(&mut self, now: u64) {
        while let Some((&(t, s), _)) = self.delayed.iter().next() {
            if t > now {
                break;
            }
            let Some(task) = self.delayed.remove(&(t, s)) else { break };
            if let Some(entry) = self.task_mut(&task)
                && matches!(entry.state, TaskState::Delayed { until } if until <= now)
            {
                entry.state = TaskState::Ready;
                self.ready.push_back(task);
            }
        }
        while let Some((&k, _)) = self.deadlines.iter().next() {
            if k.0 > now {
                break;
            }
            let Some((task, attempt)) = self.deadlines.remove(&k) else { break };
            let expired = matches!(self.task(&task).map(|e| &e.state), Some(TaskState::Leased { attempt: a, deadline, .. }) if *a == attempt && *deadline == k);
            if expired {
                let span = self.jobs.get(&task.job).map(|j| j.span.clone());
                let _in_job = span.as_ref().map(|s| s.enter());
                tracing::warn!(task = %task, attempt, "lease expired");
                self.counters.tasks_expired += 1;
                self.fail_attempt(
                    now,
                    &task,
                    "lease expired (worker lost or too slow)".into(),
                    true,
                );
            }
        }
        self.serve_parked(now);
        while let Some(p) = self.parked.front() {
            if p.wait_until > now {
                break;
            }
            let Some(p) = self.parked.pop_front() else { break };
            self.reply(p.token, Reply::Claim(ClaimReply { leases: Vec::new() }));
        }
        self.evict_finished(now);
    }

    fn on_submit(&mut self, now: u64, token: Token, record: JobRecord) {
        let reply = self.submit(now, record);
        self.reply(token, Reply::Submit(reply));
    }

    fn on_claim(
        &mut self,
        now: u64,
        token: Token,
        worker: WorkerId,
        slots: u32,
        capacity: u32,
        wait_until: u64,
    ) {
        let w = self.workers.entry(worker.clone()).or_default();
        w.alive = true;
        w.capacity = capacity;
        let slots = slots.min(protocol::msg::MAX_LEASES_PER_CLAIM);
        let leases = self.lease(now, &worker, slots);
        if leases.is_empty() && wait_until > now && self.parked.len() < self.cfg.max_parked_claims {
            self.parked.push_back(ParkedClaim { token, worker, slots, wait_until });
        } else {
            self.reply(token, Reply::Claim(ClaimReply { leases }));
        }
    }

    fn on_renew(&mut self, now: u64, token: Token, req: RenewRequest) {
        let valid = req
            .leases
            .iter()
            .map(|(t, attempt)| self.renew_one(now, &req.worker, t, *attempt))
            .collect();
        self.reply(token, Reply::Renew(RenewReply { valid }));
    }

    fn on_complete(&mut self, now: u64, token: Token, req: CompleteRequest) {
        let CompleteRequest { worker, results } = req;
        let acks = results.into_iter().map(|r| self.complete(now, &worker, r)).collect();
        self.reply(token, Reply::Complete(CompleteReply { acks }));
    }

    fn on_cancel(&mut self, now: u64, token: Token, job: JobId) {
        let reply = match self.jobs.get_mut(&job) {
            None => unknown_job(&job),
            Some(j) => {
                if !j.record.state.is_terminal() {
                    j.record.state = JobState::Cancelled;
                    j.record.error = Some("cancelled by a user".into());
                    self.end_job(now, &job);
                    self.out
                        .push(Command::Publish { job: job.clone(), event: JobEvent::Cancelled });
                }
                StatusReply::Status(self.status_of(&job))
            }
        };
        self.reply(token, Reply::Status(reply));
    }

    fn on_status(&mut self, token: Token, job: JobId) {
        let reply = if self.jobs.contains_key(&job) {
            StatusReply::Status(self.status_of(&job))
        } else {
            unknown_job(&job)
        };
        self.reply(token, Reply::Status(reply));
    }

    fn on_list(&mut self, token: Token) {
        let jobs = self.order.values().rev().take(LIST_LEN).map(|j| self.status_of(j)).collect();
        self.reply(token, Reply::List(JobList { jobs }));
    }

    fn on_workers(&mut self, token: Token) {
        let workers = self.worker_infos();
        self.reply(token, Reply::Workers(WorkerList { workers }));
    }

    /// The workers this engine knows, as `workers` reports them.
    pub(crate) fn worker_infos(&self) -> Vec<WorkerInfo> {
        self.workers
            .iter()
            .map(|(id, w)| WorkerInfo {
                worker: id.clone(),
                alive: w.alive,
                slots: w.capacity,
                busy: w.leases.len() as u32,
                completed: w.completed,
            })
            .collect()
    }

    fn on_worker_up(&mut self, worker: WorkerId) {
        self.workers.entry(worker).or_default().alive = true;
        self.forget_departed_workers();
    }

    fn on_worker_down(&mut self, now: u64, worker: WorkerId) {
        let Some(w) = self.workers.get_mut(&worker) else {
            tracing::info!(worker = %worker, "worker left");
            return;
        };
        w.alive = false;
        let grace = now + self.cfg.worker_grace_ms;
        let held: Vec<TaskId> = w.leases.iter().cloned().collect();
        // A worker that drained before leaving holds nothing: that is a clean departure.
        if held.is_empty() {
            tracing::info!(worker = %worker, "worker left");
        } else {
            tracing::warn!(worker = %worker, leases = held.len(),
                "worker left holding leases (they expire after the grace period)");
        }
        for t in held {
            let seq = self.next_seq();
            let moved = match self.task_mut(&t).map(|e| &mut e.state) {
                Some(TaskState::Leased { attempt, deadline, .. }) if deadline.0 > grace => {
                    Some((std::mem::replace(deadline, (grace, seq)), *attempt))
                }
                _ => None,
            };
            if let Some((old, a)) = moved {
                self.deadlines.remove(&old);
                self.deadlines.insert((grace, seq), (t, a));
            }
        }
        self.forget_departed_workers();
    }

    fn on_recover(&mut self, now: u64, record: JobRecord, mut results: Vec<(TaskId, TaskOutput)>) {
        if self.jobs.contains_key(&record.id) {
            return;
        }
        let terminal = record.state.is_terminal();
        let id = record.id.clone();
        let mut record = record;
        if !terminal {
            record.state = JobState::Queued;
        }
        if terminal {
            // Kept for status queries until its retention ends; no tasks to run.
            let pipeline = Pipeline::new(record.kind.clone(), self.cfg.chunking);
            self.insert(now, record, pipeline);
            self.finished.push_back((now, id));
            return;
        }
        self.insert_job(now, record);
        results.sort_by_key(|a| key(&a.0));
        let stored: BTreeMap<TaskId, TaskOutput> = results.iter().cloned().collect();
        let before = self.out.len();
        for (task, output) in results {
            let exists = self.task(&task).is_some_and(|t| t.state != TaskState::Done);
            if exists {
                let _ = self.accept_output(now, &task, output);
            }
        }
        // Replayed results are already durable: keep what finishing the job produced and the
        // stored forms that replay changed (raw chunks merged now, compacted).
        let cmds: Vec<Command> = self
            .out
            .drain(before..)
            .filter(|c| match c {
                Command::Publish { event: JobEvent::Progress(_), .. } => false,
                Command::PersistResult { task, output } => stored.get(task) != Some(output),
                _ => true,
            })
            .collect();
        self.out.extend(cmds);
    }

    fn on_recover_failed(&mut self, now: u64, record: JobRecord, reason: String) {
        if self.jobs.contains_key(&record.id) || record.state.is_terminal() {
            return;
        }
        let id = record.id.clone();
        self.insert_job(now, record);
        self.fail_job(now, &id, reason);
    }

    fn task(&self, t: &TaskId) -> Option<&Task> {
        self.jobs.get(&t.job)?.tasks.get(&key(t))
    }

    fn task_mut(&mut self, t: &TaskId) -> Option<&mut Task> {
        self.jobs.get_mut(&t.job)?.tasks.get_mut(&key(t))
    }

    fn status_of(&self, job: &JobId) -> JobStatus {
        let j = &self.jobs[job];
        let mut status = status_of_record(&j.record);
        if status.progress.is_empty() {
            status.progress = j.pipeline.progress();
        }
        status
    }

    fn submit(&mut self, now: u64, record: JobRecord) -> SubmitReply {
        if self.jobs.contains_key(&record.id) {
            let r = refused(Refusal::BadRequest, format!("job {} exists", record.id));
            return SubmitReply::Refused(r);
        }
        if self.active_jobs() >= self.cfg.max_active_jobs {
            return SubmitReply::Refused(Refused {
                code: Refusal::QueueFull,
                message: format!(
                    "the queue is full ({} jobs queued or running): retry later",
                    self.cfg.max_active_jobs
                ),
                retry_after_ms: Some(self.cfg.retry_after_ms),
            });
        }
        let (mesh_hash, params_hash, warnings) = match &record.kind {
            JobKind::Plan { mesh, params_hash, .. } => {
                (mesh.hash, params_hash.clone(), mesh.warnings.clone())
            }
            JobKind::Noop { .. } => {
                (planner::mesh::MeshHash([0; 32]), ParamsHash::zero(), Vec::new())
            }
        };
        let job = record.id.clone();
        self.out.push(Command::PersistJob(record.clone()));
        self.insert_job(now, record);
        self.counters.jobs_submitted += 1;
        SubmitReply::Accepted { job, mesh_hash, params_hash, warnings }
    }

    fn insert(&mut self, now: u64, record: JobRecord, pipeline: Pipeline) {
        let seq = self.next_seq();
        let id = record.id.clone();
        self.order.insert(seq, id.clone());
        let span = tracing::info_span!(parent: None, "job", job = %id);
        self.jobs.insert(
            id,
            Job {
                span,
                record,
                pipeline,
                tasks: BTreeMap::new(),
                seq,
                started: now,
                stage_done: BTreeMap::new(),
            },
        );
    }

    fn insert_job(&mut self, now: u64, record: JobRecord) {
        let mut pipeline = Pipeline::new(record.kind.clone(), self.cfg.chunking);
        let first = pipeline.start();
        let id = record.id.clone();
        self.insert(now, record, pipeline);
        self.add_tasks(&id, first);
    }

    fn add_tasks(&mut self, job: &JobId, tasks: Vec<(TaskStage, u32, TaskSpec)>) {
        let Some(j) = self.jobs.get_mut(job) else { return };
        for (stage, chunk, spec) in tasks {
            j.tasks.insert(
                (stage, chunk),
                Task { spec, state: TaskState::Ready, leases: 0, failures: 0, done_attempt: None },
            );
            self.ready.push_back(TaskId { job: job.clone(), stage, chunk });
        }
    }

    fn lease(&mut self, now: u64, worker: &WorkerId, slots: u32) -> Vec<Lease> {
        let mut out = Vec::new();
        while (out.len() as u32) < slots {
            let Some(task) = self.ready.pop_front() else { break };
            let lease_ms = self.cfg.lease_ms;
            let epoch = self.epoch;
            let seq = self.next_seq();
            let Some(job) = self.jobs.get_mut(&task.job) else { continue };
            if job.record.state.is_terminal() {
                continue;
            }
            let Some(entry) = job.tasks.get_mut(&key(&task)) else { continue };
            if entry.state != TaskState::Ready {
                continue;
            }
            entry.leases += 1;
            let attempt = (epoch << 16) | (entry.leases & 0xffff);
            let deadline = (now + lease_ms, seq);
            entry.state = TaskState::Leased { worker: worker.clone(), attempt, deadline };
            let spec = entry.spec.clone();
            if job.record.state == JobState::Queued {
                job.record.state = JobState::Running;
            }
            self.deadlines.insert(deadline, (task.clone(), attempt));
            self.workers.entry(worker.clone()).or_default().leases.insert(task.clone());
            out.push(Lease { task, attempt, lease_ms, spec });
        }
        out
    }

    /// Moves a task out of `Leased` (to `next`), keeping the deadline and worker indexes.
    fn unlease(&mut self, t: &TaskId, next: TaskState) {
        let Some(entry) = self.task_mut(t) else { return };
        let old = std::mem::replace(&mut entry.state, next);
        if let TaskState::Leased { worker, deadline, .. } = old {
            self.deadlines.remove(&deadline);
            if let Some(w) = self.workers.get_mut(&worker) {
                w.leases.remove(t);
            }
        }
    }

    fn serve_parked(&mut self, now: u64) {
        while !self.ready.is_empty() {
            let Some(p) = self.parked.pop_front() else { break };
            let leases = self.lease(now, &p.worker, p.slots);
            if leases.is_empty() {
                self.parked.push_front(p);
                break;
            }
            self.reply(p.token, Reply::Claim(ClaimReply { leases }));
        }
    }

    fn renew_one(&mut self, now: u64, worker: &WorkerId, t: &TaskId, attempt: u32) -> bool {
        let new = (now + self.cfg.lease_ms, self.next_seq());
        let old = match self.task_mut(t).map(|e| &mut e.state) {
            Some(TaskState::Leased { worker: w, attempt: a, deadline })
                if w == worker && *a == attempt =>
            {
                std::mem::replace(deadline, new)
            }
            _ => return false,
        };
        self.deadlines.remove(&old);
        self.deadlines.insert(new, (t.clone(), attempt));
        true
    }

    /// Drops departed workers without leases once more than `max_workers` are known.
    fn forget_departed_workers(&mut self) {
        if self.workers.len() <= self.cfg.max_workers {
            return;
        }
        let excess = self.workers.len() - self.cfg.max_workers;
        let gone: Vec<WorkerId> = self
            .workers
            .iter()
            .filter(|(_, w)| !w.alive && w.leases.is_empty())
            .map(|(id, _)| id.clone())
            .take(excess)
            .collect();
        for id in gone {
            self.workers.remove(&id);
        }
    }

    /// Retries the task after a failed attempt, or fails its job.
    fn fail_attempt(&mut self, now: u64, task: &TaskId, why: String, retryable: bool) {
        let (base, max_delay, max_attempts) =
            (self.cfg.backoff_base_ms, self.cfg.backoff_max_ms, self.cfg.max_attempts);
        let Some(entry) = self.task_mut(task) else { return };
        entry.failures += 1;
        let failures = entry.failures;
        if !retryable || failures >= max_attempts {
            let reason = if retryable {
                format!("task {task} failed {failures} times; last error: {why}")
            } else {
                format!("task {task} failed: {why}")
            };
            self.unlease(task, TaskState::Done);
            self.fail_job(now, &task.job, reason);
            return;
        }
        let delay = base.saturating_mul(1 << (failures - 1).min(20)).min(max_delay);
        self.unlease(task, TaskState::Delayed { until: now + delay });
        let seq = self.next_seq();
        self.delayed.insert((now + delay, seq), task.clone());
    }

    fn fail_job(&mut self, now: u64, job: &JobId, reason: String) {
        let Some(j) = self.jobs.get_mut(job) else { return };
        if j.record.state.is_terminal() {
            return;
        }
        j.span.in_scope(|| tracing::warn!(%reason, "job failed"));
        j.record.state = JobState::Failed;
        j.record.error = Some(reason.clone());
        self.end_job(now, job);
        self.out.push(Command::Publish { job: job.clone(), event: JobEvent::Failed { reason } });
    }

    /// Bookkeeping of a job that just became terminal: its final progress is recorded and
    /// persisted, its leases and queued tasks are dropped, and its retention starts.
    fn end_job(&mut self, now: u64, job: &JobId) {
        let Some(j) = self.jobs.get_mut(job) else { return };
        j.record.progress = j.pipeline.progress();
        let rec = j.record.clone();
        let (span, started) = (j.span.clone(), j.started);
        let leased: Vec<TaskId> = j
            .tasks
            .iter()
            .filter(|(_, t)| matches!(t.state, TaskState::Leased { .. }))
            .map(|(k, _)| TaskId { job: job.clone(), stage: k.0, chunk: k.1 })
            .collect();
        // Only a job that ended early (failed, cancelled) has queued tasks: a job that
        // finished has none, and scanning the whole queue for it made every job's end cost
        // the length of the queue (the scale model measured it).
        let ready = j.tasks.values().any(|t| t.state == TaskState::Ready);
        let delayed = j.tasks.values().any(|t| matches!(t.state, TaskState::Delayed { .. }));
        for t in leased {
            self.unlease(&t, TaskState::Done);
        }
        if ready {
            self.ready.retain(|t| &t.job != job);
        }
        if delayed {
            self.delayed.retain(|_, t| &t.job != job);
        }
        span.in_scope(|| {
            let ms = now.saturating_sub(started);
            tracing::info!(state = rec.state.name(), ms, "job ended");
        });
        self.out.push(Command::PersistJob(rec));
        self.finished.push_back((now, job.clone()));
    }

    /// Lets finished jobs past their retention (or beyond the count) leave the engine.
    fn evict_finished(&mut self, now: u64) {
        while let Some((at, _)) = self.finished.front() {
            let expired = at + self.cfg.finished_retention_ms <= now;
            if !expired && self.finished.len() <= self.cfg.max_finished_jobs {
                break;
            }
            let Some((_, job)) = self.finished.pop_front() else { break };
            if let Some(j) = self.jobs.remove(&job) {
                self.order.remove(&j.seq);
            }
        }
    }

    fn complete(&mut self, now: u64, worker: &WorkerId, req: TaskResult) -> ResultAck {
        let Some(job) = self.jobs.get(&req.task.job) else { return ResultAck::Unknown };
        if job.record.state.is_terminal() && job.record.state != JobState::Done {
            return ResultAck::Unknown;
        }
        let Some(entry) = job.tasks.get(&key(&req.task)) else { return ResultAck::Unknown };
        match &entry.state {
            TaskState::Done if entry.done_attempt == Some(req.attempt) => {
                return ResultAck::Duplicate;
            }
            TaskState::Done => return ResultAck::Stale,
            TaskState::Leased { attempt, .. } if *attempt == req.attempt => {}
            _ => return ResultAck::Stale,
        }
        if let Some(w) = self.workers.get_mut(worker) {
            w.completed += 1;
        }
        match req.outcome {
            TaskOutcome::Released => {
                self.counters.tasks_released += 1;
                self.unlease(&req.task, TaskState::Ready);
                self.ready.push_front(req.task);
            }
            TaskOutcome::Failed { retryable, message } => {
                self.counters.tasks_failed += 1;
                self.fail_attempt(now, &req.task, message, retryable);
            }
            TaskOutcome::Done(output) => match self.accept_output(now, &req.task, output) {
                Ok(()) => {
                    self.counters.tasks_completed += 1;
                    if let Some(e) = self.task_mut(&req.task) {
                        e.done_attempt = Some(req.attempt);
                    }
                }
                Err(why) => {
                    self.counters.tasks_failed += 1;
                    self.fail_attempt(now, &req.task, why, true)
                }
            },
        }
        ResultAck::Accepted
    }

    /// Applies a result to the job; on success the task is Done, the stored forms the
    /// pipeline reports are persisted, and then any follow-up tasks or the final grasp set
    /// are produced (after: the job's terminal record deletes its results).
    fn accept_output(&mut self, now: u64, task: &TaskId, output: TaskOutput) -> Result<(), String> {
        let Some(job) = self.jobs.get_mut(&task.job) else { return Err("unknown job".into()) };
        let Some(entry) = job.tasks.get(&key(task)) else { return Err("unknown task".into()) };
        let spec = entry.spec.clone();
        let accepted =
            job.pipeline.accept(task.stage, task.chunk, &spec, output).map_err(|e| e.0)?;
        job.stage_done.insert(Stage::of(task.stage), now);
        let progress = job.pipeline.progress();
        self.unlease(task, TaskState::Done);
        // Retired tasks are done without a result: never leased again (the ready queue skips
        // them), a late result of a leased one is stale, a stored one is not replayed.
        for (stage, chunk) in accepted.retired {
            let t = TaskId { job: task.job.clone(), stage, chunk };
            if self.task(&t).is_some_and(|e| e.state != TaskState::Done) {
                self.unlease(&t, TaskState::Done);
            }
        }
        for (stage, chunk, output) in accepted.persist {
            let task = TaskId { job: task.job.clone(), stage, chunk };
            self.out.push(Command::PersistResult { task, output });
        }
        self.out
            .push(Command::Publish { job: task.job.clone(), event: JobEvent::Progress(progress) });
        match accepted.next {
            Next::Wait => {}
            Next::Tasks(t) => self.add_tasks(&task.job, t),
            Next::Finished(set) => self.finish_job(now, &task.job, set),
        }
        Ok(())
    }

    fn finish_job(&mut self, now: u64, job: &JobId, set: Option<Box<planner::output::GraspSet>>) {
        let Some(j) = self.jobs.get_mut(job) else { return };
        if j.record.state.is_terminal() {
            return;
        }
        j.record.state = JobState::Done;
        let (mesh_hash, params_hash) = match &j.record.kind {
            JobKind::Plan { mesh, params_hash, .. } => (mesh.hash, params_hash.clone()),
            JobKind::Noop { .. } => (planner::mesh::MeshHash([0; 32]), ParamsHash::zero()),
        };
        if let Some(mut set) = set {
            // Stage times: from the previous stage's end (or submission) to this one's.
            let mut prev = j.started;
            let mut stage_ms = |s: Stage| {
                let end = j.stage_done.get(&s).copied().unwrap_or(prev).max(prev);
                let d = end - prev;
                prev = end;
                d as f64
            };
            set.timings_ms.prepare = stage_ms(Stage::Prepare);
            set.timings_ms.sample = stage_ms(Stage::Sample);
            set.timings_ms.collide = stage_ms(Stage::Collide);
            set.timings_ms.robust = stage_ms(Stage::Robust);
            set.timings_ms.total = now.saturating_sub(j.started) as f64;
            self.out.push(Command::PersistGraspSet { job: job.clone(), created_ms: now, set });
        }
        self.end_job(now, job);
        self.out.push(Command::Publish {
            job: job.clone(),
            event: JobEvent::Done { mesh_hash, params_hash },
        });
    }
}

/// A job's status from its record alone (the engine adds live progress while it runs; a job
/// no longer in the engine is answered from its stored record this way).
pub fn status_of_record(record: &JobRecord) -> JobStatus {
    let (mesh_hash, params_hash) = match &record.kind {
        JobKind::Plan { mesh, params_hash, .. } => (mesh.hash, params_hash.clone()),
        JobKind::Noop { .. } => (planner::mesh::MeshHash([0; 32]), ParamsHash::zero()),
    };
    JobStatus {
        job: record.id.clone(),
        state: record.state,
        progress: record.progress.clone(),
        error: record.error.clone(),
        mesh_hash,
        params_hash,
        created_ms: record.created_ms,
    }
}
