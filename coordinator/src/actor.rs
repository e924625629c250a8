//! The engine thread: the only owner of the [`Engine`]. Requests arrive on a channel with a
//! reply slot; each batch of events is applied, its persistence commands are written to the
//! store and flushed once (group commit), and only then are its replies sent and its events
//! published. So nothing is acknowledged before it is durable.
//!
//! It runs on its own OS thread (sled's flush blocks), never on a tokio worker.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use protocol::msg::{GraspsReply, JobEvent};
use protocol::{JobId, encode};
use tokio::sync::{mpsc, oneshot};

use crate::engine::{Command, Engine, Event, Reply, Token};
use crate::store::Store;

/// A request to the engine, with the reply slot. The `Event`'s token is filled in here.
pub(crate) struct Call {
    pub(crate) make: Box<dyn FnOnce(Token) -> Event + Send>,
    pub(crate) reply: oneshot::Sender<Reply>,
}

/// Inputs of the engine thread.
#[allow(clippy::large_enum_variant)] // short-lived channel messages; boxing buys nothing
pub(crate) enum Input {
    /// A request that expects a reply.
    Call(Call),
    /// A notification (worker up/down, recovery).
    Notify(Event),
    /// Stop after the current batch.
    Stop,
}

/// Handle to the engine thread.
#[derive(Clone)]
pub(crate) struct EngineHandle {
    tx: flume::Sender<Input>,
}

/// The engine thread is gone (shutting down).
#[derive(Debug, thiserror::Error)]
#[error("the coordinator is shutting down")]
pub(crate) struct Gone;

impl EngineHandle {
    /// Sends a request and waits for its reply.
    pub(crate) async fn call(
        &self,
        make: impl FnOnce(Token) -> Event + Send + 'static,
    ) -> Result<Reply, Gone> {
        let (tx, rx) = oneshot::channel();
        self.tx
            .send_async(Input::Call(Call { make: Box::new(make), reply: tx }))
            .await
            .map_err(|_| Gone)?;
        rx.await.map_err(|_| Gone)
    }

    /// Sends a notification.
    pub(crate) fn notify(&self, e: Event) {
        let _ = self.tx.send(Input::Notify(e));
    }

    /// Asks the thread to stop.
    pub(crate) fn stop(&self) {
        let _ = self.tx.send(Input::Stop);
    }
}

/// Starts the engine thread. Publications go to `events`.
pub(crate) fn spawn(
    mut engine: Engine,
    store: Store,
    events: mpsc::UnboundedSender<(JobId, JobEvent)>,
) -> (EngineHandle, std::thread::JoinHandle<()>) {
    let (tx, rx) = flume::unbounded::<Input>();
    let handle = EngineHandle { tx };
    let thread = std::thread::Builder::new()
        .name("dnaas-engine".into())
        .spawn(move || {
            let origin = Instant::now();
            let now = || origin.elapsed().as_millis() as u64;
            let mut pending: HashMap<Token, oneshot::Sender<Reply>> = HashMap::new();
            let mut next_token: Token = 0;
            let mut running = true;
            while running {
                let wait = engine
                    .next_wakeup()
                    .map(|t| t.saturating_sub(now()))
                    .unwrap_or(100)
                    .clamp(1, 100);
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
                let t = now();
                for input in batch {
                    match input {
                        Input::Call(c) => {
                            next_token += 1;
                            pending.insert(next_token, c.reply);
                            engine.handle(t, (c.make)(next_token));
                        }
                        Input::Notify(e) => engine.handle(t, e),
                        Input::Stop => running = false,
                    }
                }
                engine.tick(now());
                execute(engine.take_commands(), &store, &mut pending, &events);
            }
            tracing::info!("engine stopped");
        })
        .unwrap_or_else(|e| {
            // ok: failing to start a thread at start-up is fatal and has no recovery.
            panic!("cannot start the engine thread: {e}")
        });
    (handle, thread)
}

