//! The worker's loops: claim (pull leases while slots are free, and ahead of them when
//! tasks are short), compute (rayon pool, one task per slot), renew (heartbeats for held
//! leases), deliver (the outbox's results, in batches, until acknowledged). On shutdown it
//! stops claiming, lets running tasks finish and their results be acknowledged for `drain`,
//! and hands back whatever is still running or waiting.
//!
//! Leasing ahead: a lease costs a claim round trip, so a slot whose task takes less than
//! that waits more than it works. The worker measures both (moving averages) and holds up
//! to `2 x slots x round trip / task time` leases beyond its slots (what its slots finish in
//! two round trips: it claims again when half are used), at most [`AHEAD_PER_SLOT`] per slot. Tasks much longer than a round trip
//! (the planning stages take milliseconds to seconds, a round trip well under one) get
//! none, so a worker does not sit on work that an idle one could be doing.

use std::collections::BTreeMap;
use std::future::Future;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use protocol::msg::{
    ClaimReply, ClaimRequest, CompleteRequest, Lease, RenewReply, RenewRequest, TaskOutcome,
    TaskOutput, TaskResult, TaskSpec,
};
use protocol::{KeySpace, TaskId, WorkerId, rpc};
use tokio::sync::{Notify, Semaphore, watch};
use tracing::Instrument;
use zenoh::Session;

use crate::compute::{TaskFailure, compute, on_pool, spec_mesh};
use crate::mesh_cache::{MeshCache, SharedMeshes};
use crate::outbox::{Outbox, deliver_loop, send_results};

/// Test-only fault injection (set by the integration tests through the environment of a
/// worker process; never on by default).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Faults {
    /// Sleep this long before computing each task (makes jobs long enough to kill a
    /// process mid-job).
    pub task_delay: Duration,
    /// Deliver every result twice.
    pub duplicate_results: bool,
}

/// Worker settings.
#[derive(Debug, Clone)]
pub struct WorkerConfig {
    /// This worker's id (unique in the cluster).
    pub id: WorkerId,
    /// Leases held at once.
    pub slots: u32,
    /// Compute threads (0: all cores); unused with `pool`.
    pub threads: usize,
    /// A compute pool shared with other workers in this process, instead of a pool of its
    /// own: a task's parallel parts then use every thread the others leave idle.
    pub pool: Option<Arc<rayon::ThreadPool>>,
    /// Key space.
    pub keys: KeySpace,
    /// Prepared meshes kept (when `shared_meshes` is `None`).
    pub mesh_cache: usize,
    /// A cache shared with the coordinator in this process, instead of a cache of its own.
    pub shared_meshes: Option<SharedMeshes>,
    /// How long to let running tasks finish at shutdown before handing them back.
    pub drain: Duration,
    /// Request timeouts and retry pacing.
    pub timeouts: Timeouts,
    /// Fault injection for tests.
    pub faults: Faults,
}

/// How long the worker waits for each kind of reply, and how it paces retries. The
/// defaults suit a coordinator with the default 2 s claim long-poll and 10 s leases.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Timeouts {
    /// A claim (long-poll); must exceed the coordinator's `--claim-wait-ms`.
    pub claim: Duration,
    /// A renewal of the held leases.
    pub renew: Duration,
    /// One delivery of a result (the coordinator replies once it is durable).
    pub complete: Duration,
    /// One mesh fetch.
    pub fetch: Duration,
    /// Handing back an unfinished lease at shutdown.
    pub release: Duration,
    /// First retry delay after a failed claim or delivery; doubles per failure.
    pub retry_min: Duration,
    /// Longest retry delay.
    pub retry_max: Duration,
    /// How long to keep delivering one result before leaving it to its lease's expiry.
    pub give_up: Duration,
}

impl Default for Timeouts {
    fn default() -> Self {
        Timeouts {
            claim: Duration::from_secs(8),
            renew: Duration::from_secs(3),
            complete: Duration::from_secs(10),
            fetch: Duration::from_secs(30),
            release: Duration::from_secs(2),
            retry_min: Duration::from_millis(100),
            retry_max: Duration::from_secs(2),
            give_up: Duration::from_secs(600),
        }
    }
}

/// Results waiting for their acknowledgement, per slot: enough that a slow flush on the
/// coordinator never idles the slots (a group commit acknowledges them all), few enough to
/// bound what the worker holds.
const OUTBOX_PER_SLOT: usize = 4;

