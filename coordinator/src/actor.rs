//! The engine thread: the only owner of the [`Engine`]. Requests arrive on a channel with a
//! typed reply slot; each batch of events is applied to the engine. Leases and renewals are
//! answered at once (they acknowledge nothing); the batch's writes, other replies and
//! publications go to the commit thread (`commit`), which writes every batch waiting,
//! flushes once (group commit) and only then answers. So nothing is acknowledged before it
//! is durable, and leasing never waits for sled or the disk.
//!
//! The storage-failure rule (ARCHITECTURE.md, "Storage faults"): when a write or the flush
//! of a batch fails, nothing of the batch (nor of any batch after it) is answered or
//! published, and the engine itself is dropped, because it is ahead of the disk. The thread
//! is then *degraded*: it answers every
//! request at once from the fault (a submission is refused `storage_full` or
//! `storage_failed`, a claim waits and gets no lease, a renewal says every lease is lost, a
//! result gets no reply so its worker retries, a status is read from the store). Every
//! 500 ms it tries to recover exactly as a restart does: reopen the database, take a new
//! epoch (a write and a flush: the probe), delete the records of the submissions it refused,
//! and replay every unfinished job from the store into a new engine. Should the failed
//! database handle not close (sled's flush on closing never returns), the process exits
//! with [`EXIT_STORAGE_STUCK`] instead, so that a restart replays.
//!
//! It and the commit thread run on OS threads of their own (sled blocks), never on a tokio
//! worker.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use protocol::msg::{
    ClaimReply, CompleteReply, CompleteRequest, JobEvent, JobList, Refused, RenewReply,
    RenewRequest, StatusReply, SubmitReply, TaskOutput, WorkerInfo, WorkerList,
};
use protocol::{JobId, WorkerId, decode_record};
use tokio::sync::{mpsc, oneshot};

use crate::commit::{Batch, Committer, Deferred, Write, unwind};
use crate::engine::{
    Command, Engine, EngineConfig, EngineMetrics, Event, JobRecord, LIST_LEN, Reply, Token,
    status_of_record,
};
use crate::store::{FaultKind, Store, StoreError};

/// The exit status when the database cannot be reopened in this process (EX_TEMPFAIL): a
/// service manager restarts the coordinator, which replays from the database.
pub(crate) const EXIT_STORAGE_STUCK: i32 = 75;

/// How often a degraded engine thread tries to recover (ms).
const RECOVER_EVERY_MS: u64 = 500;

/// A request to the engine thread, with its typed reply slot.
pub(crate) enum Request {
    /// Queue a validated job.
    Submit {
        record: Box<JobRecord>,
        /// The job's mesh, written with its record.
        mesh: Option<Box<crate::pending::MeshWrite>>,
        reply: oneshot::Sender<SubmitReply>,
    },
    /// A worker asks for leases (long-poll until `wait_until`).
    Claim {
        worker: WorkerId,
        slots: u32,
        capacity: u32,
        wait_until: u64,
        reply: oneshot::Sender<ClaimReply>,
    },
    /// Lease heartbeat.
    Renew { req: RenewRequest, reply: oneshot::Sender<RenewReply> },
    /// A task result; replied only once it is durable.
    Complete { req: Box<CompleteRequest>, reply: oneshot::Sender<CompleteReply> },
    /// Cancel a job.
    Cancel { job: JobId, reply: oneshot::Sender<StatusReply> },
    /// A job's status.
    Status { job: JobId, reply: oneshot::Sender<StatusReply> },
    /// Recent jobs.
    List { reply: oneshot::Sender<Result<JobList, Refused>> },
    /// Known workers.
    Workers { reply: oneshot::Sender<Result<WorkerList, Refused>> },
}

/// Inputs of the engine thread.
pub(crate) enum Input {
    /// A request that expects a reply.
    Call(Request),
    /// A notification (worker up/down).
    Notify(Event),
    /// Stop after the current batch.
    Stop,
    /// The engine's counters and gauges (`None` while degraded: there is no engine).
    Metrics(oneshot::Sender<Option<EngineMetrics>>),
    /// From the commit thread: a write or the flush of these batches failed; none of them
    /// was answered.
    CommitFailed { error: StoreError, batches: Vec<Batch> },
    /// From the commit thread: batches that arrived after a failure, neither written nor
    /// answered.
    Uncommitted(Vec<Batch>),
}

/// Handle to the engine thread.
#[derive(Clone)]
pub(crate) struct EngineHandle {
    tx: flume::Sender<Input>,
}

/// The engine thread is gone (the coordinator is shutting down).
#[derive(Debug, thiserror::Error)]
#[error("the coordinator is shutting down")]
pub(crate) struct Gone;

impl EngineHandle {
    async fn call<T>(&self, make: impl FnOnce(oneshot::Sender<T>) -> Request) -> Result<T, Gone> {
        let (tx, rx) = oneshot::channel();
        self.tx.send_async(Input::Call(make(tx))).await.map_err(|_| Gone)?;
        rx.await.map_err(|_| Gone)
    }

    /// Queues a job.
    pub(crate) async fn submit(
        &self,
        record: JobRecord,
        mesh: Option<Box<crate::pending::MeshWrite>>,
    ) -> Result<SubmitReply, Gone> {
        self.call(|reply| Request::Submit { record: Box::new(record), mesh, reply }).await
    }

    /// Asks for leases.
    pub(crate) async fn claim(
        &self,
        worker: WorkerId,
        slots: u32,
        capacity: u32,
        wait_until: u64,
    ) -> Result<ClaimReply, Gone> {
        self.call(|reply| Request::Claim { worker, slots, capacity, wait_until, reply }).await
    }

    /// Renews leases.
    pub(crate) async fn renew(&self, req: RenewRequest) -> Result<RenewReply, Gone> {
        self.call(|reply| Request::Renew { req, reply }).await
    }

    /// Delivers a result; the reply comes only once it is durable.
    pub(crate) async fn complete(&self, req: CompleteRequest) -> Result<CompleteReply, Gone> {
        self.call(|reply| Request::Complete { req: Box::new(req), reply }).await
    }

    /// Cancels a job.
    pub(crate) async fn cancel(&self, job: JobId) -> Result<StatusReply, Gone> {
        self.call(|reply| Request::Cancel { job, reply }).await
    }

    /// A job's status.
    pub(crate) async fn status(&self, job: JobId) -> Result<StatusReply, Gone> {
        self.call(|reply| Request::Status { job, reply }).await
    }

    /// Recent jobs.
    pub(crate) async fn list(&self) -> Result<Result<JobList, Refused>, Gone> {
        self.call(|reply| Request::List { reply }).await
    }

    /// Known workers.
    pub(crate) async fn workers(&self) -> Result<Result<WorkerList, Refused>, Gone> {
        self.call(|reply| Request::Workers { reply }).await
    }

    /// Sends a notification.
    pub(crate) fn notify(&self, e: Event) {
        let _ = self.tx.send(Input::Notify(e));
    }