fn execute(
    cmds: Vec<Command>,
    store: &Store,
    pending: &mut HashMap<Token, oneshot::Sender<Reply>>,
    events: &mpsc::UnboundedSender<(JobId, JobEvent)>,
) {
    let mut dirty = false;
    let mut failed = None;
    let mut after = Vec::new();
    for c in cmds {
        let r = match c {
            Command::PersistJob(rec) => {
                dirty = true;
                store.put_job(&rec)
            }
            Command::PersistResult { task, output } => {
                dirty = true;
                store.put_result(&task, &encode(&output))
            }
            Command::PersistGraspSet { job, created_ms: _, set } => {
                dirty = true;
                let created = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map(|d| d.as_millis() as u64)
                    .unwrap_or(0);
                match (set.mesh.hash.parse(), protocol::ParamsHash::new(set.params_hash.clone())) {
                    (Ok(mesh), Ok(ph)) => store
                        .put_grasp_set(&mesh, &ph, &job, created, &encode(&GraspsReply::Set(set)))
                        .and_then(|()| store.delete_results_of(&job)),
                    _ => {
                        tracing::error!(job = %job, "grasp set with malformed hashes");
                        Ok(())
                    }
                }
            }
            other => {
                after.push(other);
                Ok(())
            }
        };
        if let Err(e) = r {
            failed = Some(e);
        }
    }
    if dirty
        && failed.is_none()
        && let Err(e) = store.flush()
    {
        failed = Some(e);
    }
    if let Some(e) = failed {
        // Nothing of this batch is acknowledged: the callers see no reply and retry.
        tracing::error!(error = %e, "storage failed: dropping this batch's replies");
        for c in after {
            if let Command::Reply { token, .. } = c {
                pending.remove(&token);
            }
        }
        return;
    }
    for c in after {
        match c {
            Command::Reply { token, reply } => {
                if let Some(tx) = pending.remove(&token) {
                    let _ = tx.send(reply);
                }
            }
            Command::Publish { job, event } => {
                let _ = events.send((job, event));
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    //! The group-commit rule with a storage whose flush can be made to fail.

    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

    use planner::mesh::MeshHash;
    use protocol::msg::{GraspSetEntry, JobState, SubmitReply};
    use protocol::{JobId, ParamsHash, TaskId};

    use super::*;
    use crate::engine::{EngineConfig, JobKind, JobRecord};
    use crate::store::{MeshMeta, SledStore, Storage, StoreError};

    /// Sled, with a switch that makes `flush` fail (a full disk, an I/O error).
    struct FlakyFlush {
        inner: Store,
        fail: AtomicBool,
        flushes: AtomicUsize,
    }

    impl Storage for FlakyFlush {
        fn flush(&self) -> Result<(), StoreError> {
            self.flushes.fetch_add(1, Ordering::SeqCst);
            if self.fail.load(Ordering::SeqCst) {
                return Err(StoreError::Io(std::io::Error::other("injected: disk full")));
            }
            self.inner.flush()
        }
        fn put_mesh(&self, hash: &MeshHash, blob: &[u8]) -> Result<(), StoreError> {
            self.inner.put_mesh(hash, blob)
        }
        fn put_mesh_meta(&self, hash: &MeshHash, meta: &MeshMeta) -> Result<(), StoreError> {
            self.inner.put_mesh_meta(hash, meta)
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
            self.inner.put_job(job)
        }
        fn jobs(&self) -> Result<Vec<JobRecord>, StoreError> {
            self.inner.jobs()
        }
        fn put_result(&self, task: &TaskId, output: &[u8]) -> Result<(), StoreError> {
            self.inner.put_result(task, output)
        }
        fn results_of(&self, job: &JobId) -> Result<Vec<(TaskId, Vec<u8>)>, StoreError> {
            self.inner.results_of(job)
        }
        fn delete_results_of(&self, job: &JobId) -> Result<(), StoreError> {
            self.inner.delete_results_of(job)
        }
        fn next_epoch(&self) -> Result<u32, StoreError> {
            self.inner.next_epoch()
        }
    }

    fn noop_job(id: &str) -> JobRecord {
        JobRecord {
            id: JobId::new(id).unwrap(),
            kind: JobKind::Noop { tasks: 3 },
            state: JobState::Queued,
            error: None,
            created_ms: 0,
        }
    }

    #[tokio::test(flavor = "multi_thread")]
    async fn a_failed_flush_acknowledges_nothing_of_its_batch() {
        let dir = tempfile::tempdir().unwrap();
        let (inner, _) = SledStore::open(&dir.path().join("db")).unwrap();
        let flaky = Arc::new(FlakyFlush {
            inner,
            fail: AtomicBool::new(true),
            flushes: AtomicUsize::new(0),
        });
        let store: Store = flaky.clone();
        let (events_tx, mut events_rx) = mpsc::unbounded_channel();
        let (engine, thread) = spawn(Engine::new(EngineConfig::default(), 1), store, events_tx);

        // The job record cannot be made durable: the submitter gets no acceptance.
        let r = engine.call(|token| Event::Submit { token, record: noop_job("lost") }).await;
        assert!(r.is_err(), "a submission was acknowledged although its flush failed: {r:?}");
        assert!(flaky.flushes.load(Ordering::SeqCst) >= 1, "the batch was never flushed");
        assert!(events_rx.try_recv().is_err(), "an event was published for an undurable batch");

        // Once storage works again, the next submission is acknowledged after a flush.
        flaky.fail.store(false, Ordering::SeqCst);
        let before = flaky.flushes.load(Ordering::SeqCst);
        match engine.call(|token| Event::Submit { token, record: noop_job("kept") }).await {
            Ok(Reply::Submit(SubmitReply::Accepted { job, .. })) => {
                assert_eq!(job.as_str(), "kept")
            }
            other => panic!("not accepted: {other:?}"),
        }
        assert!(flaky.flushes.load(Ordering::SeqCst) > before, "acknowledged before a flush");
        let stored: Vec<String> =
            flaky.inner.jobs().unwrap().into_iter().map(|j| j.id.as_str().to_string()).collect();
        assert!(
            stored.contains(&"kept".to_string()),
            "the acknowledged job is not stored: {stored:?}"
        );

        engine.stop();
        thread.join().unwrap();
    }
}