/// How many results the outbox holds: [`OUTBOX_PER_SLOT`] per slot, and at least two full
/// requests, so that short tasks fill the next request while one is being committed.
fn outbox_capacity(slots: usize) -> usize {
    (OUTBOX_PER_SLOT * slots).max(2 * crate::outbox::BATCH)
}

/// Most leases held ahead of the slots, per slot.
pub const AHEAD_PER_SLOT: usize = 8;

/// A lease the worker holds (until its result is acknowledged).
pub(crate) struct Held {
    pub(crate) attempt: u32,
    /// The coordinator reported it lost: its result is dropped.
    pub(crate) lost: bool,
    /// Its result is in the outbox (not handed back at shutdown).
    delivering: bool,
}

/// What the worker's loops share.
pub(crate) struct Shared {
    pub(crate) session: Session,
    pub(crate) cfg: WorkerConfig,
    pool: Arc<rayon::ThreadPool>,
    meshes: Arc<MeshCache>,
    pub(crate) held: Mutex<BTreeMap<TaskId, Held>>,
    renew_every: Mutex<Duration>,
    pub(crate) outbox: Outbox,
    /// One permit per slot: held while a task computes.
    compute: Arc<Semaphore>,
    /// Leases not yet computed (computing or waiting for a slot).
    outstanding: AtomicUsize,
    /// Signalled when a lease is computed (or handed back), freeing room to claim.
    finished: Notify,
    /// Moving average (µs) of a task's compute time.
    task_us: AtomicU64,
    /// A claim's round trip (µs): the shortest of the recent ones (see [`RoundTrips`]).
    claim_us: AtomicU64,
}

impl Shared {
    fn slots(&self) -> usize {
        self.cfg.slots.max(1) as usize
    }

    /// Leases to hold beyond the slots: enough to cover a claim round trip at the measured
    /// task time, none until both are measured.
    fn ahead(&self) -> usize {
        lease_ahead(
            self.slots(),
            self.task_us.load(Ordering::Relaxed),
            self.claim_us.load(Ordering::Relaxed),
        )
    }
}

/// Leases worth holding beyond `slots` when a task takes `task_us` and a claim round trip
/// `rtt_us` (0: not measured yet): what the slots finish in two round trips,
/// `2 x slots x rtt / task`, at most [`AHEAD_PER_SLOT`] per slot.
fn lease_ahead(slots: usize, task_us: u64, rtt_us: u64) -> usize {
    if task_us == 0 || rtt_us == 0 {
        return 0;
    }
    // Twice the round trip: a claim goes out when half of the leases ahead are used up.
    let ahead = (2 * slots as u64).saturating_mul(rtt_us) / task_us;
    (ahead.min(usize::MAX as u64) as usize).min(AHEAD_PER_SLOT * slots)
}

/// Recent claim round trips. A claim the coordinator parked until work arrived takes as
/// long as the wait, not the trip, and the worker cannot tell the two apart; so the round
/// trip is the shortest of the last [`RoundTrips::WINDOW`] claims that were granted leases,
/// each counted as at most [`RoundTrips::LONGEST`]. A run of parked claims therefore never
/// makes a worker lease far ahead of tasks that are not short.
struct RoundTrips(std::collections::VecDeque<u64>);

impl RoundTrips {
    const WINDOW: usize = 32;
    const LONGEST: Duration = Duration::from_millis(2);

    /// Adds a round trip; the current estimate (µs).
    fn add(&mut self, rtt: Duration) -> u64 {
        if self.0.len() == Self::WINDOW {
            self.0.pop_front();
        }
        self.0.push_back((rtt.min(Self::LONGEST).as_micros() as u64).max(1));
        self.0.iter().copied().min().unwrap_or(0)
    }
}

/// Folds a sample into a moving average (weight 1/8; the first sample sets it).
fn average(avg: &AtomicU64, sample: Duration) {
    let x = (sample.as_micros() as u64).max(1);
    let old = avg.load(Ordering::Relaxed);
    let new = if old == 0 { x } else { old - old / 8 + x / 8 };
    avg.store(new.max(1), Ordering::Relaxed);
}

/// A worker failure that stops it.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    /// The compute pool could not start.
    #[error("cannot start the compute pool: {0}")]
    Pool(String),
    /// zenoh refused a declaration.
    #[error("zenoh: {0}")]
    Zenoh(String),
}

/// The delay before retry number `attempt` (from 1): `retry_min` doubling up to
/// `retry_max`, plus up to `retry_min` of jitter.
pub(crate) fn backoff(t: &Timeouts, attempt: u32) -> Duration {
    let min = t.retry_min.as_millis() as u64;
    let max = t.retry_max.as_millis() as u64;
    let ms = min.saturating_mul(1u64 << attempt.saturating_sub(1).min(16)).min(max);
    // Jitter from the wall clock's sub-second part spreads retries of many workers apart.
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    let jitter = nanos as u64 % (min + 1);
    Duration::from_millis(ms + jitter)
}

