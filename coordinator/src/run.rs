//! Starting and stopping a coordinator on a session the caller opened (router mode for the
//! embedded default, client mode behind zenohd), with optional in-process workers.

use std::future::Future;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use protocol::msg::TaskOutput;
use protocol::{KeySpace, WorkerId, decode};
use tokio::sync::{mpsc, watch};
use zenoh::Session;

use crate::actor;
use crate::engine::{Engine, EngineConfig, Event};
use crate::serve::{self, Ctx};
use crate::store::{OpenOutcome, Store};

/// Coordinator settings.
#[derive(Debug, Clone)]
pub struct CoordinatorConfig {
    /// Key space.
    pub keys: KeySpace,
    /// Database directory.
    pub db: PathBuf,
    /// Scheduling limits.
    pub engine: EngineConfig,
    /// Long-poll length of a claim with no work (ms).
    pub claim_wait_ms: u64,
    /// In-process workers.
    pub workers: u32,
    /// Slots of each in-process worker.
    pub worker_slots: u32,
    /// Compute threads of each in-process worker (0: cores / workers).
    pub worker_threads: usize,
}

/// Why the coordinator stopped.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The database could not be opened even after quarantine.
    #[error(transparent)]
    Store(#[from] crate::store::StoreError),
    /// zenoh refused a declaration.
    #[error(transparent)]
    Zenoh(#[from] serve::ZenohError),
    /// A blocking task panicked.
    #[error("internal: {0}")]
    Internal(String),
}

/// Runs the coordinator until `shutdown` resolves.
pub async fn run(
    session: Session,
    cfg: CoordinatorConfig,
    shutdown: impl Future<Output = ()>,
) -> Result<(), RunError> {
    let db = cfg.db.clone();
    let (store, epoch, recovered) = tokio::task::spawn_blocking(move || -> Result<_, RunError> {
        let (store, outcome) = Store::open(&db)?;
        if let OpenOutcome::Quarantined(p) = &outcome {
            tracing::error!(moved_to = %p.display(), "the database was unreadable: started with an empty one");
        }
        let epoch = store.next_epoch()?;
        let mut recovered = Vec::new();
        for record in store.jobs()? {
            let results = if record.state.is_terminal() {
                Vec::new()
            } else {
                store
                    .results_of(&record.id)?
                    .into_iter()
                    .filter_map(|(t, bytes)| decode::<TaskOutput>(&bytes).ok().map(|o| (t, o)))
                    .collect()
            };
            recovered.push(Event::Recover { record, results });
        }
        Ok((store, epoch, recovered))
    })
    .await
    .map_err(|e| RunError::Internal(e.to_string()))??;
    let resumed = recovered
        .iter()
        .filter(|e| matches!(e, Event::Recover { record, .. } if !record.state.is_terminal()))
        .count();
    tracing::info!(epoch, resumed, db = %cfg.db.display(), "coordinator starting");

    let (events_tx, events_rx) = mpsc::unbounded_channel();
    let (engine, thread) =
        actor::spawn(Engine::new(cfg.engine.clone(), epoch), store.clone(), events_tx);
    for e in recovered {
        engine.notify(e);
    }
    let ctx = Arc::new(Ctx {
        session: session.clone(),
        keys: cfg.keys.clone(),
        engine: engine.clone(),
        store,
        claim_wait_ms: cfg.claim_wait_ms,
        origin: Instant::now(),
    });
    let tasks = serve::start(ctx, events_rx).await?;

    let (stop_tx, stop_rx) = watch::channel(false);
    let mut workers = Vec::new();
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(2);
    for i in 0..cfg.workers {
        let threads = if cfg.worker_threads == 0 {
            (cores / cfg.workers.max(1) as usize).max(1)
        } else {
            cfg.worker_threads
        };
        let id = WorkerId::new(format!("embedded-{}-{i}", std::process::id()))
            .map_err(|e| RunError::Internal(e.to_string()))?;
        let wcfg = worker::WorkerConfig {
            id,
            slots: cfg.worker_slots.max(1),
            threads,
            keys: cfg.keys.clone(),
            mesh_cache: 8,
            drain: Duration::from_secs(5),
            faults: worker::Faults::default(),
        };
        let mut rx = stop_rx.clone();
        let s = session.clone();
        workers.push(tokio::spawn(async move {
            let stop = async move {
                let _ = rx.wait_for(|v| *v).await;
            };
            if let Err(e) = worker::run(s, wcfg, stop).await {
                tracing::error!(error = %e, "in-process worker stopped");
            }
        }));
    }
    tracing::info!(workers = cfg.workers, "coordinator ready");
    shutdown.await;
    tracing::info!("coordinator shutting down");
    let _ = stop_tx.send(true);
    for w in workers {
        let _ = tokio::time::timeout(Duration::from_secs(10), w).await;
    }
    for t in tasks {
        t.abort();
    }
    engine.stop();
    let _ = tokio::task::spawn_blocking(move || thread.join()).await;
    Ok(())
}
