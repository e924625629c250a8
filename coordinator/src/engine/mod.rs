//! The scheduling engine: a pure state machine (events in, commands out) that owns every
//! job, task, lease and worker of the coordinator. It reads no clock (every event carries
//! `now`), does no I/O and never blocks, so it is tested without Zenoh or sled
//! (`engine/tests.rs`), and the runtime (`runtime.rs`) only moves bytes.
//!
//! The queue (DESIGN.md §4): tasks wait in a FIFO; a claim takes up to its free slots or
//! parks until work arrives or its long-poll deadline passes; a lease carries an attempt
//! number (fencing token: epoch in the high 16 bits, lease count in the low 16); a result
//! is accepted only from the current attempt; expired leases and failed attempts are
//! retried with exponential backoff up to `max_attempts`; a non-retryable failure fails the
//! job at once.

mod job;
#[cfg(test)]
mod tests;
mod types;

use std::collections::{BTreeMap, VecDeque};

use protocol::msg::{
    ClaimReply, CompleteReply, CompleteRequest, JobEvent, JobList, JobState, JobStatus, Lease,
    Refusal, Refused, RenewReply, StatusReply, SubmitReply, TaskOutcome, TaskOutput, TaskSpec,
    WorkerInfo, WorkerList,
};
use protocol::{JobId, ParamsHash, TaskId, TaskStage, WorkerId};

use job::{Next, Pipeline};
pub use types::{Command, EngineConfig, Event, JobKind, JobRecord, Reply, Token};

#[derive(Debug, Clone, PartialEq)]
enum TaskState {
    Ready,
    Delayed { until: u64 },
    Leased { worker: WorkerId, attempt: u32, deadline: u64 },
    Done,
}

#[derive(Debug, Clone)]
struct Task {
    spec: TaskSpec,
    state: TaskState,
    leases: u32,
    failures: u32,
    last_error: Option<String>,
}

#[derive(Debug)]
struct Job {
    record: JobRecord,
    pipeline: Pipeline,
    tasks: BTreeMap<(TaskStage, u32), Task>,
    /// Engine time of submission (or of recovery).
    started: u64,
    /// Engine time at which each stage's last result arrived.
    stage_done: BTreeMap<&'static str, u64>,
}

#[derive(Debug, Default, Clone)]
struct Worker {
    alive: bool,
    capacity: u32,
    completed: u64,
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
    order: Vec<JobId>,
    ready: VecDeque<TaskId>,
    delayed: BTreeMap<(u64, u64), TaskId>,
    deadlines: BTreeMap<(u64, u64), (TaskId, u32)>,
    parked: VecDeque<ParkedClaim>,
    workers: BTreeMap<WorkerId, Worker>,
    seq: u64,
    out: Vec<Command>,
}

fn key(t: &TaskId) -> (TaskStage, u32) {
    (t.stage, t.chunk)
}

impl Engine {
    /// A new engine; `epoch` must grow across coordinator restarts (it fences stale leases).
    pub fn new(cfg: EngineConfig, epoch: u32) -> Engine {
        Engine {
            cfg,
            epoch,
            jobs: BTreeMap::new(),
            order: Vec::new(),
            ready: VecDeque::new(),
            delayed: BTreeMap::new(),
            deadlines: BTreeMap::new(),
            parked: VecDeque::new(),
            workers: BTreeMap::new(),
            seq: 0,
            out: Vec::new(),
        }
    }

    /// Commands emitted since the last call, in order.
    pub fn take_commands(&mut self) -> Vec<Command> {
        std::mem::take(&mut self.out)
    }

    /// Jobs queued or running.
    pub fn active_jobs(&self) -> usize {
        self.jobs.values().filter(|j| !j.record.state.is_terminal()).count()
    }

    /// Tasks waiting for a worker (ready or in backoff).
    pub fn queued_tasks(&self) -> usize {
        self.jobs.values().flat_map(|j| j.tasks.values()).filter(|t| matches!(t.state, TaskState::Ready | TaskState::Delayed { .. })).count()
    }