    /// The engine's counters and gauges; `Ok(None)` while storage is failing.
    pub(crate) async fn metrics(&self) -> Result<Option<EngineMetrics>, Gone> {
        let (tx, rx) = oneshot::channel();
        self.tx.send_async(Input::Metrics(tx)).await.map_err(|_| Gone)?;
        rx.await.map_err(|_| Gone)
    }

    /// Asks the thread to stop.
    pub(crate) fn stop(&self) {
        let _ = self.tx.send(Input::Stop);
    }
}

/// Pending replies of one request kind, by token.
struct Slots<T>(HashMap<Token, oneshot::Sender<T>>);

impl<T> Slots<T> {
    fn new() -> Self {
        Slots(HashMap::new())
    }

    fn send(&mut self, token: Token, value: T) {
        if let Some(tx) = self.0.remove(&token) {
            let _ = tx.send(value);
        }
    }

    fn drain(&mut self) -> impl Iterator<Item = oneshot::Sender<T>> + '_ {
        self.0.drain().map(|(_, tx)| tx)
    }
}

/// Every pending reply, one typed map per request kind.
struct Waiters {
    next: Token,
    submit: Slots<SubmitReply>,
    claim: Slots<ClaimReply>,
    renew: Slots<RenewReply>,
    complete: Slots<CompleteReply>,
    status: Slots<StatusReply>,
    list: Slots<Result<JobList, Refused>>,
    workers: Slots<Result<WorkerList, Refused>>,
}

impl Waiters {
    fn new() -> Self {
        Waiters {
            next: 0,
            submit: Slots::new(),
            claim: Slots::new(),
            renew: Slots::new(),
            complete: Slots::new(),
            status: Slots::new(),
            list: Slots::new(),
            workers: Slots::new(),
        }
    }

    /// Registers the request's reply slot and turns it into the engine's event.
    fn event(&mut self, req: Request) -> Event {
        self.next += 1;
        let token = self.next;
        match req {
            Request::Submit { record, reply, .. } => {
                self.submit.0.insert(token, reply);
                Event::Submit { token, record: *record }
            }
            Request::Claim { worker, slots, capacity, wait_until, reply } => {
                self.claim.0.insert(token, reply);
                Event::Claim { token, worker, slots, capacity, wait_until }
            }
            Request::Renew { req, reply } => {
                self.renew.0.insert(token, reply);
                Event::Renew { token, req }
            }
            Request::Complete { req, reply } => {
                self.complete.0.insert(token, reply);
                Event::Complete { token, req }
            }
            Request::Cancel { job, reply } => {
                self.status.0.insert(token, reply);
                Event::Cancel { token, job }
            }
            Request::Status { job, reply } => {
                self.status.0.insert(token, reply);
                Event::Status { token, job }
            }
            Request::List { reply } => {
                self.list.0.insert(token, reply);
                Event::List { token }
            }
            Request::Workers { reply } => {
                self.workers.0.insert(token, reply);
                Event::Workers { token }
            }
        }
    }

    /// Sends a lease or renewal reply now; takes any other reply's slot out, to be
    /// answered once its batch is durable.
    fn deliver_or_defer(&mut self, token: Token, reply: Reply) -> Option<Deferred> {
        match reply {
            Reply::Claim(r) => {
                self.claim.send(token, r);
                None
            }
            Reply::Renew(r) => {
                self.renew.send(token, r);
                None
            }
            Reply::Submit(r) => self.submit.0.remove(&token).map(|tx| Deferred::Submit(tx, r)),
            Reply::Complete(r) => {
                self.complete.0.remove(&token).map(|tx| Deferred::Complete(tx, r))
            }
            Reply::Status(r) => self.status.0.remove(&token).map(|tx| Deferred::Status(tx, r)),
            Reply::List(r) => self.list.0.remove(&token).map(|tx| Deferred::List(tx, r)),
            Reply::Workers(r) => self.workers.0.remove(&token).map(|tx| Deferred::Workers(tx, r)),
        }
    }

    /// Answers everything pending after a storage failure: refusals where the reply type
    /// has one, no leases for claims, and no reply at all for renewals and results (their
    /// senders retry).
    fn fail_all(&mut self, refusal: &Refused) {
        for tx in self.submit.drain() {
            let _ = tx.send(SubmitReply::Refused(refusal.clone()));
        }
        for tx in self.claim.drain() {
            let _ = tx.send(ClaimReply { leases: Vec::new() });
        }
        for tx in self.status.drain() {
            let _ = tx.send(StatusReply::Refused(refusal.clone()));
        }
        for tx in self.list.drain() {
            let _ = tx.send(Err(refusal.clone()));
        }
        for tx in self.workers.drain() {
            let _ = tx.send(Err(refusal.clone()));
        }
        self.renew.drain().for_each(drop);
        self.complete.drain().for_each(drop);
    }
}

/// Adds a result's write: a run of one job's results is one record (nothing is reordered);
/// a sample chunk's, whose stored form is replaced when the chunk is merged (raw while it
/// waits for an earlier one), is a record of its own, overwritten in place.
fn push_result(writes: &mut Vec<Write>, task: protocol::TaskId, output: TaskOutput) {
    if let protocol::TaskStage::Sample(_) = task.stage {
        writes.push(Write::Result(task, output));
        return;
    }
    match writes.last_mut() {
        Some(Write::Results(job, run)) if *job == task.job => run.push((task, output)),
        _ => writes.push(Write::Results(task.job.clone(), vec![(task, output)])),
    }
}

/// Reads back what a restart resumes: every unfinished job with its stored results, and
/// the newest `keep_finished` finished jobs (for status queries; the rest stay in the store).
pub(crate) fn load(store: &Store, keep_finished: usize) -> Result<Vec<Event>, StoreError> {
    let scan = store.jobs()?;
    for (job, e) in &scan.unreadable {
        tracing::error!(job = %job, error = %e, "a stored job record cannot be decoded: the job is not resumed (its record is kept; its status names the damage)");
    }
    if !scan.unreadable.is_empty() {
        tracing::error!(records = scan.unreadable.len(), "stored job records could not be decoded");
    }
    let mut records = scan.records;
    records.sort_by(|a, b| a.created_ms.cmp(&b.created_ms).then_with(|| a.id.cmp(&b.id)));
    let finished = records.iter().filter(|r| r.state.is_terminal()).count();
    let mut skip = finished.saturating_sub(keep_finished);
    let mut out = Vec::new();
    let mut damaged = 0usize;
    for record in records {
        if record.state.is_terminal() {
            if skip > 0 {
                skip -= 1;
                continue;
            }
            out.push(Event::Recover { record, results: Vec::new() });
            continue;
        }
        let mut results = Vec::new();
        let mut unreadable = None;
        let stored = store.results_of(&record.id)?;
        for e in &stored.unreadable {
            damaged += 1;
            tracing::error!(job = %record.id, error = %e, "stored task results cannot be decoded");
            unreadable.get_or_insert_with(|| e.clone());
        }
        for (task, bytes) in stored.results {
            match decode_record::<TaskOutput>(&bytes) {
                Ok(o) => results.push((task, o)),
                Err(e) => {
                    damaged += 1;
                    tracing::error!(job = %record.id, task = %task, error = %e, "a stored task result cannot be decoded");
                    unreadable.get_or_insert_with(|| {
                        format!("the stored result of task {task} cannot be read: {e}")
                    });
                }
            }
        }
        out.push(match unreadable {
            Some(reason) => Event::RecoverFailed { record, reason },
            None => Event::Recover { record, results },
        });
    }
    if damaged > 0 {
        tracing::error!(records = damaged, "stored records could not be decoded; their jobs fail");
    }
    Ok(out)
}

