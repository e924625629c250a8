//! The outbox: computed results wait here until the coordinator acknowledges them. One
//! delivery loop sends everything waiting in one `queue/complete` request (the coordinator
//! group-commits the lot and acknowledges each result), so a worker with many slots pays one
//! round trip per batch, not per task. A task's slot is free as soon as its result is in the
//! outbox, which holds a bounded number of results (a full outbox holds the slot back). A
//! result stays leased (and renewed) until it is acknowledged.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use protocol::msg::{CompleteReply, CompleteRequest, ResultAck, TaskResult};
use protocol::rpc;
use tokio::sync::{Notify, OwnedSemaphorePermit, Semaphore};

use crate::run::{Shared, backoff, lock};

/// Most results sent in one request.
pub(crate) const BATCH: usize = 256;

/// A result waiting for its acknowledgement.
struct Pending {
    result: TaskResult,
    give_up: Instant,
    room: OwnedSemaphorePermit,
}

/// Results waiting for delivery, bounded.
pub(crate) struct Outbox {
    queue: Mutex<VecDeque<Pending>>,
    ready: Notify,
    room: Arc<Semaphore>,
}

impl Outbox {
    /// An outbox holding at most `capacity` results.
    pub(crate) fn new(capacity: usize) -> Outbox {
        Outbox {
            queue: Mutex::new(VecDeque::new()),
            ready: Notify::new(),
            room: Arc::new(Semaphore::new(capacity.max(1))),
        }
    }

    /// Queues a result, waiting while the outbox is full; it is delivered until
    /// acknowledged, its lease is lost, or `give_up` passes.
    pub(crate) async fn put(&self, result: TaskResult, give_up: Instant) {
        let Ok(room) = self.room.clone().acquire_owned().await else { return };
        lock(&self.queue).push_back(Pending { result, give_up, room });
        self.ready.notify_one();
    }

    /// Whether no result is waiting or being delivered.
    pub(crate) fn is_idle(&self, capacity: usize) -> bool {
        self.room.available_permits() == capacity.max(1)
    }

    fn take(&self) -> Vec<Pending> {
        let mut q = lock(&self.queue);
        let n = q.len().min(BATCH);
        q.drain(..n).collect()
    }

    fn put_back(&self, batch: Vec<Pending>) {
        let mut q = lock(&self.queue);
        for p in batch.into_iter().rev() {
            q.push_front(p);
        }
    }
}

/// One `queue/complete` request (results to deliver, or leases handed back).
pub(crate) async fn send_results(
    shared: &Shared,
    req: &CompleteRequest,
    timeout: Duration,
) -> Result<CompleteReply, rpc::RpcError> {
    rpc::call(&shared.session, &shared.cfg.keys.queue_complete(), req, timeout).await
}

/// Delivers the outbox's results until the worker's `stop` resolves and, after it, until
/// the outbox is empty (the caller bounds that wait).
pub(crate) async fn deliver_loop(shared: Arc<Shared>) {
    let mut failures = 0u32;
    loop {
        let mut batch = shared.outbox.take();
        if batch.is_empty() {
            shared.outbox.ready.notified().await;
            continue;
        }
        batch.retain(|p| keep(&shared, p));
        if batch.is_empty() {
            continue;
        }
        let (results, meta): (Vec<TaskResult>, Vec<(Instant, OwnedSemaphorePermit)>) =
            batch.into_iter().map(|p| (p.result, (p.give_up, p.room))).unzip();
        let req = CompleteRequest { worker: shared.cfg.id.clone(), results };
        let reply = send_results(&shared, &req, shared.cfg.timeouts.complete).await;
        match reply {
            Ok(CompleteReply { acks }) if acks.len() == req.results.len() => {
                failures = 0;
                let mut held = lock(&shared.held);
                for (r, ack) in req.results.iter().zip(acks) {
                    log_ack(r, ack);
                    if held.get(&r.task).is_some_and(|h| h.attempt == r.attempt) {
                        held.remove(&r.task);
                    }
                }
            }
            other => {
                failures += 1;
                let why = match other {
                    Ok(r) => format!("{} acks for {} results", r.acks.len(), req.results.len()),
                    Err(e) => e.to_string(),
                };
                if failures == 1 || failures.is_multiple_of(20) {
                    let n = req.results.len();
                    tracing::warn!(results = n, error = %why, "results not acknowledged; retrying");
                }
                let back = req
                    .results
                    .into_iter()
                    .zip(meta)
                    .map(|(result, (give_up, room))| Pending { result, give_up, room })
                    .collect();
                shared.outbox.put_back(back);
                tokio::time::sleep(backoff(&shared.cfg.timeouts, failures)).await;
            }
        }
    }
}

/// Logs an acknowledgement as the lease's own task span did (`task{task=.. attempt=..}:
/// worker::run: ...`), the format the soak checker and the tests read.
fn log_ack(r: &TaskResult, ack: ResultAck) {
    let span =
        || tracing::info_span!(target: "worker::run", "task", task = %r.task, attempt = r.attempt);
    if ack == ResultAck::Accepted {
        if tracing::enabled!(target: "worker::run", tracing::Level::DEBUG) {
            span().in_scope(|| tracing::debug!(target: "worker::run", "result acknowledged"));
        }
    } else {
        span().in_scope(|| tracing::info!(target: "worker::run", reply = ?ack, "result not used"));
    }
}

/// Whether a waiting result is still worth sending: not when its lease was reported lost,
/// nor past its give-up time (the lease then expires and the task is recomputed).
fn keep(shared: &Shared, p: &Pending) -> bool {
    let task = &p.result.task;
    let mut held = lock(&shared.held);
    if held.get(task).is_some_and(|h| h.lost) {
        held.remove(task);
        return false;
    }
    if Instant::now() >= p.give_up {
        tracing::error!(task = %task, "gave up delivering a result; its lease will expire and it will be recomputed");
        held.remove(task);
        return false;
    }
    true
}