    /// The earliest time at which [`Engine::tick`] has something to do.
    pub fn next_wakeup(&self) -> Option<u64> {
        let a = self.delayed.keys().next().map(|k| k.0);
        let b = self.deadlines.keys().next().map(|k| k.0);
        let c = self.parked.iter().map(|p| p.wait_until).min();
        [a, b, c].into_iter().flatten().min()
    }

    fn next_seq(&mut self) -> u64 {
        self.seq += 1;
        self.seq
    }

    fn reply(&mut self, token: Token, reply: Reply) {
        self.out.push(Command::Reply { token, reply });
    }

    fn refused(code: Refusal, message: impl Into<String>) -> Refused {
        Refused { code, message: message.into(), retry_after_ms: None }
    }

    /// Handles one event at time `now` (ms; any monotonic origin shared by all events).
    pub fn handle(&mut self, now: u64, event: Event) {
        match event {
            Event::Submit { token, record } => self.submit(now, token, record),
            Event::Claim { token, worker, slots, capacity, wait_until } => {
                let w = self.workers.entry(worker.clone()).or_default();
                w.alive = true;
                w.capacity = capacity;
                let leases = self.lease(now, &worker, slots);
                if leases.is_empty() && wait_until > now {
                    self.parked.push_back(ParkedClaim { token, worker, slots, wait_until });
                } else {
                    self.reply(token, Reply::Claim(ClaimReply { leases }));
                }
            }
            Event::Renew { token, req } => {
                let valid = req
                    .leases
                    .iter()
                    .map(|(t, attempt)| self.renew_one(now, &req.worker, t, *attempt))
                    .collect();
                self.reply(token, Reply::Renew(RenewReply { valid }));
            }
            Event::Complete { token, req } => {
                let r = self.complete(now, *req);
                self.reply(token, Reply::Complete(r));
            }
            Event::Cancel { token, job } => {
                let reply = match self.jobs.get_mut(&job) {
                    None => StatusReply::Refused(Self::refused(Refusal::UnknownJob, format!("no job {job}"))),
                    Some(j) => {
                        if !j.record.state.is_terminal() {
                            j.record.state = JobState::Cancelled;
                            j.record.error = Some("cancelled by a user".into());
                            let rec = j.record.clone();
                            self.out.push(Command::PersistJob(rec));
                            self.out.push(Command::Publish { job: job.clone(), event: JobEvent::Cancelled });
                        }
                        StatusReply::Status(self.status_of(&job))
                    }
                };
                self.reply(token, Reply::Status(reply));
            }
            Event::Status { token, job } => {
                let reply = if self.jobs.contains_key(&job) {
                    StatusReply::Status(self.status_of(&job))
                } else {
                    StatusReply::Refused(Self::refused(Refusal::UnknownJob, format!("no job {job}")))
                };
                self.reply(token, Reply::Status(reply));
            }
            Event::List { token } => {
                let jobs = self.order.iter().rev().take(200).filter(|j| self.jobs.contains_key(*j)).map(|j| self.status_of(j)).collect();
                self.reply(token, Reply::List(JobList { jobs }));
            }
            Event::Workers { token } => {
                let workers = self
                    .workers
                    .iter()
                    .map(|(id, w)| WorkerInfo {
                        worker: id.clone(),
                        alive: w.alive,
                        capacity: w.capacity,
                        busy: self.busy_of(id),
                        completed: w.completed,
                    })
                    .collect();
                self.reply(token, Reply::Workers(WorkerList { workers }));
            }
            Event::WorkerUp(w) => {
                self.workers.entry(w).or_default().alive = true;
            }
            Event::WorkerDown(w) => self.worker_down(now, &w),
            Event::Recover { record, results } => self.recover(now, record, results),
        }
        self.serve_parked(now);
    }