/// What a storage failure left behind: why, and the submissions refused because of it
/// (their records may have reached the disk anyway; recovery deletes them).
struct Degraded {
    error: String,
    refusal: Refused,
    next_try: u64,
    claims: Vec<(u64, oneshot::Sender<ClaimReply>)>,
    /// The workers the dropped engine knew (their leases died with it), kept up to date by
    /// liveliness notifications and handed to the next engine.
    workers: Vec<WorkerInfo>,
}

enum Mode {
    Running(Box<Engine>),
    Degraded(Degraded),
}

struct Actor {
    cfg: EngineConfig,
    store: Store,
    committer: Committer,
    origin: Instant,
    waiters: Waiters,
    /// Refused submissions whose records are deleted before the next replay.
    undo: Vec<JobId>,
}

impl Actor {
    fn now(&self) -> u64 {
        self.origin.elapsed().as_millis() as u64
    }

    /// Hands the engine's commands to the commit thread, which writes them, flushes, and
    /// only then answers and publishes. Leases and renewals acknowledge nothing, so they are
    /// answered at once: a lease on a task that a failed batch created is fenced off by the
    /// next epoch.
    fn execute(&mut self, meshes: Vec<Write>, cmds: Vec<Command>) {
        // The submissions' meshes first: the flush that answers them covers both.
        let mut batch = Batch { writes: meshes, items: Vec::new() };
        for c in cmds {
            match c {
                Command::Reply { token, reply } => {
                    batch.items.extend(self.waiters.deliver_or_defer(token, reply));
                }
                Command::Publish { job, event } => batch.items.push(Deferred::Publish(job, event)),
                Command::PersistJob(rec) => batch.writes.push(Write::Job(rec)),
                Command::PersistResult { task, output } => {
                    push_result(&mut batch.writes, task, output)
                }
                Command::PersistGraspSet { job, created_ms: _, set } => {
                    batch.writes.push(Write::GraspSet(job, set))
                }
            }
        }
        if !batch.writes.is_empty() || !batch.items.is_empty() {
            self.committer.send(batch);
        }
    }

    /// Batches the commit thread could not make durable: nothing of them is acknowledged.
    fn unanswered(&mut self, batches: Vec<Batch>, refusal: &Refused) {
        let undo = unwind(batches, refusal);
        self.undo.extend(undo);
    }

    fn degrade(&mut self, e: &StoreError, engine: &Engine) -> Degraded {
        let refusal = e.refused();
        tracing::error!(
            error = %e,
            "storage failed: nothing of the current batch is acknowledged; the engine is \
             dropped and rebuilt from the database once it takes writes again"
        );
        self.waiters.fail_all(&refusal);
        // Wait until the commit thread has answered or handed back every batch of this
        // engine (what it hands back is unwound as it arrives): the store is then idle for
        // the recovery, and later batches belong to the next engine.
        self.committer.fence();
        let workers =
            engine.worker_infos().into_iter().map(|w| WorkerInfo { busy: 0, ..w }).collect();
        Degraded {
            error: e.to_string(),
            refusal,
            next_try: self.now() + RECOVER_EVERY_MS,
            claims: Vec::new(),
            workers,
        }
    }

    /// Answers a request while degraded (no engine).
    fn answer_degraded(&self, d: &mut Degraded, req: Request) {
        match req {
            Request::Submit { reply, .. } => {
                let _ = reply.send(SubmitReply::Refused(d.refusal.clone()));
            }
            Request::Claim { wait_until, reply, .. } => {
                if d.claims.len() < self.cfg.max_parked_claims {
                    d.claims.push((wait_until, reply));
                } else {
                    let _ = reply.send(ClaimReply { leases: Vec::new() });
                }
            }
            Request::Renew { req, reply } => {
                // The leases die with the dropped engine (recovery takes a new epoch).
                let _ = reply.send(RenewReply { valid: vec![false; req.leases.len()] });
            }
            Request::Complete { reply, .. } => drop(reply),
            Request::Cancel { reply, .. } => {
                let _ = reply.send(StatusReply::Refused(d.refusal.clone()));
            }
            Request::Status { job, reply } => {
                let r = match self.store.get_job(&job) {
                    Ok(Some(rec)) if !self.undo.contains(&job) => {
                        StatusReply::Status(status_of_record(&rec))
                    }
                    _ => StatusReply::Refused(d.refusal.clone()),
                };
                let _ = reply.send(r);
            }
            Request::List { reply } => {
                let _ = reply.send(self.stored_list().map_err(|_| d.refusal.clone()));
            }
            Request::Workers { reply } => {
                let _ = reply.send(Ok(WorkerList { workers: d.workers.clone() }));
            }
        }
    }

    /// Recent jobs as the store has them (what `list` answers while degraded).
    fn stored_list(&self) -> Result<JobList, StoreError> {
        let mut records: Vec<JobRecord> =
            self.store.jobs()?.records.into_iter().filter(|r| !self.undo.contains(&r.id)).collect();
        records.sort_by(|a, b| b.created_ms.cmp(&a.created_ms).then_with(|| b.id.cmp(&a.id)));
        Ok(JobList { jobs: records.iter().take(LIST_LEN).map(status_of_record).collect() })
    }

    /// Recovers as a restart does; the new engine, or why not yet.
    fn try_recover(&mut self) -> Result<Engine, StoreError> {
        self.store.reopen()?;
        let epoch = self.store.next_epoch()?;
        for job in &self.undo {
            self.store.delete_job(job)?;
        }
        self.store.flush()?;
        let events = load(&self.store, self.cfg.max_finished_jobs)?;
        self.undo.clear();
        let mut engine = Engine::new(self.cfg.clone(), epoch);
        let now = self.now();
        let resumed = events.len();
        for e in events {
            engine.handle(now, e);
        }
        tracing::warn!(
            epoch,
            jobs = resumed,
            "storage recovered: the engine was rebuilt from the database"
        );
        Ok(engine)
    }

