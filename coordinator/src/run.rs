//! Starting and stopping a coordinator on a session the caller opened (router mode for the
//! embedded default, client mode behind zenohd), with optional in-process workers and the
//! HTTP API.

use std::future::Future;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use protocol::{KeySpace, WorkerId};
use tokio::sync::{mpsc, watch};
use zenoh::Session;

use crate::actor;
use crate::engine::{Engine, EngineConfig, Event};
use crate::http::HttpConfig;
use crate::ops::Ctx;
use crate::serve;
use crate::store::{OpenOutcome, SledStore, StoreConfig};

/// Prepared meshes the in-process workers keep (one cache for all of them).
const IN_PROCESS_MESHES: usize = 8;

/// Coordinator settings.
#[derive(Debug, Clone)]
pub struct CoordinatorConfig {
    /// Key space.
    pub keys: KeySpace,
    /// Database directory.
    pub db: PathBuf,
    /// sled's page cache, bytes.
    pub cache_capacity_bytes: u64,
    /// Scheduling limits.
    pub engine: EngineConfig,
    /// Long-poll length of a claim with no work (ms).
    pub claim_wait_ms: u64,
    /// In-process workers.
    pub workers: u32,
    /// Slots of each in-process worker.
    pub worker_slots: u32,
    /// Compute threads of each in-process worker (0: the workers share one pool of every
    /// core).
    pub worker_threads: usize,
}

/// Why the coordinator stopped.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The database could not be opened (full disk, permissions, held by another process,
    /// unusable directory) or read back.
    #[error("cannot start: {0}")]
    Store(crate::store::StoreError),
    /// zenoh refused a declaration.
    #[error(transparent)]
    Zenoh(#[from] serve::ZenohError),
    /// The HTTP listener could not be bound.
    #[error("cannot listen for HTTP on {addr}: {cause}")]
    Bind {
        /// The address.
        addr: std::net::SocketAddr,
        /// Why.
        cause: std::io::Error,
    },
    /// A blocking task panicked.
    #[error("internal: {0}")]
    Internal(String),
}

// Not `#[from]`: that would make the store error the source too, and `{:#}` would print
// its message twice ("cannot start: no space left ...: no space left ...").
impl From<crate::store::StoreError> for RunError {
    fn from(e: crate::store::StoreError) -> Self {
        RunError::Store(e)
    }
}

/// A started coordinator: queryables declared, engine thread and in-process workers running.
/// Serve HTTP on it with [`Coordinator::http_router`]; stop it with [`Coordinator::stop`].
pub struct Coordinator {
    ctx: Arc<Ctx>,
    tasks: Vec<tokio::task::JoinHandle<()>>,
    workers: Vec<tokio::task::JoinHandle<()>>,
    worker_ids: Vec<WorkerId>,
    stop_workers: watch::Sender<bool>,
    stop_http: watch::Sender<bool>,
    thread: std::thread::JoinHandle<()>,
}

/// Runs the coordinator until `shutdown` resolves, serving HTTP when `http` is given
/// (the listener is bound here; a bind failure is an error before anything starts).
pub async fn run(
    session: Session,
    cfg: CoordinatorConfig,
    http: Option<HttpConfig>,
    shutdown: impl Future<Output = ()>,
) -> Result<(), RunError> {
    let listener = match &http {
        Some(h) => Some(
            tokio::net::TcpListener::bind(h.addr)
                .await
                .map_err(|e| RunError::Bind { addr: h.addr, cause: e })?,
        ),
        None => None,
    };
    let coordinator = Coordinator::start(session, cfg).await?;
    let server = match (http, listener) {
        (Some(h), Some(l)) => {
            let local = l.local_addr().map_err(|e| RunError::Bind { addr: h.addr, cause: e })?;
            if crate::http::viewer_embedded() {
                tracing::info!("web viewer at http://{local}/");
            } else {
                tracing::warn!("HTTP API at http://{local}/ (viewer not embedded in this build)");
            }
            let router = coordinator.http_router(&h);
            let mut rx = coordinator.stop_http.subscribe();
            let stop = async move {
                let _ = rx.wait_for(|v| *v).await;
            };
            Some(tokio::spawn(crate::http::serve(l, router, h, stop)))
        }
        _ => None,
    };
    shutdown.await;
    tracing::info!("coordinator shutting down");
    coordinator.stop_http.send_replace(true);
    if let Some(s) = server {
        match s.await {
            Ok(Ok(())) => {}
            Ok(Err(e)) => tracing::warn!(error = %e, "HTTP server stopped with an error"),
            Err(e) => tracing::warn!(error = %e, "HTTP server task failed"),
        }
    }
    coordinator.stop().await;
    Ok(())
}

impl Coordinator {
    /// The HTTP API and viewer over this coordinator (no socket: serve it with
    /// [`crate::http::serve`], or call it in process).
    pub fn http_router(&self, cfg: &HttpConfig) -> axum::Router {
        crate::http::router(crate::http::AppState::new(
            self.ctx.clone(),
            cfg,
            self.stop_http.subscribe(),
        ))
    }