/// Runs a worker on `session` until `shutdown` resolves.
pub async fn run(
    session: Session,
    cfg: WorkerConfig,
    shutdown: impl Future<Output = ()>,
) -> Result<(), WorkerError> {
    let pool = match &cfg.pool {
        Some(p) => p.clone(),
        None => Arc::new(
            rayon::ThreadPoolBuilder::new()
                .num_threads(cfg.threads)
                .thread_name({
                    let id = cfg.id.to_string();
                    move |i| format!("dnaas-{id}-{i}")
                })
                .build()
                .map_err(|e| WorkerError::Pool(e.to_string()))?,
        ),
    };
    let _token = session
        .liveliness()
        .declare_token(cfg.keys.worker(&cfg.id))
        .await
        .map_err(|e| WorkerError::Zenoh(e.to_string()))?;
    let shared = Arc::new(Shared {
        session,
        meshes: match &cfg.shared_meshes {
            Some(s) => s.0.clone(),
            None => Arc::new(MeshCache::new(cfg.mesh_cache)),
        },
        pool,
        held: Mutex::new(BTreeMap::new()),
        renew_every: Mutex::new(Duration::from_secs(3)),
        outbox: Outbox::new(outbox_capacity(cfg.slots.max(1) as usize)),
        compute: Arc::new(Semaphore::new(cfg.slots.max(1) as usize)),
        outstanding: AtomicUsize::new(0),
        finished: Notify::new(),
        task_us: AtomicU64::new(0),
        claim_us: AtomicU64::new(0),
        cfg,
    });
    tracing::info!(worker = %shared.cfg.id, slots = shared.cfg.slots, "worker started");
    let (stop_tx, stop_rx) = watch::channel(false);
    let renewer = tokio::spawn(renew_loop(shared.clone(), stop_rx.clone()));
    let deliverer = tokio::spawn(deliver_loop(shared.clone()));
    let claimer = tokio::spawn(claim_loop(shared.clone(), stop_rx.clone()));
    shutdown.await;
    tracing::info!(worker = %shared.cfg.id, "shutting down: no new leases");
    let _ = stop_tx.send(true);
    let _ = claimer.await;
    // Drain: leases waiting for a slot are not started; wait for the running tasks and the
    // acknowledgement of their results, then hand back the rest.
    let drain_until = tokio::time::Instant::now() + shared.cfg.drain;
    while shared.outstanding.load(Ordering::SeqCst) > 0 {
        let finished = shared.finished.notified();
        if shared.outstanding.load(Ordering::SeqCst) == 0 {
            break;
        }
        if tokio::time::timeout_at(drain_until, finished).await.is_err() {
            break;
        }
    }
    let capacity = outbox_capacity(shared.slots());
    while !shared.outbox.is_idle(capacity) && tokio::time::Instant::now() < drain_until {
        tokio::time::sleep(Duration::from_millis(10)).await; // ok: polls the outbox, bounded by the drain
    }
    // What is still held and not being delivered (running past the drain, or never
    // started) goes back to the queue.
    let results: Vec<TaskResult> = lock(&shared.held)
        .iter()
        .filter(|(_, h)| !h.delivering)
        .map(|(task, h)| {
            tracing::warn!(task = %task, "handing back an unfinished lease");
            TaskResult { task: task.clone(), attempt: h.attempt, outcome: TaskOutcome::Released }
        })
        .collect();
    if !results.is_empty() {
        let req = CompleteRequest { worker: shared.cfg.id.clone(), results };
        let _ = send_results(&shared, &req, shared.cfg.timeouts.release).await;
    }
    deliverer.abort();
    renewer.abort();
    Ok(())
}

pub(crate) fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// How many leases to ask for now (0: not yet). A claim goes when a slot would otherwise
/// idle, or when half the leases ahead are used up: a claim per freed lease would spend a
/// round trip on one or two leases.
fn room(shared: &Shared) -> usize {
    let (slots, ahead) = (shared.slots(), shared.ahead());
    let outstanding = shared.outstanding.load(Ordering::SeqCst);
    let room = (slots + ahead).saturating_sub(outstanding);
    if outstanding >= slots && room < ahead.div_ceil(2) {
        return 0;
    }
    room.min(protocol::msg::MAX_LEASES_PER_CLAIM as usize)
}