    fn run(mut self, engine: Engine, rx: flume::Receiver<Input>) {
        let mut mode = Mode::Running(Box::new(engine));
        let mut running = true;
        while running {
            let now = self.now();
            let wake = match &mode {
                Mode::Running(e) => e.next_wakeup(),
                Mode::Degraded(d) => d.claims.iter().map(|c| c.0).chain([d.next_try]).min(),
            };
            let wait = wake.map(|t| t.saturating_sub(now)).unwrap_or(100).clamp(1, 100);
            let first = match rx.recv_timeout(Duration::from_millis(wait)) {
                Ok(i) => Some(i),
                Err(flume::RecvTimeoutError::Timeout) => None,
                Err(flume::RecvTimeoutError::Disconnected) => break,
            };
            let mut batch: Vec<Input> = first.into_iter().collect();
            while batch.len() < 512 {
                match rx.try_recv() {
                    Ok(i) => batch.push(i),
                    Err(_) => break,
                }
            }
            mode = match mode {
                Mode::Running(mut engine) => {
                    let t = self.now();
                    let mut failure = None;
                    let mut unanswered = Vec::new();
                    let mut meshes = Vec::new();
                    for input in batch {
                        match input {
                            Input::Call(mut req) => {
                                if let Request::Submit { mesh, .. } = &mut req {
                                    meshes.extend(mesh.take().map(Write::Mesh));
                                }
                                let e = self.waiters.event(req);
                                engine.handle(t, e);
                            }
                            Input::Notify(e) => engine.handle(t, e),
                            Input::Metrics(reply) => {
                                let _ = reply.send(Some(engine.metrics()));
                            }
                            Input::Stop => running = false,
                            Input::CommitFailed { error, batches } => {
                                failure.get_or_insert(error);
                                unanswered.extend(batches);
                            }
                            Input::Uncommitted(batches) => unanswered.extend(batches),
                        }
                    }
                    let refusal = failure.as_ref().map(StoreError::refused);
                    self.unanswered(unanswered, refusal.as_ref().unwrap_or(&storage_failed()));
                    if let Some(e) = failure {
                        // A flush failed: this engine is ahead of the disk.
                        Mode::Degraded(self.degrade(&e, &engine))
                    } else {
                        engine.tick(self.now());
                        let cmds = engine.take_commands();
                        self.execute(meshes, cmds);
                        match self.store.fault() {
                            // A write failed (here or in an upload): sled refuses every
                            // write now, so stop before the next batch is lost.
                            Some(f) => Mode::Degraded(self.degrade(&StoreError::Fault(f), &engine)),
                            None => Mode::Running(engine),
                        }
                    }
                }
                Mode::Degraded(mut d) => {
                    for input in batch {
                        match input {
                            Input::Call(req) => self.answer_degraded(&mut d, req),
                            Input::Notify(e) => {
                                note_liveliness(&mut d.workers, self.cfg.max_workers, e)
                            }
                            Input::Metrics(reply) => {
                                let _ = reply.send(None);
                            }
                            Input::Stop => running = false,
                            Input::CommitFailed { batches, .. } | Input::Uncommitted(batches) => {
                                let refusal = d.refusal.clone();
                                self.unanswered(batches, &refusal)
                            }
                        }
                    }
                    let now = self.now();
                    let (due, keep): (Vec<_>, Vec<_>) =
                        d.claims.drain(..).partition(|(until, _)| *until <= now);
                    d.claims = keep;
                    for (_, tx) in due {
                        let _ = tx.send(ClaimReply { leases: Vec::new() });
                    }
                    if running && now >= d.next_try {
                        match self.try_recover() {
                            Ok(mut engine) => {
                                let t = self.now();
                                for w in d.workers.iter().filter(|w| w.alive) {
                                    engine.handle(t, Event::WorkerUp(w.worker.clone()));
                                }
                                for (_, tx) in d.claims.drain(..) {
                                    let _ = tx.send(ClaimReply { leases: Vec::new() });
                                }
                                engine.tick(self.now());
                                let cmds = engine.take_commands();
                                self.execute(Vec::new(), cmds);
                                Mode::Running(Box::new(engine))
                            }
                            Err(e) if e.kind() == FaultKind::Stuck => {
                                // Everything acknowledged is durable, so ending the process
                                // loses nothing; a restart replays exactly as this would.
                                tracing::error!(
                                    error = %e,
                                    code = EXIT_STORAGE_STUCK,
                                    "exiting: the database cannot be reopened in this process; \
                                     start the coordinator again to resume (a service manager \
                                     does so by itself)"
                                );
                                std::process::exit(EXIT_STORAGE_STUCK);
                            }
                            Err(e) => {
                                if e.to_string() != d.error {
                                    tracing::warn!(error = %e, "storage still failing; retrying every 500 ms");
                                    d.error = e.to_string();
                                    d.refusal = e.refused();
                                }
                                d.next_try = now + RECOVER_EVERY_MS;
                                Mode::Degraded(d)
                            }
                        }
                    } else {
                        Mode::Degraded(d)
                    }
                }
            };
        }
        tracing::info!("engine stopped");
    }
}

/// The refusal for a batch that was not made durable when no failure of its own is at hand.
fn storage_failed() -> Refused {
    Refused {
        code: protocol::msg::Refusal::StorageFailed,
        message: "storage failed: nothing was recorded".into(),
        retry_after_ms: Some(1000),
    }
}

/// A worker joined or left while degraded.
fn note_liveliness(workers: &mut Vec<WorkerInfo>, cap: usize, e: Event) {
    let (id, alive) = match e {
        Event::WorkerUp(id) => (id, true),
        Event::WorkerDown(id) => (id, false),
        _ => return,
    };
    if let Some(w) = workers.iter_mut().find(|w| w.worker == id) {
        w.alive = alive;
    } else if alive && workers.len() < cap {
        workers.push(WorkerInfo { worker: id, alive, slots: 0, busy: 0, completed: 0 });
    }
}

/// Starts the engine thread on `engine` (already fed the recovered jobs). Publications go
/// to `events`; `origin` is the clock shared with the callers' long-poll deadlines.
pub(crate) fn spawn(
    engine: Engine,
    cfg: EngineConfig,
    store: Store,
    events: mpsc::UnboundedSender<(JobId, JobEvent)>,
    origin: Instant,
) -> (EngineHandle, std::thread::JoinHandle<()>) {
    let (tx, rx) = flume::unbounded::<Input>();
    let committer = Committer::spawn(store.clone(), events, &tx);
    let handle = EngineHandle { tx };
    let actor = Actor { cfg, store, committer, origin, waiters: Waiters::new(), undo: Vec::new() };
    let thread = std::thread::Builder::new()
        .name("dnaas-engine".into())
        .spawn(move || actor.run(engine, rx))
        .unwrap_or_else(|e| {
            // ok: failing to start a thread at start-up is fatal and has no recovery.
            panic!("cannot start the engine thread: {e}")
        });
    (handle, thread)
}

#[cfg(test)]
mod tests {
    //! The storage-failure rule with a real sled store wrapped so that its flush can be made
    //! to fail (a full disk): nothing of a failed batch is acknowledged or published, a
    //! refused submission never runs, and the thread recovers by itself.

    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    use std::sync::{Arc, Mutex};

    use planner::mesh::MeshHash;
    use protocol::msg::{GraspSetEntry, JobState, Refusal, ResultAck, TaskOutcome, TaskResult};
    use protocol::{JobId, ParamsHash, RECORD_VERSION, TaskId, encode_record};

    use super::*;
    use crate::engine::{EngineConfig, JobKind, JobRecord};
    use crate::store::{
        Fault, FaultKind, MeshMeta, ResultScan, SledStore, Storage, StoreConfig, StoreError,
    };