    /// Stops the workers, the queryables and the engine thread.
    pub async fn stop(mut self) {
        let _ = self.stop_http.send(true);
        let _ = self.stop_workers.send(true);
        for w in std::mem::take(&mut self.workers) {
            let _ = tokio::time::timeout(Duration::from_secs(10), w).await;
        }
        self.await_departures().await;
        for t in self.tasks {
            t.abort();
        }
        self.ctx.engine.stop();
        let thread = self.thread;
        let _ = tokio::task::spawn_blocking(move || thread.join()).await;
    }

    /// Waits (up to two seconds) until the engine has seen every in-process worker leave.
    /// A stopped worker's liveliness token is gone, but the engine hears of that through
    /// the liveliness subscriber: stopping it first would lose the departure (the drained
    /// worker's "worker left" line) and stop the engine with the event still in flight.
    async fn await_departures(&self) {
        let until = Instant::now() + Duration::from_secs(2);
        while Instant::now() < until {
            let Ok(Ok(list)) = self.ctx.engine.workers().await else { return };
            if !list.workers.iter().any(|w| w.alive && self.worker_ids.contains(&w.worker)) {
                return;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        tracing::debug!("the engine did not see every in-process worker leave in time");
    }

    /// Opens the store, recovers unfinished jobs, declares the queryables and starts the
    /// engine thread and the in-process workers.
    pub async fn start(session: Session, cfg: CoordinatorConfig) -> Result<Coordinator, RunError> {
        let store_cfg =
            StoreConfig { dir: cfg.db.clone(), cache_capacity_bytes: cfg.cache_capacity_bytes };
        let keep = cfg.engine.max_finished_jobs;
        let (store, epoch, recovered) = tokio::task::spawn_blocking(move || -> Result<_, RunError> {
            let (store, outcome) = SledStore::open(&store_cfg)?;
            if let OpenOutcome::Quarantined(p) = &outcome {
                tracing::error!(moved_to = %p.display(), "the database was corrupt: started with an empty one");
            }
            let store: crate::store::Store = store;
            let epoch = store.next_epoch()?;
            let recovered = actor::load(&store, keep)?;
            Ok((store, epoch, recovered))
        })
        .await
        .map_err(|e| RunError::Internal(e.to_string()))??;
        let resumed = recovered
            .iter()
            .filter(|e| matches!(e, Event::Recover { record, .. } if !record.state.is_terminal()))
            .count();
        tracing::info!(epoch, resumed, db = %cfg.db.display(), "coordinator starting");

        let origin = Instant::now();
        let mut engine = Engine::new(cfg.engine.clone(), epoch);
        for e in recovered {
            engine.handle(0, e);
        }
        let (events_tx, events_rx) = mpsc::unbounded_channel();
        let (engine, thread) =
            actor::spawn(engine, cfg.engine.clone(), store.clone(), events_tx, origin);
        let meshes = (cfg.workers > 0).then(|| worker::SharedMeshes::new(IN_PROCESS_MESHES));
        let ctx = Arc::new(Ctx {
            session: session.clone(),
            keys: cfg.keys.clone(),
            engine: engine.clone(),
            store,
            claim_wait_ms: cfg.claim_wait_ms,
            origin,
            events: tokio::sync::broadcast::channel(1024).0,
            meshes: meshes.clone(),
            uploads: Default::default(),
            pending: Default::default(),
        });
        let tasks = serve::start(ctx.clone(), events_rx).await?;

        let (stop_tx, stop_rx) = watch::channel(false);
        let mut workers = Vec::new();
        let mut worker_ids = Vec::new();
        let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(2);
        // By default the in-process workers share one pool of every core: a task's parallel
        // parts (an index, a round's draw) then use the threads the other workers leave idle.
        let pool = match (cfg.workers, cfg.worker_threads) {
            (0, _) | (_, 1..) => None,
            _ => Some(Arc::new(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(cores)
                    .thread_name(|i| format!("dnaas-embedded-{i}"))
                    .build()
                    .map_err(|e| {
                        RunError::Internal(format!("cannot start the worker pool: {e}"))
                    })?,
            )),
        };
        for i in 0..cfg.workers {
            // Used without the shared pool only, that is with explicit threads.
            let threads = cfg.worker_threads.max(1);
            let id = WorkerId::new(format!("embedded-{}-{i}", std::process::id()))
                .map_err(|e| RunError::Internal(e.to_string()))?;
            worker_ids.push(id.clone());
            let wcfg = worker::WorkerConfig {
                id,
                slots: cfg.worker_slots.max(1),
                threads,
                pool: pool.clone(),
                keys: cfg.keys.clone(),
                mesh_cache: IN_PROCESS_MESHES,
                shared_meshes: meshes.clone(),
                drain: Duration::from_secs(5),
                timeouts: worker::Timeouts::default(),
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
        Ok(Coordinator {
            ctx,
            tasks,
            workers,
            worker_ids,
            stop_workers: stop_tx,
            stop_http: watch::channel(false).0,
            thread,
        })
    }
}