async fn claim_loop(shared: Arc<Shared>, mut stop: watch::Receiver<bool>) {
    let mut failures = 0u32;
    let mut trips = RoundTrips(std::collections::VecDeque::new());
    loop {
        let want = loop {
            let finished = shared.finished.notified();
            let n = room(&shared);
            if n > 0 {
                break n;
            }
            tokio::select! {
                _ = stop.wait_for(|s| *s) => return,
                _ = finished => {}
            }
        };
        let req = ClaimRequest {
            worker: shared.cfg.id.clone(),
            slots: want as u32,
            capacity: shared.cfg.slots,
        };
        let key = shared.cfg.keys.queue_claim();
        let call =
            rpc::call::<_, ClaimReply>(&shared.session, &key, &req, shared.cfg.timeouts.claim);
        let sent = Instant::now();
        let reply = tokio::select! {
            _ = stop.wait_for(|s| *s) => return,
            r = call => r,
        };
        match reply {
            Ok(ClaimReply { mut leases }) => {
                failures = 0;
                if !leases.is_empty() {
                    let rtt = trips.add(sent.elapsed());
                    shared.claim_us.store(rtt, Ordering::Relaxed);
                }
                if leases.len() > want {
                    tracing::error!("coordinator granted more leases than slots asked for");
                    leases.truncate(want);
                }
                shared.outstanding.fetch_add(leases.len(), Ordering::SeqCst);
                for lease in leases {
                    *lock(&shared.renew_every) =
                        Duration::from_millis((lease.lease_ms / 3).max(50));
                    lock(&shared.held).insert(
                        lease.task.clone(),
                        Held { attempt: lease.attempt, lost: false, delivering: false },
                    );
                    let s = shared.clone();
                    let span =
                        tracing::info_span!("task", task = %lease.task, attempt = lease.attempt);
                    let stop = stop.clone();
                    tokio::spawn(
                        async move {
                            handle_lease(&s, lease, stop).await;
                            s.outstanding.fetch_sub(1, Ordering::SeqCst);
                            s.finished.notify_waiters();
                        }
                        .instrument(span),
                    );
                }
            }
            Err(e) => {
                failures += 1;
                if failures == 1 || failures.is_multiple_of(20) {
                    tracing::warn!(error = %e, "claim failed; retrying");
                }
                tokio::select! {
                    _ = stop.wait_for(|s| *s) => return,
                    _ = tokio::time::sleep(backoff(&shared.cfg.timeouts, failures)) => {}
                }
            }
        }
    }
}

async fn renew_loop(shared: Arc<Shared>, mut stop: watch::Receiver<bool>) {
    loop {
        let every = *lock(&shared.renew_every);
        tokio::select! {
            _ = tokio::time::sleep(every) => {}
            _ = stop.wait_for(|s| *s) => {}
        }
        let leases: Vec<(TaskId, u32)> = lock(&shared.held)
            .iter()
            .filter(|(_, h)| !h.lost)
            .map(|(t, h)| (t.clone(), h.attempt))
            .collect();
        if leases.is_empty() {
            if *stop.borrow() && lock(&shared.held).is_empty() {
                return;
            }
            continue;
        }
        let req = RenewRequest { worker: shared.cfg.id.clone(), leases: leases.clone() };
        match rpc::call::<_, RenewReply>(
            &shared.session,
            &shared.cfg.keys.queue_renew(),
            &req,
            shared.cfg.timeouts.renew,
        )
        .await
        {
            Ok(r) => {
                let mut held = lock(&shared.held);
                for ((task, _), ok) in leases.iter().zip(r.valid) {
                    if !ok && let Some(h) = held.get_mut(task) {
                        tracing::warn!(task = %task, "lease lost: the result will be dropped");
                        h.lost = true;
                    }
                }
            }
            Err(e) => tracing::debug!(error = %e, "renew failed"),
        }
    }
}