    /// Sled, with a switch that makes `flush` fail as a full disk does (and, like sled,
    /// refuse later writes until reopened).
    struct FlakyFlush {
        inner: Arc<SledStore>,
        dir: std::path::PathBuf,
        fail: AtomicBool,
        fault: Mutex<Option<Fault>>,
        flushes: AtomicUsize,
        /// `put_results` calls: the records of several results written.
        batches: AtomicUsize,
        /// While set, a flush waits (a slow disk) until it is cleared.
        hold: (Mutex<bool>, std::sync::Condvar),
    }

    impl FlakyFlush {
        fn full(&self) -> Fault {
            Fault { kind: FaultKind::Full, path: self.dir.clone(), detail: "injected".into() }
        }
        fn check(&self) -> Result<(), StoreError> {
            match self.fault.lock().unwrap().clone() {
                Some(f) => Err(StoreError::Fault(f)),
                None => Ok(()),
            }
        }
    }

    impl Storage for FlakyFlush {
        fn flush(&self) -> Result<(), StoreError> {
            self.flushes.fetch_add(1, Ordering::SeqCst);
            let (held, cv) = &self.hold;
            let mut h = held.lock().unwrap();
            while *h {
                h = cv.wait(h).unwrap();
            }
            drop(h);
            self.check()?;
            if self.fail.load(Ordering::SeqCst) {
                *self.fault.lock().unwrap() = Some(self.full());
                return Err(StoreError::Fault(self.full()));
            }
            self.inner.flush()
        }
        fn fault(&self) -> Option<Fault> {
            self.fault.lock().unwrap().clone()
        }
        fn reopen(&self) -> Result<(), StoreError> {
            if self.fail.load(Ordering::SeqCst) {
                return Err(StoreError::Fault(self.full()));
            }
            self.inner.reopen()?;
            *self.fault.lock().unwrap() = None;
            Ok(())
        }
        fn put_mesh(&self, hash: &MeshHash, blob: &[u8]) -> Result<(), StoreError> {
            self.check()?;
            self.inner.put_mesh(hash, blob)
        }
        fn put_mesh_meta(&self, hash: &MeshHash, meta: &MeshMeta) -> Result<(), StoreError> {
            self.check()?;
            self.inner.put_mesh_meta(hash, meta)
        }
        fn put_mesh_name(&self, hash: &MeshHash, name: &str) -> Result<(), StoreError> {
            self.check()?;
            self.inner.put_mesh_name(hash, name)
        }
        fn mesh_name(&self, hash: &MeshHash) -> Result<Option<String>, StoreError> {
            self.inner.mesh_name(hash)
        }
        fn list_meshes(&self) -> Result<Vec<(MeshHash, Option<MeshMeta>)>, StoreError> {
            self.inner.list_meshes()
        }
        fn has_mesh(&self, hash: &MeshHash) -> Result<bool, StoreError> {
            self.inner.has_mesh(hash)
        }
        fn get_mesh(&self, hash: &MeshHash) -> Result<Option<Vec<u8>>, StoreError> {
            self.inner.get_mesh(hash)
        }
        fn put_grasp_set(
            &self,
            mesh: &MeshHash,
            params: &ParamsHash,
            job: &JobId,
            created_ms: u64,
            set: &[u8],
        ) -> Result<(), StoreError> {
            self.check()?;
            self.inner.put_grasp_set(mesh, params, job, created_ms, set)
        }
        fn get_grasp_set(
            &self,
            mesh: &MeshHash,
            params: &ParamsHash,
        ) -> Result<Option<Vec<u8>>, StoreError> {
            self.inner.get_grasp_set(mesh, params)
        }
        fn list_grasp_sets(&self, mesh: &MeshHash) -> Result<Vec<GraspSetEntry>, StoreError> {
            self.inner.list_grasp_sets(mesh)
        }
        fn put_job(&self, job: &JobRecord) -> Result<(), StoreError> {
            self.check()?;
            self.inner.put_job(job)
        }
        fn get_job(&self, job: &JobId) -> Result<Option<JobRecord>, StoreError> {
            self.inner.get_job(job)
        }
        fn delete_job(&self, job: &JobId) -> Result<(), StoreError> {
            self.check()?;
            self.inner.delete_job(job)
        }
        fn jobs(&self) -> Result<crate::store::JobScan, StoreError> {
            self.inner.jobs()
        }
        fn put_result(&self, task: &TaskId, output: &[u8]) -> Result<(), StoreError> {
            self.check()?;
            self.inner.put_result(task, output)
        }
        fn put_results(
            &self,
            job: &JobId,
            results: Vec<protocol::msg::StoredResult>,
        ) -> Result<(), StoreError> {
            self.check()?;
            self.batches.fetch_add(1, Ordering::SeqCst);
            self.inner.put_results(job, results)
        }
        fn results_of(&self, job: &JobId) -> Result<crate::store::ResultScan, StoreError> {
            self.inner.results_of(job)
        }
        fn delete_results_of(&self, job: &JobId) -> Result<(), StoreError> {
            self.check()?;
            self.inner.delete_results_of(job)
        }
        fn next_epoch(&self) -> Result<u32, StoreError> {
            self.check()?;
            self.inner.next_epoch()
        }
    }

    fn noop_job(id: &str, tasks: u32) -> JobRecord {
        JobRecord {
            id: JobId::new(id).unwrap(),
            kind: JobKind::Noop { tasks },
            state: JobState::Queued,
            error: None,
            created_ms: 0,
            progress: Vec::new(),
        }
    }

    struct Rig {
        _dir: tempfile::TempDir,
        flaky: Arc<FlakyFlush>,
        engine: EngineHandle,
        events: mpsc::UnboundedReceiver<(JobId, JobEvent)>,
        thread: Option<std::thread::JoinHandle<()>>,
    }

    impl Rig {
        fn new() -> Rig {
            let dir = tempfile::tempdir().unwrap();
            let cfg = StoreConfig::new(dir.path().join("db"));
            let (inner, _) = SledStore::open(&cfg).unwrap();
            let flaky = Arc::new(FlakyFlush {
                inner,
                dir: cfg.dir.clone(),
                fail: AtomicBool::new(false),
                fault: Mutex::new(None),
                flushes: AtomicUsize::new(0),
                batches: AtomicUsize::new(0),
                hold: (Mutex::new(false), std::sync::Condvar::new()),
            });
            let store: Store = flaky.clone();
            let epoch = store.next_epoch().unwrap();
            let (tx, events) = mpsc::unbounded_channel();
            let ecfg = EngineConfig::default();
            let (engine, thread) =
                spawn(Engine::new(ecfg.clone(), epoch), ecfg, store, tx, Instant::now());
            Rig { _dir: dir, flaky, engine, events, thread: Some(thread) }
        }

        /// Submits until accepted (the thread recovers within a second or so).
        async fn submit_until_accepted(&self, record: JobRecord) -> JobId {
            let deadline = Instant::now() + Duration::from_secs(20);
            loop {
                match self.engine.submit(record.clone(), None).await.unwrap() {
                    SubmitReply::Accepted { job, .. } => return job,
                    SubmitReply::Refused(r) => {
                        assert_eq!(r.code, Refusal::StorageFull, "{r:?}");
                        assert!(Instant::now() < deadline, "never recovered: {r:?}");
                        tokio::time::sleep(Duration::from_millis(50)).await;
                    }
                    other => panic!("{other:?}"),
                }
            }
        }

