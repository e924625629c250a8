//! `dnaas-coordinator`: the cluster's coordinator. With `--listen` (the default) it routes
//! zenoh itself, so one process needs no zenohd; `--workers N` adds N in-process workers
//! (the embedded default: one command runs the whole service).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use coordinator::CoordinatorConfig;
use coordinator::engine::EngineConfig;
use coordinator::http::HttpConfig;
use protocol::KeySpace;
use protocol::session::{DEFAULT_ENDPOINT, Mode, zenoh_config};

/// The dnaas coordinator: job intake, task queue, merge, cache.
#[derive(Debug, Parser)]
#[command(name = "dnaas-coordinator", version, about)]
struct Args {
    /// Route zenoh and listen here (repeatable). Default when no --connect is given.
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// Connect to a zenohd router instead of routing (repeatable).
    #[arg(long, value_name = "ENDPOINT", conflicts_with = "listen")]
    connect: Vec<String>,
    /// A zenoh JSON5 config file; the flags override it.
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// Database directory (created if absent).
    #[arg(long, value_name = "DIR", default_value = "dnaas-db")]
    db: PathBuf,
    /// sled's page cache in bytes (memory for cached database pages).
    #[arg(long, value_name = "BYTES", default_value_t = 64 << 20)]
    cache_capacity_bytes: u64,
    /// Seconds a finished job stays in memory (afterwards its status is read from the
    /// database).
    #[arg(long, value_name = "S", default_value_t = 600)]
    retention: u64,
    /// Finished jobs kept in memory at most (the oldest leave first).
    #[arg(long, value_name = "N", default_value_t = 1000)]
    retention_jobs: usize,
    /// In-process workers.
    #[arg(long, value_name = "N", default_value_t = 2)]
    workers: u32,
    /// Slots of each in-process worker.
    #[arg(long, value_name = "K", default_value_t = 2)]
    worker_slots: u32,
    /// Compute threads of each in-process worker (default: cores / workers).
    #[arg(long, value_name = "N", default_value_t = 0)]
    worker_threads: usize,
    /// Key prefix of the cluster.
    #[arg(long, default_value = "dnaas")]
    prefix: String,
    /// Lease length in milliseconds.
    #[arg(long, default_value_t = 10_000)]
    lease_ms: u64,
    /// Failed or expired attempts before a task fails its job.
    #[arg(long, default_value_t = 5)]
    max_attempts: u32,
    /// Jobs queued or running at once; more are refused with a retry hint.
    #[arg(long, default_value_t = 64)]
    queue_capacity: usize,
    /// Grace period after a worker disappears before its leases expire (ms).
    #[arg(long, default_value_t = 2_000)]
    worker_grace_ms: u64,
    /// Long-poll length of an idle worker's claim (ms).
    #[arg(long, default_value_t = 2_000)]
    claim_wait_ms: u64,
    /// Serve the HTTP API and web viewer here (`off` disables it). Default 127.0.0.1:8080;
    /// when the default address is taken the coordinator runs without HTTP (with a warning).
    #[arg(long, value_name = "ADDR|off")]
    http: Option<String>,
    /// Do not serve HTTP (same as `--http off`).
    #[arg(long, conflicts_with = "http")]
    no_http: bool,
    /// Largest accepted upload, bytes (also the mesh loader's file limit).
    #[arg(long, value_name = "BYTES", default_value_t = 64 << 20)]
    max_upload_bytes: usize,
    /// HTTP connections served at once; more wait until one closes.
    #[arg(long, value_name = "N", default_value_t = 256)]
    http_max_connections: usize,
    /// Seconds a client has to send a request's headers (and a stalled body's next bytes).
    #[arg(long, value_name = "S", default_value_t = 10)]
    http_header_timeout: u64,
    /// Seconds a client has to send a whole request body.
    #[arg(long, value_name = "S", default_value_t = 120)]
    http_body_timeout: u64,
}

/// The HTTP settings, or `None` when HTTP is off; `explicit` is whether an address was given.
fn http_config(args: &Args) -> anyhow::Result<Option<(HttpConfig, bool)>> {
    if args.no_http || args.http.as_deref() == Some("off") {
        return Ok(None);
    }
    let explicit = args.http.is_some();
    let addr = args.http.as_deref().unwrap_or(coordinator::http::DEFAULT_ADDR);
    let addr: std::net::SocketAddr = addr.parse().map_err(|e| {
        anyhow::anyhow!("--http {addr:?} is not an address like 127.0.0.1:8080: {e}")
    })?;
    let cfg = HttpConfig {
        addr,
        max_upload_bytes: args.max_upload_bytes.max(1),
        max_connections: args.http_max_connections.max(1),
        header_timeout: Duration::from_secs(args.http_header_timeout.max(1)),
        body_timeout: Duration::from_secs(args.http_body_timeout.max(1)),
        ..HttpConfig::default()
    };
    Ok(Some((cfg, explicit)))
}

async fn shutdown_signal() {
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = term => {}
    }
}

async fn run(args: Args) -> anyhow::Result<()> {
    let keys = KeySpace::new(&args.prefix)?;
    let mut http = http_config(&args)?;
    if let Some((h, false)) = &http {
        // The default address: if something else holds it, run without HTTP rather than fail.
        if let Err(e) = std::net::TcpListener::bind(h.addr) {
            tracing::warn!(addr = %h.addr, error = %e, "HTTP disabled: the default address is taken (use --http ADDR)");
            eprintln!(
                "dnaas-coordinator: HTTP disabled: {} is taken ({e}); use --http ADDR",
                h.addr
            );
            http = None;
        }
    }
    let (mode, listen) = if args.connect.is_empty() {
        let l = if args.listen.is_empty() {
            vec![DEFAULT_ENDPOINT.to_string()]
        } else {
            args.listen.clone()
        };
        (Mode::Router, l)
    } else {
        (Mode::Client, Vec::new())
    };
    let config = zenoh_config(mode, &listen, &args.connect, args.zenoh_config.as_deref(), false)?;
    let session = zenoh::open(config)
        .await
        .map_err(|e| anyhow::anyhow!("cannot open the zenoh session: {e}"))?;
    if mode == Mode::Router {
        eprintln!("dnaas-coordinator: routing on {} (db {})", listen.join(", "), args.db.display());
    } else {
        eprintln!(
            "dnaas-coordinator: connected to {} (db {})",
            args.connect.join(", "),
            args.db.display()
        );
    }
    let engine = EngineConfig {
        lease_ms: args.lease_ms.max(100),
        max_attempts: args.max_attempts.max(1),
        max_active_jobs: args.queue_capacity.max(1),
        worker_grace_ms: args.worker_grace_ms,
        finished_retention_ms: args.retention.saturating_mul(1000),
        max_finished_jobs: args.retention_jobs,
        ..EngineConfig::default()
    };
    let cfg = CoordinatorConfig {
        keys,
        db: args.db.clone(),
        cache_capacity_bytes: args.cache_capacity_bytes,
        engine,
        claim_wait_ms: args.claim_wait_ms,
        workers: args.workers,
        worker_slots: args.worker_slots,
        worker_threads: args.worker_threads,
    };
    coordinator::run(session.clone(), cfg, http.map(|(h, _)| h), shutdown_signal()).await?;
    let _ = tokio::time::timeout(Duration::from_secs(3), session.close()).await;
    Ok(())
}

fn main() -> ExitCode {
    let args = Args::parse();
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,zenoh=warn")),
        )
        .init();
    let rt = match tokio::runtime::Builder::new_multi_thread().enable_all().build() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return ExitCode::from(2);
        }
    };
    match rt.block_on(run(args)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