    /// Expires leases, releases backoffs and answers long-polls whose time has come.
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
        while let Some((&(t, s), _)) = self.deadlines.iter().next() {
            if t > now {
                break;
            }
            let Some((task, attempt)) = self.deadlines.remove(&(t, s)) else { break };
            let expired = matches!(self.task(&task).map(|e| &e.state), Some(TaskState::Leased { attempt: a, deadline, .. }) if *a == attempt && *deadline <= now);
            if expired {
                tracing::warn!(task = %task, attempt, "lease expired");
                self.fail_attempt(now, &task, "lease expired (worker lost or too slow)".into(), true);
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
    }

    fn task(&self, t: &TaskId) -> Option<&Task> {
        self.jobs.get(&t.job)?.tasks.get(&key(t))
    }

    fn task_mut(&mut self, t: &TaskId) -> Option<&mut Task> {
        self.jobs.get_mut(&t.job)?.tasks.get_mut(&key(t))
    }

    fn busy_of(&self, worker: &WorkerId) -> u32 {
        self.jobs
            .values()
            .flat_map(|j| j.tasks.values())
            .filter(|t| matches!(&t.state, TaskState::Leased { worker: w, .. } if w == worker))
            .count() as u32
    }

    fn status_of(&self, job: &JobId) -> JobStatus {
        let j = &self.jobs[job];
        let (mesh_hash, params_hash) = match &j.record.kind {
            JobKind::Plan { mesh, params_hash, .. } => (mesh.hash, params_hash.clone()),
            JobKind::Noop { .. } => (planner::mesh::MeshHash([0; 32]), ParamsHash::zero()),
        };
        JobStatus {
            job: job.clone(),
            state: j.record.state,
            progress: j.pipeline.progress(),
            error: j.record.error.clone(),
            mesh_hash,
            params_hash,
            created_ms: j.record.created_ms,
        }
    }

    fn submit(&mut self, now: u64, token: Token, record: JobRecord) {
        if self.jobs.contains_key(&record.id) {
            let r = Self::refused(Refusal::BadRequest, format!("job {} exists", record.id));
            self.reply(token, Reply::Submit(SubmitReply::Refused(r)));
            return;
        }
        if self.active_jobs() >= self.cfg.max_active_jobs {
            let r = Refused {
                code: Refusal::QueueFull,
                message: format!("the queue is full ({} jobs queued or running): retry later", self.cfg.max_active_jobs),
                retry_after_ms: Some(self.cfg.retry_after_ms),
            };
            self.reply(token, Reply::Submit(SubmitReply::Refused(r)));
            return;
        }
        let reply = match &record.kind {
            JobKind::Plan { mesh, params_hash, .. } => SubmitReply::Accepted {
                job: record.id.clone(),
                mesh_hash: mesh.hash,
                params_hash: params_hash.clone(),
                warnings: mesh.warnings.clone(),
            },
            JobKind::Noop { .. } => SubmitReply::Accepted {
                job: record.id.clone(),
                mesh_hash: planner::mesh::MeshHash([0; 32]),
                params_hash: ParamsHash::zero(),
                warnings: Vec::new(),
            },
        };
        self.out.push(Command::PersistJob(record.clone()));
        self.insert_job(now, record);
        self.reply(token, Reply::Submit(reply));
    }

    fn insert_job(&mut self, now: u64, record: JobRecord) -> Vec<(TaskStage, u32, TaskSpec)> {
        let mut pipeline = Pipeline::new(record.kind.clone(), self.cfg.chunking);
        let first = pipeline.start();
        let id = record.id.clone();
        self.order.push(id.clone());
        self.jobs.insert(id.clone(), Job { record, pipeline, tasks: BTreeMap::new(), started: now, stage_done: BTreeMap::new() });
        self.add_tasks(&id, first.clone());
        first
    }

    fn add_tasks(&mut self, job: &JobId, tasks: Vec<(TaskStage, u32, TaskSpec)>) {
        let Some(j) = self.jobs.get_mut(job) else { return };
        for (stage, chunk, spec) in tasks {
            j.tasks.insert((stage, chunk), Task { spec, state: TaskState::Ready, leases: 0, failures: 0, last_error: None });
            self.ready.push_back(TaskId { job: job.clone(), stage, chunk });
        }
    }

    fn lease(&mut self, now: u64, worker: &WorkerId, slots: u32) -> Vec<Lease> {
        let mut out = Vec::new();
        while (out.len() as u32) < slots {
            let Some(task) = self.ready.pop_front() else { break };
            let lease_ms = self.cfg.lease_ms;
            let epoch = self.epoch;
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
            let deadline = now + lease_ms;
            entry.state = TaskState::Leased { worker: worker.clone(), attempt, deadline };
            let spec = entry.spec.clone();
            if job.record.state == JobState::Queued {
                job.record.state = JobState::Running;
            }
            let seq = self.next_seq();
            self.deadlines.insert((deadline, seq), (task.clone(), attempt));
            out.push(Lease { task, attempt, lease_ms, spec });
        }
        out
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
        let lease_ms = self.cfg.lease_ms;
        let Some(entry) = self.task_mut(t) else { return false };
        match &mut entry.state {
            TaskState::Leased { worker: w, attempt: a, deadline } if w == worker && *a == attempt => {
                *deadline = now + lease_ms;
                let d = *deadline;
                let seq = self.next_seq();
                self.deadlines.insert((d, seq), (t.clone(), attempt));
                true
            }
            _ => false,
        }
    }

    fn worker_down(&mut self, now: u64, worker: &WorkerId) {
        if let Some(w) = self.workers.get_mut(worker) {
            w.alive = false;
        }
        let grace = now + self.cfg.worker_grace_ms;
        let mut shortened = Vec::new();
        for j in self.jobs.values_mut() {
            for (k, t) in j.tasks.iter_mut() {
                if let TaskState::Leased { worker: w, attempt, deadline } = &mut t.state
                    && w == worker
                    && *deadline > grace
                {
                    *deadline = grace;
                    shortened.push((TaskId { job: j.record.id.clone(), stage: k.0, chunk: k.1 }, *attempt));
                }
            }
        }
        for (t, a) in shortened {
            let seq = self.next_seq();
            self.deadlines.insert((grace, seq), (t, a));
        }
    }

    /// Retries the task after a failed attempt, or fails its job.
    fn fail_attempt(&mut self, now: u64, task: &TaskId, why: String, retryable: bool) {
        let (base, max_delay, max_attempts) = (self.cfg.backoff_base_ms, self.cfg.backoff_max_ms, self.cfg.max_attempts);
        let Some(entry) = self.task_mut(task) else { return };
        entry.failures += 1;
        entry.last_error = Some(why.clone());
        if !retryable || entry.failures >= max_attempts {
            let reason = if retryable {
                format!("task {task} failed {} times; last error: {why}", entry.failures)
            } else {
                format!("task {task} failed: {why}")
            };
            entry.state = TaskState::Done;
            self.fail_job(&task.job, reason);
            return;
        }
        let delay = base.saturating_mul(1 << (entry.failures - 1).min(20)).min(max_delay);
        entry.state = TaskState::Delayed { until: now + delay };
        let seq = self.next_seq();
        self.delayed.insert((now + delay, seq), task.clone());
    }

    fn fail_job(&mut self, job: &JobId, reason: String) {
        let Some(j) = self.jobs.get_mut(job) else { return };
        if j.record.state.is_terminal() {
            return;
        }
        tracing::warn!(job = %job, %reason, "job failed");
        j.record.state = JobState::Failed;
        j.record.error = Some(reason.clone());
        let rec = j.record.clone();
        self.out.push(Command::PersistJob(rec));
        self.out.push(Command::Publish { job: job.clone(), event: JobEvent::Failed { reason } });
    }

    fn complete(&mut self, now: u64, req: CompleteRequest) -> CompleteReply {
        let Some(job) = self.jobs.get(&req.task.job) else { return CompleteReply::Unknown };
        if job.record.state.is_terminal() && job.record.state != JobState::Done {
            return CompleteReply::Unknown;
        }
        let Some(entry) = job.tasks.get(&key(&req.task)) else { return CompleteReply::Unknown };
        match &entry.state {
            TaskState::Done => return CompleteReply::Duplicate,
            TaskState::Leased { attempt, .. } if *attempt == req.attempt => {}
            _ => return CompleteReply::Stale,
        }
        if let Some(w) = self.workers.get_mut(&req.worker) {
            w.completed += 1;
        }
        match req.outcome {
            TaskOutcome::Released => {
                if let Some(e) = self.task_mut(&req.task) {
                    e.state = TaskState::Ready;
                }
                self.ready.push_front(req.task);
                CompleteReply::Accepted
            }
            TaskOutcome::Failed { retryable, message } => {
                self.fail_attempt(now, &req.task, message, retryable);
                CompleteReply::Accepted
            }
            TaskOutcome::Done(output) => {
                match self.accept_output(now, &req.task, output.clone()) {
                    Ok(()) => {
                        self.out.push(Command::PersistResult { task: req.task, output });
                    }
                    Err(why) => self.fail_attempt(now, &req.task, why, true),
                }
                CompleteReply::Accepted
            }
        }
    }

    /// Applies a result to the job; on success the task is Done and any follow-up tasks or
    /// the final grasp set are produced.
    fn accept_output(&mut self, now: u64, task: &TaskId, output: TaskOutput) -> Result<(), String> {
        let Some(job) = self.jobs.get_mut(&task.job) else { return Err("unknown job".into()) };
        let Some(entry) = job.tasks.get(&key(task)) else { return Err("unknown task".into()) };
        let spec = entry.spec.clone();
        let next = job.pipeline.accept(task.stage, task.chunk, &spec, output).map_err(|e| e.0)?;
        if let Some(e) = job.tasks.get_mut(&key(task)) {
            e.state = TaskState::Done;
        }
        let stage = match task.stage {
            TaskStage::Prepare => "prepare",
            TaskStage::Sample(_) => "sample",
            TaskStage::Collide => "collide",
            TaskStage::Robust => "robust",
            TaskStage::Noop => "noop",
        };
        job.stage_done.insert(stage, now);
        let progress = job.pipeline.progress();
        self.out.push(Command::Publish { job: task.job.clone(), event: JobEvent::Progress(progress) });
        match next {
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
        let rec = j.record.clone();
        if let (Some(mut set), JobKind::Plan { mesh, params_hash, .. }) = (set, &rec.kind) {
            // Stage times: from the previous stage's end (or submission) to this one's.
            let mut prev = j.started;
            let mut stage_ms = |name: &str| {
                let end = j.stage_done.get(name).copied().unwrap_or(prev).max(prev);
                let d = end - prev;
                prev = end;
                d as f64
            };
            set.timings_ms.prepare = stage_ms("prepare");
            set.timings_ms.sample = stage_ms("sample");
            set.timings_ms.collide = stage_ms("collide");
            set.timings_ms.robust = stage_ms("robust");
            set.timings_ms.total = now.saturating_sub(j.started) as f64;
            self.out.push(Command::PersistGraspSet { job: job.clone(), created_ms: now, set });
            self.out.push(Command::PersistJob(rec.clone()));
            self.out.push(Command::Publish {
                job: job.clone(),
                event: JobEvent::Done { mesh_hash: mesh.hash, params_hash: params_hash.clone() },
            });
        } else {
            self.out.push(Command::PersistJob(rec.clone()));
            self.out.push(Command::Publish {
                job: job.clone(),
                event: JobEvent::Done { mesh_hash: planner::mesh::MeshHash([0; 32]), params_hash: ParamsHash::zero() },
            });
        }
    }

    fn recover(&mut self, now: u64, record: JobRecord, mut results: Vec<(TaskId, TaskOutput)>) {
        if self.jobs.contains_key(&record.id) {
            return;
        }
        let terminal = record.state.is_terminal();
        let id = record.id.clone();
        let mut record = record;
        if !terminal {
            record.state = JobState::Queued;
        }
        self.insert_job(now, record);
        if terminal {
            // Keep the record for status queries; no tasks to run.
            if let Some(j) = self.jobs.get_mut(&id) {
                j.tasks.clear();
            }
            return;
        }
        results.sort_by_key(|a| key(&a.0));
        let before = self.out.len();
        for (task, output) in results {
            let exists = self.task(&task).is_some_and(|t| t.state != TaskState::Done);
            if exists {
                let _ = self.accept_output(now, &task, output);
            }
        }
        // Replayed results are already durable; keep only what finishing the job produced.
        let cmds: Vec<Command> = self.out.drain(before..).filter(|c| !matches!(c, Command::Publish { event: JobEvent::Progress(_), .. })).collect();
        self.out.extend(cmds);
    }
}