        fn published(&mut self) -> Vec<(JobId, JobEvent)> {
            let mut out = Vec::new();
            while let Ok(e) = self.events.try_recv() {
                out.push(e);
            }
            out
        }
    }

    impl Drop for Rig {
        fn drop(&mut self) {
            self.engine.stop();
            if let Some(t) = self.thread.take() {
                let _ = t.join();
            }
        }
    }

    /// One request carrying a no-op result for each lease.
    fn done(leases: &[protocol::msg::Lease]) -> CompleteRequest {
        let results = leases
            .iter()
            .map(|l| TaskResult {
                task: l.task.clone(),
                attempt: l.attempt,
                outcome: TaskOutcome::Done(TaskOutput::Noop),
            })
            .collect();
        CompleteRequest { worker: worker(), results }
    }

    fn worker() -> WorkerId {
        WorkerId::new("w").unwrap()
    }

    #[tokio::test(flavor = "multi_thread")]
    async fn a_failed_flush_refuses_the_submission_and_it_never_runs_later() {
        let mut rig = Rig::new();
        rig.flaky.fail.store(true, Ordering::SeqCst);
        let started = Instant::now();
        match rig.engine.submit(noop_job("lost", 3), None).await.unwrap() {
            SubmitReply::Refused(r) => {
                assert_eq!(r.code, Refusal::StorageFull, "{r:?}");
                assert!(r.message.contains("full"), "{}", r.message);
            }
            other => panic!("a submission was acknowledged although its flush failed: {other:?}"),
        }
        assert!(
            started.elapsed() < Duration::from_secs(2),
            "the refusal took {:?}",
            started.elapsed()
        );
        // While the disk stays full every submission is refused at once, nothing is published.
        match rig.engine.submit(noop_job("also-lost", 1), None).await.unwrap() {
            SubmitReply::Refused(r) => assert_eq!(r.code, Refusal::StorageFull),
            other => panic!("{other:?}"),
        }
        assert!(rig.published().is_empty(), "an event was published for an undurable batch");

        // Space returns: the thread recovers by itself; the refused jobs do not exist.
        rig.flaky.fail.store(false, Ordering::SeqCst);
        let before = rig.flaky.flushes.load(Ordering::SeqCst);
        let kept = rig.submit_until_accepted(noop_job("kept", 1)).await;
        assert_eq!(kept.as_str(), "kept");
        assert!(rig.flaky.flushes.load(Ordering::SeqCst) > before, "acknowledged before a flush");
        assert!(
            rig.flaky.inner.get_job(&kept).unwrap().is_some(),
            "the accepted job is not stored"
        );
        for ghost in ["lost", "also-lost"] {
            let id = JobId::new(ghost).unwrap();
            assert!(
                rig.flaky.inner.get_job(&id).unwrap().is_none(),
                "refused job {ghost} is stored"
            );
            match rig.engine.status(id).await.unwrap() {
                StatusReply::Refused(r) => assert_eq!(r.code, Refusal::UnknownJob),
                StatusReply::Status(s) => panic!("refused job {ghost} exists: {s:?}"),
            }
        }
        // Its lone task runs and the job finishes.
        let leases = rig.engine.claim(worker(), 4, 4, 0).await.unwrap().leases;
        assert_eq!(leases.len(), 1, "only the accepted job has work: {leases:?}");
    }

    /// Leasing never waits for the disk, and a result is acknowledged only after the flush
    /// that recorded it, however slow.
    #[tokio::test(flavor = "multi_thread")]
    async fn leases_are_granted_during_a_slow_flush_and_results_wait_for_it() {
        let rig = Rig::new();
        rig.submit_until_accepted(noop_job("slow", 4)).await;
        let first = rig.engine.claim(worker(), 2, 4, 0).await.unwrap().leases;
        assert_eq!(first.len(), 2);
        let set_hold = |on: bool| {
            *rig.flaky.hold.0.lock().unwrap() = on;
            rig.flaky.hold.1.notify_all();
        };
        set_hold(true);
        let flushes = rig.flaky.flushes.load(Ordering::SeqCst);
        let engine = rig.engine.clone();
        let req = done(&first);
        let mut acked = tokio::spawn(async move { engine.complete(req).await });
        // Wait until the commit thread is inside the flush of those results.
        let deadline = Instant::now() + Duration::from_secs(10);
        while rig.flaky.flushes.load(Ordering::SeqCst) == flushes {
            assert!(Instant::now() < deadline, "the results were never flushed");
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        // The flush is stuck; leases still come at once.
        let more =
            tokio::time::timeout(Duration::from_secs(5), rig.engine.claim(worker(), 2, 4, 0))
                .await
                .expect("a claim waited for the flush")
                .unwrap()
                .leases;
        assert_eq!(more.len(), 2, "{more:?}");
        assert!(
            tokio::time::timeout(Duration::from_millis(200), &mut acked).await.is_err(),
            "results were acknowledged before their flush returned"
        );
        set_hold(false);
        let acks = acked.await.unwrap().unwrap().acks;
        assert_eq!(acks, [ResultAck::Accepted; 2]);
    }

    #[tokio::test(flavor = "multi_thread")]
    async fn after_a_failed_flush_a_retried_result_is_not_taken_as_a_duplicate() {
        let mut rig = Rig::new();
        let job = rig.submit_until_accepted(noop_job("j", 2)).await;
        let leases = rig.engine.claim(worker(), 2, 2, 0).await.unwrap().leases;
        assert_eq!(leases.len(), 2);
        let req = |l: &protocol::msg::Lease| done(std::slice::from_ref(l));
        rig.flaky.fail.store(true, Ordering::SeqCst);
        // The result cannot be made durable: no acknowledgement at all.
        assert!(rig.engine.complete(req(&leases[0])).await.is_err(), "a result was acknowledged");
        // The worker retries while the disk is full: still no acknowledgement.
        assert!(rig.engine.complete(req(&leases[0])).await.is_err());
        rig.flaky.fail.store(false, Ordering::SeqCst);
        // After recovery the retry is fenced off (a new epoch), never `Duplicate`: the result
        // was not kept, so the task runs again.
        let deadline = Instant::now() + Duration::from_secs(20);
        let reply = loop {
            if let Ok(r) = rig.engine.complete(req(&leases[0])).await {
                break r;
            }
            assert!(Instant::now() < deadline, "no reply after recovery");
            tokio::time::sleep(Duration::from_millis(50)).await;
        };
        assert_eq!(reply.acks, [ResultAck::Stale], "the retried result after a failed flush");
        assert!(rig.published().iter().all(|(_, e)| !matches!(e, JobEvent::Done { .. })));
        // The job still finishes (the task runs again unless its result reached the disk).
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            match rig.engine.status(job.clone()).await.unwrap() {
                StatusReply::Status(s) if s.state == JobState::Done => break,
                StatusReply::Status(_) => {}
                other => panic!("{other:?}"),
            }
            assert!(Instant::now() < deadline, "the job did not finish after recovery");
            for l in rig.engine.claim(worker(), 2, 2, 0).await.unwrap().leases {
                let acks = rig.engine.complete(req(&l)).await.unwrap().acks;
                assert_eq!(acks, [ResultAck::Accepted]);
            }
        }
        let stored = rig.flaky.inner.get_job(&job).unwrap().unwrap();
        assert_eq!(stored.state, JobState::Done, "done in memory but not on disk");
        assert!(rig.published().iter().any(|(_, e)| matches!(e, JobEvent::Done { .. })));
    }

