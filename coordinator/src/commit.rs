//! The commit thread: the store's writes and group commit, beside the engine thread. The
//! engine thread hands each batch's writes, replies and publications here; this thread
//! writes every batch waiting, flushes once, and only then answers and publishes. So the
//! engine goes on leasing while the store writes and the disk syncs, batches that arrive
//! during a flush share the next one, and nothing is acknowledged before it is durable.
//!
//! A failed write or flush answers nothing. Its whole group goes back to the engine thread
//! ([`Input::CommitFailed`]), which degrades; every batch that reaches
//! this thread after the failure goes back unwritten and unanswered ([`Input::Uncommitted`])
//! until the engine thread's [`ToCommit::Fence`], so no reply ever overtakes a failure.

use std::collections::HashSet;

use protocol::msg::{
    CompleteReply, GraspsReply, JobEvent, JobList, Refused, StatusReply, StoredResult, SubmitReply,
    TaskOutput, WorkerList,
};
use protocol::{JobId, TaskId, encode_record};
use tokio::sync::{mpsc, oneshot};

use crate::actor::Input;
use crate::engine::JobRecord;
use crate::store::{Store, StoreError};

/// A reply or publication that waits for its batch's flush.
pub(crate) enum Deferred {
    Submit(oneshot::Sender<SubmitReply>, SubmitReply),
    Complete(oneshot::Sender<CompleteReply>, CompleteReply),
    Status(oneshot::Sender<StatusReply>, StatusReply),
    List(oneshot::Sender<Result<JobList, Refused>>, JobList),
    Workers(oneshot::Sender<Result<WorkerList, Refused>>, WorkerList),
    Publish(JobId, JobEvent),
}

/// A record to write.
pub(crate) enum Write {
    /// A mesh a submission took in (before its job's record).
    Mesh(Box<crate::pending::MeshWrite>),
    /// A job record; a job that ended (done, failed, cancelled) also drops its results.
    Job(JobRecord),
    /// A result stored as a record of its own (one that may be replaced: a sample chunk's).
    Result(TaskId, TaskOutput),
    /// Results of one job, stored as one record.
    Results(JobId, Vec<(TaskId, TaskOutput)>),
    GraspSet(JobId, Box<planner::output::GraspSet>),
}

/// One engine batch: its writes, and what it answers once they are durable.
#[derive(Default)]
pub(crate) struct Batch {
    pub(crate) writes: Vec<Write>,
    pub(crate) items: Vec<Deferred>,
}

/// What the engine thread sends the commit thread.
pub(crate) enum ToCommit {
    Batch(Batch),
    /// The engine thread has degraded: everything before this is written and answered or
    /// handed back, then this is acknowledged, and batches after it (the next engine's)
    /// are committed normally.
    Fence(std::sync::mpsc::Sender<()>),
}