async fn compute_task(shared: &Arc<Shared>, lease: &Lease) -> TaskOutcome {
    let mesh = match spec_mesh(&lease.spec) {
        Some(h) => {
            match shared
                .meshes
                .get(&shared.session, &shared.cfg.keys, &shared.pool, h, shared.cfg.timeouts.fetch)
                .await
            {
                Ok(m) => Some(m),
                Err(f) => {
                    return TaskOutcome::Failed { retryable: f.retryable, message: f.message };
                }
            }
        }
        None => None,
    };
    if let (Some(m), TaskSpec::Sample { params, round, .. }) = (&mesh, &lease.spec) {
        shared.meshes.rounds.drawn(&shared.pool, m, params, *round).await;
    }
    if !shared.cfg.faults.task_delay.is_zero() {
        tokio::time::sleep(shared.cfg.faults.task_delay).await;
    }
    // A no-op has nothing to compute: it answers on the spot, without a trip to the pool.
    if let TaskSpec::Noop = lease.spec {
        return TaskOutcome::Done(TaskOutput::Noop);
    }
    let spec = lease.spec.clone();
    let done = on_pool(&shared.pool, move || compute(&spec, mesh.as_deref())).await;
    match done.unwrap_or_else(|| Err(TaskFailure::pool_stopped())) {
        Ok(out) => TaskOutcome::Done(out),
        Err(TaskFailure { retryable, message }) => TaskOutcome::Failed { retryable, message },
    }
}

/// Computes a lease once a slot is free and queues its result; a lease still waiting for a
/// slot at shutdown is not started (it is handed back).
async fn handle_lease(shared: &Arc<Shared>, lease: Lease, mut stop: watch::Receiver<bool>) {
    tracing::debug!(lease_ms = lease.lease_ms, "leased");
    let slot = tokio::select! {
        biased;
        p = shared.compute.clone().acquire_owned() => match p { Ok(p) => p, Err(_) => return },
        _ = stop.wait_for(|s| *s) => return,
    };
    let started = Instant::now();
    let outcome = compute_task(shared, &lease).await;
    drop(slot);
    average(&shared.task_us, started.elapsed());
    tracing::debug!(ms = started.elapsed().as_millis() as u64, "computed");
    if let Some(h) = lock(&shared.held).get_mut(&lease.task) {
        h.delivering = true;
    }
    let result = TaskResult { task: lease.task, attempt: lease.attempt, outcome };
    let give_up = Instant::now() + shared.cfg.timeouts.give_up;
    if shared.cfg.faults.duplicate_results {
        shared.outbox.put(result.clone(), give_up).await;
    }
    shared.outbox.put(result, give_up).await;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn leases_are_held_ahead_only_for_tasks_shorter_than_a_round_trip() {
        // Not measured yet: none.
        assert_eq!(lease_ahead(16, 0, 500), 0);
        assert_eq!(lease_ahead(16, 20, 0), 0);
        // What the slots finish in two round trips.
        assert_eq!(lease_ahead(16, 500, 500), 32);
        assert_eq!(lease_ahead(16, 1000, 500), 16);
        // Tasks much longer than a round trip (every planning stage): none, so no worker
        // sits on work an idle one could do.
        assert_eq!(lease_ahead(16, 20_000, 500), 0);
        assert_eq!(lease_ahead(1, 1200, 500), 0);
        // Short tasks: enough to cover a round trip, capped per slot.
        assert_eq!(lease_ahead(16, 1000, 250), 8);
        assert_eq!(lease_ahead(16, 5, 500), AHEAD_PER_SLOT * 16);
        assert_eq!(lease_ahead(4, 1, u64::MAX), AHEAD_PER_SLOT * 4);
    }

    #[test]
    fn a_round_trip_is_the_shortest_recent_one_and_a_long_wait_counts_as_at_most_2_ms() {
        let mut t = RoundTrips(std::collections::VecDeque::new());
        // A claim parked for a second (work arrived late) is no round trip.
        assert_eq!(t.add(Duration::from_secs(1)), 2000);
        assert_eq!(t.add(Duration::from_micros(400)), 400);
        assert_eq!(t.add(Duration::from_millis(900)), 400);
        // The short one (the 2nd of the window) leaves it once 32 claims followed it.
        for _ in 0..RoundTrips::WINDOW - 2 {
            assert_eq!(t.add(Duration::from_micros(700)), 400);
        }
        assert_eq!(t.add(Duration::from_micros(700)), 700);
        // With a 45 ms task (a prepare stage), parked claims never lease ahead.
        assert_eq!(lease_ahead(16, 45_000, t.add(Duration::from_secs(2))), 0);
    }

    #[test]
    fn the_moving_average_starts_at_the_first_sample_and_follows_later_ones() {
        let avg = AtomicU64::new(0);
        average(&avg, Duration::from_micros(800));
        assert_eq!(avg.load(Ordering::Relaxed), 800);
        for _ in 0..64 {
            average(&avg, Duration::from_micros(80));
        }
        let v = avg.load(Ordering::Relaxed);
        assert!((80..100).contains(&v), "{v}");
        average(&avg, Duration::ZERO);
        assert!(avg.load(Ordering::Relaxed) >= 1);
    }
}