    /// Every job that ends leaves no task results in the store (a no-op job has no grasp set
    /// whose write used to drop them, and a cancelled one neither).
    #[tokio::test(flavor = "multi_thread")]
    async fn ended_jobs_leave_no_task_results_behind() {
        let rig = Rig::new();
        let finished = rig.submit_until_accepted(noop_job("done", 3)).await;
        let cancelled = rig.submit_until_accepted(noop_job("cancelled", 3)).await;
        let leases = rig.engine.claim(worker(), 4, 4, 0).await.unwrap().leases;
        assert_eq!(leases.len(), 4, "{leases:?}");
        // All four in one request: one ack each, in order.
        let acks = rig.engine.complete(done(&leases)).await.unwrap().acks;
        assert_eq!(acks, [ResultAck::Accepted; 4]);
        assert!(
            !rig.flaky.inner.results_of(&cancelled).unwrap().results.is_empty(),
            "no result stored"
        );
        rig.engine.cancel(cancelled.clone()).await.unwrap();
        match rig.engine.status(finished.clone()).await.unwrap() {
            StatusReply::Status(s) => assert_eq!(s.state, JobState::Done, "{s:?}"),
            other => panic!("{other:?}"),
        }
        for job in [&finished, &cancelled] {
            assert_eq!(
                rig.flaky.inner.results_of(job).unwrap(),
                ResultScan::default(),
                "{job} kept results"
            );
        }
    }

    /// Runs of one job's results share a record; a sample chunk's result, which merging
    /// replaces, and anything written in between end a run.
    #[test]
    fn results_share_a_record_per_run_of_one_job_but_sample_chunks_keep_their_own() {
        let task = |job: &str, stage, chunk| TaskId { job: JobId::new(job).unwrap(), stage, chunk };
        let noop = |job, chunk| task(job, protocol::TaskStage::Noop, chunk);
        let mut writes = Vec::new();
        for t in [noop("a", 0), noop("a", 1), task("a", protocol::TaskStage::Sample(0), 2)] {
            push_result(&mut writes, t, TaskOutput::Noop);
        }
        push_result(&mut writes, noop("a", 3), TaskOutput::Noop);
        push_result(&mut writes, noop("b", 0), TaskOutput::Noop);
        writes.push(Write::Job(noop_job("b", 3)));
        push_result(&mut writes, noop("b", 1), TaskOutput::Noop);
        let shape: Vec<String> = writes
            .iter()
            .map(|w| match w {
                Write::Results(job, run) => format!("{job}x{}", run.len()),
                Write::Result(t, _) => format!("own {t}"),
                Write::Job(r) => format!("job {}", r.id),
                _ => "other".into(),
            })
            .collect();
        assert_eq!(shape, ["ax2", "own sample-0/a/2", "ax1", "bx1", "job b", "bx1"]);
    }

    /// One request's results are one record per job (not one per task), and a replay reads
    /// them back with records of one result, the layout of older databases.
    #[tokio::test(flavor = "multi_thread")]
    async fn a_requests_results_are_one_record_per_job_and_replay_with_older_records() {
        let rig = Rig::new();
        let a = rig.submit_until_accepted(noop_job("a", 8)).await;
        let b = rig.submit_until_accepted(noop_job("b", 8)).await;
        let leases = rig.engine.claim(worker(), 12, 12, 0).await.unwrap().leases;
        assert_eq!(leases.len(), 12, "{leases:?}");
        let of = |job: &JobId| leases.iter().filter(|l| l.task.job == *job).count();
        assert!(of(&a) > 0 && of(&b) > 0, "{leases:?}");
        // All but a's last, so that neither job ends (an ended job's results are dropped).
        let last_of_a = leases.iter().rposition(|l| l.task.job == a).unwrap();
        let mut leases = leases;
        leases.remove(last_of_a);
        let acks = rig.engine.complete(done(&leases)).await.unwrap().acks;
        assert_eq!(acks, [ResultAck::Accepted; 11]);
        // Leases come job by job, so the request holds one run of each job's results.
        assert_eq!(rig.flaky.batches.load(Ordering::SeqCst), 2);
        // A result stored as its own record, as an older build did (b's task 7 is unleased).
        let old = TaskId { job: b.clone(), stage: protocol::TaskStage::Noop, chunk: 7 };
        assert!(!leases.iter().any(|l| l.task == old), "{leases:?}");
        rig.flaky.inner.put_result(&old, &encode_record(&TaskOutput::Noop)).unwrap();
        let store: Store = rig.flaky.clone();
        let events = load(&store, 10).unwrap();
        let mut recovered = std::collections::BTreeMap::new();
        for e in events {
            match e {
                Event::Recover { record, results } => {
                    let mut tasks: Vec<TaskId> = results.into_iter().map(|(t, _)| t).collect();
                    tasks.sort();
                    recovered.insert(record.id, tasks);
                }
                other => panic!("{other:?}"),
            }
        }
        let leased = |job: &JobId| -> Vec<TaskId> {
            leases.iter().filter(|l| l.task.job == *job).map(|l| l.task.clone()).collect()
        };
        let mut want_b = leased(&b);
        want_b.push(old);
        want_b.sort();
        assert_eq!(recovered.get(&a), Some(&leased(&a)));
        assert_eq!(recovered.get(&b), Some(&want_b));
    }