/// The commit thread's handle; dropping it lets the thread finish what it holds and stop.
pub(crate) struct Committer {
    tx: Option<flume::Sender<ToCommit>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Committer {
    /// Starts the thread. Failures go back on `back` (held weakly, so that the engine
    /// thread's channel still closes when its handles are gone).
    pub(crate) fn spawn(
        store: Store,
        events: mpsc::UnboundedSender<(JobId, JobEvent)>,
        back: &flume::Sender<Input>,
    ) -> Committer {
        let (tx, rx) = flume::unbounded();
        let back = back.downgrade();
        let thread = std::thread::Builder::new()
            .name("dnaas-commit".into())
            .spawn(move || commit_loop(&store, &events, &back, &rx))
            .unwrap_or_else(|e| {
                // ok: failing to start a thread at start-up is fatal and has no recovery.
                panic!("cannot start the commit thread: {e}")
            });
        Committer { tx: Some(tx), thread: Some(thread) }
    }

    /// Queues a batch for the next commit.
    pub(crate) fn send(&self, b: Batch) {
        if let Some(tx) = &self.tx {
            let _ = tx.send(ToCommit::Batch(b));
        }
    }

    /// Waits until everything sent before is committed or handed back (what it hands back
    /// is in the engine thread's channel by then), and resets after a failure.
    pub(crate) fn fence(&self) {
        let (tx, rx) = std::sync::mpsc::channel();
        if let Some(c) = &self.tx
            && c.send(ToCommit::Fence(tx)).is_ok()
        {
            let _ = rx.recv();
        }
    }
}

impl Drop for Committer {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Most batches committed by one flush (bounds the delay of the first one's replies).
const MAX_GROUP: usize = 4096;

fn commit_loop(
    store: &Store,
    events: &mpsc::UnboundedSender<(JobId, JobEvent)>,
    back: &flume::WeakSender<Input>,
    rx: &flume::Receiver<ToCommit>,
) {
    let mut failed = false;
    while let Ok(first) = rx.recv() {
        // Everything waiting shares one flush; a fence ends a group (what precedes it
        // belongs to the engine that degraded, what follows to the next one).
        let mut group = Vec::new();
        for m in std::iter::once(first).chain(rx.try_iter().take(MAX_GROUP)) {
            match m {
                ToCommit::Batch(b) => group.push(b),
                ToCommit::Fence(done) => {
                    commit(store, events, back, &mut failed, std::mem::take(&mut group));
                    failed = false;
                    let _ = done.send(());
                }
            }
        }
        commit(store, events, back, &mut failed, group);
    }
}

/// Writes a group, flushes once and answers it; or hands all of it back unanswered: at once
/// while a failure has not been followed by a fence, or when a write or the flush fails.
fn commit(
    store: &Store,
    events: &mpsc::UnboundedSender<(JobId, JobEvent)>,
    back: &flume::WeakSender<Input>,
    failed: &mut bool,
    mut group: Vec<Batch>,
) {
    if group.is_empty() {
        return;
    }
    if *failed {
        send_back(back, Input::Uncommitted(group));
        return;
    }
    // A failed write stops the group: the batches written before it are not flushed, so
    // none of the group is durable.
    let mut dirty = false;
    let mut error = None;
    let started = std::time::Instant::now();
    for b in &mut group {
        dirty |= !b.writes.is_empty();
        if let Err(e) = b.writes.drain(..).try_for_each(|w| write(store, w)) {
            error = Some(e);
            break;
        }
    }
    let written = started.elapsed();
    if error.is_none() && dirty {
        error = store.flush().err();
    }
    tracing::debug!(
        batches = group.len(),
        write_ms = written.as_secs_f64() * 1e3,
        flush_ms = (started.elapsed() - written).as_secs_f64() * 1e3,
        "group committed"
    );
    match error {
        None => deliver(events, group),
        Some(error) => {
            *failed = true;
            send_back(back, Input::CommitFailed { error, batches: group });
        }
    }
}

fn write(store: &Store, w: Write) -> Result<(), StoreError> {
    match w {
        // Dropped after the write: its blob is served from memory until then.
        Write::Mesh(m) => m.write(store),
        Write::Job(rec) => {
            store.put_job(&rec)?;
            if rec.state.is_terminal() {
                store.delete_results_of(&rec.id)?;
            }
            Ok(())
        }
        Write::Result(task, output) => store.put_result(&task, &encode_record(&output)),
        Write::Results(job, results) => {
            let results = results
                .into_iter()
                .map(|(task, output)| StoredResult { task, output: encode_record(&output) })
                .collect();
            store.put_results(&job, results)
        }
        Write::GraspSet(job, set) => persist_set(store, &job, set),
    }
}

fn persist_set(
    store: &Store,
    job: &JobId,
    set: Box<planner::output::GraspSet>,
) -> Result<(), StoreError> {
    let created = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as u64)
        .unwrap_or(0);
    match (set.mesh.hash.parse(), protocol::ParamsHash::new(set.params_hash.clone())) {
        (Ok(mesh), Ok(ph)) => {
            store.put_grasp_set(&mesh, &ph, job, created, &encode_record(&GraspsReply::Set(set)))
        }
        _ => {
            tracing::error!(job = %job, "grasp set with malformed hashes");
            Ok(())
        }
    }
}

fn send_back(back: &flume::WeakSender<Input>, input: Input) {
    if let Some(tx) = back.upgrade() {
        let _ = tx.send(input);
    }
}

/// Answers and publishes a durable group, in order. A group may carry many progress events
/// of one job (one per result): only the last of them is published.
fn deliver(events: &mpsc::UnboundedSender<(JobId, JobEvent)>, group: Vec<Batch>) {
    let items: Vec<Deferred> = group.into_iter().flat_map(|b| b.items).collect();
    let mut progressed = HashSet::new();
    let mut latest: Vec<bool> = items
        .iter()
        .rev()
        .map(|d| match d {
            Deferred::Publish(job, JobEvent::Progress(_)) => progressed.insert(job.clone()),
            _ => true,
        })
        .collect();
    latest.reverse();
    for (d, latest) in items.into_iter().zip(latest) {
        match d {
            Deferred::Submit(tx, r) => drop(tx.send(r)),
            Deferred::Complete(tx, r) => drop(tx.send(r)),
            Deferred::Status(tx, r) => drop(tx.send(r)),
            Deferred::List(tx, r) => drop(tx.send(Ok(r))),
            Deferred::Workers(tx, r) => drop(tx.send(Ok(r))),
            Deferred::Publish(job, event) => {
                if latest {
                    let _ = events.send((job, event));
                }
            }
        }
    }
}

/// What a batch that was never made durable answers: a submission is refused (and, if it
/// was accepted, returned so its record can be deleted before the next replay), a read is
/// refused, a result gets no reply (its worker retries), nothing is published.
pub(crate) fn unwind(batches: Vec<Batch>, refusal: &Refused) -> Vec<JobId> {
    let mut undo = Vec::new();
    for d in batches.into_iter().flat_map(|b| b.items) {
        match d {
            Deferred::Submit(tx, r) => {
                if let SubmitReply::Accepted { job, .. } = r {
                    undo.push(job);
                }
                let _ = tx.send(SubmitReply::Refused(refusal.clone()));
            }
            Deferred::Status(tx, _) => drop(tx.send(StatusReply::Refused(refusal.clone()))),
            Deferred::List(tx, _) => drop(tx.send(Err(refusal.clone()))),
            Deferred::Workers(tx, _) => drop(tx.send(Err(refusal.clone()))),
            Deferred::Complete(..) | Deferred::Publish(..) => {}
        }
    }
    undo
}