    /// A record of several results that does not decode fails its job at replay with the
    /// reason, like a record of one; the other jobs resume and the bytes stay.
    #[test]
    fn an_unreadable_record_of_several_results_fails_its_job_at_replay() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = StoreConfig::new(dir.path().join("db"));
        let task = |job: &str, chunk| TaskId {
            job: JobId::new(job).unwrap(),
            stage: protocol::TaskStage::Noop,
            chunk,
        };
        {
            let (store, _) = SledStore::open(&cfg).unwrap();
            for j in ["bad", "good"] {
                store.put_job(&noop_job(j, 3)).unwrap();
                let results = (0..2)
                    .map(|c| protocol::msg::StoredResult {
                        task: task(j, c),
                        output: encode_record(&TaskOutput::Noop),
                    })
                    .collect();
                store.put_results(&JobId::new(j).unwrap(), results).unwrap();
            }
            store.flush().unwrap();
        }
        {
            // Damage bad's record under sled's own key: the job id, NUL, the mark 0xff, an id.
            let db = sled::open(&cfg.dir).unwrap();
            let tree = db.open_tree("task_results").unwrap();
            let key = tree.scan_prefix(b"bad\0").keys().next().unwrap().unwrap();
            assert_eq!(key[4], 0xff, "{key:?}");
            tree.insert(key, &[RECORD_VERSION, 0xff, 0xfe][..]).unwrap();
            db.flush().unwrap();
        }
        let (store, _) = SledStore::open(&cfg).unwrap();
        let scan = store.results_of(&JobId::new("bad").unwrap()).unwrap();
        assert_eq!((scan.results.len(), scan.unreadable.len()), (0, 1), "{scan:?}");
        let store: Store = store;
        let events = load(&store, 10).unwrap();
        bad_fails_and_good_resumes(&events, "several task results cannot be read", 2);
        let bad = JobId::new("bad").unwrap();
        assert_eq!(store.results_of(&bad).unwrap().unreadable.len(), 1, "replay removed the bytes");
        store.delete_results_of(&bad).unwrap();
        assert_eq!(store.results_of(&bad).unwrap(), ResultScan::default());
        let good = store.results_of(&JobId::new("good").unwrap()).unwrap();
        assert_eq!(good.results.len(), 2, "{good:?}");
    }

    /// The replay of jobs "bad" and "good": bad fails with a reason containing `why`, good
    /// resumes with `results` results.
    fn bad_fails_and_good_resumes(events: &[Event], why: &str, results: usize) {
        assert_eq!(events.len(), 2, "{events:?}");
        for e in events {
            match e {
                Event::RecoverFailed { record, reason } => {
                    assert_eq!(record.id.as_str(), "bad");
                    assert!(reason.contains(why), "{reason}");
                }
                Event::Recover { record, results: r } => {
                    assert_eq!(record.id.as_str(), "good");
                    assert_eq!(r.len(), results);
                }
                other => panic!("{other:?}"),
            }
        }
    }

    /// A stored result that does not decode is never dropped quietly: replay fails its job
    /// with the reason (and leaves the other jobs, and the result's bytes, alone).
    #[test]
    fn an_unreadable_stored_result_fails_its_job_at_replay() {
        let dir = tempfile::tempdir().unwrap();
        let (store, _) = SledStore::open(&StoreConfig::new(dir.path().join("db"))).unwrap();
        let (bad, good) = (noop_job("bad", 2), noop_job("good", 2));
        store.put_job(&bad).unwrap();
        store.put_job(&good).unwrap();
        let task = |job: &JobRecord| TaskId {
            job: job.id.clone(),
            stage: protocol::TaskStage::Noop,
            chunk: 0,
        };
        store.put_result(&task(&good), &encode_record(&TaskOutput::Noop)).unwrap();
        store.put_result(&task(&bad), &[RECORD_VERSION, 0xff, 0xff]).unwrap();
        let store: Store = store;
        let events = load(&store, 10).unwrap();
        bad_fails_and_good_resumes(
            &events,
            "the stored result of task noop/bad/0 cannot be read",
            1,
        );
        assert_eq!(store.results_of(&bad.id).unwrap().results.len(), 1, "replay removed the bytes");
        // The engine fails it, durably, with the reason.
        let mut engine = Engine::new(EngineConfig::default(), 1);
        for e in events {
            engine.handle(0, e);
        }
        let failed = engine.take_commands().into_iter().find_map(|c| match c {
            Command::PersistJob(r) if r.id == bad.id => Some(r),
            _ => None,
        });
        let failed = failed.expect("the failed job is persisted");
        assert_eq!(failed.state, JobState::Failed);
        assert!(failed.error.unwrap_or_default().contains("cannot be read"));
    }

    /// A job record that does not decode no longer stops the start: it is reported and left
    /// out of the replay, its bytes stay, and the other jobs resume.
    #[test]
    fn an_unreadable_job_record_is_reported_not_replayed_and_kept() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = StoreConfig::new(dir.path().join("db"));
        {
            let (store, _) = SledStore::open(&cfg).unwrap();
            store.put_job(&noop_job("good", 2)).unwrap();
            store.flush().unwrap();
        }
        let garbage = [RECORD_VERSION, 0xff, 0xfe, 0xfd];
        {
            // Damage one record as a bad disk or an older build might, under sled's own key.
            let db = sled::open(&cfg.dir).unwrap();
            db.open_tree("jobs").unwrap().insert(b"bad", &garbage[..]).unwrap();
            db.flush().unwrap();
        }
        let (store, _) = SledStore::open(&cfg).unwrap();
        let scan = store.jobs().unwrap();
        assert_eq!(scan.records.len(), 1, "{:?}", scan.records);
        assert_eq!(scan.unreadable.len(), 1, "{:?}", scan.unreadable);
        assert_eq!(scan.unreadable[0].0, "bad");
        let store: Store = store;
        let events = load(&store, 10).unwrap();
        assert_eq!(events.len(), 1, "{events:?}");
        assert!(
            matches!(&events[0], Event::Recover { record, .. } if record.id.as_str() == "good"),
            "{events:?}"
        );
        // Reading it says what is wrong; the bytes were not touched.
        let bad = JobId::new("bad").unwrap();
        match store.get_job(&bad) {
            Err(StoreError::Decode { key, .. }) => assert_eq!(key, "jobs/bad"),
            other => panic!("{other:?}"),
        }
        drop(store);
        let db = sled::open(&cfg.dir).unwrap();
        let kept = db.open_tree("jobs").unwrap().get(b"bad").unwrap().unwrap();
        assert_eq!(&kept[..], &garbage[..], "the damaged record was changed");
    }

    #[tokio::test(flavor = "multi_thread")]
    async fn a_degraded_thread_answers_at_once_and_renewals_report_leases_lost() {
        let rig = Rig::new();
        rig.submit_until_accepted(noop_job("r", 1)).await;
        let lease = rig.engine.claim(worker(), 1, 1, 0).await.unwrap().leases.remove(0);
        rig.flaky.fail.store(true, Ordering::SeqCst);
        // A cancel is a write: refused, and the thread is now degraded.
        match rig.engine.cancel(lease.task.job.clone()).await.unwrap() {
            StatusReply::Refused(r) => assert_eq!(r.code, Refusal::StorageFull),
            other => panic!("{other:?}"),
        }
        let renew =
            RenewRequest { worker: worker(), leases: vec![(lease.task.clone(), lease.attempt)] };
        assert_eq!(rig.engine.renew(renew).await.unwrap().valid, vec![false]);
        // The listings still answer: jobs from the store, workers as last known (no leases).
        let list = rig.engine.list().await.unwrap().expect("list while degraded");
        assert!(list.jobs.iter().any(|j| j.job == lease.task.job), "{list:?}");
        let workers = rig.engine.workers().await.unwrap().expect("workers while degraded");
        assert_eq!(workers.workers.len(), 1, "{workers:?}");
        assert_eq!((workers.workers[0].worker.clone(), workers.workers[0].busy), (worker(), 0));
        // Status is read from the store: the job's record is there.
        match rig.engine.status(lease.task.job.clone()).await.unwrap() {
            StatusReply::Status(s) => assert_eq!(s.job, lease.task.job),
            other => panic!("{other:?}"),
        }
    }
}
