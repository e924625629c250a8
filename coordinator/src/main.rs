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
use protocol::cli::{
    ListenArgs, LogFormat, MAX_THREADS, ZenohArgs, slots_parser, threads_parser, u32_in, u64_in,
    usize_in,
};
use protocol::session::Program;

/// The dnaas coordinator: job intake, task queue, merge, cache.
#[derive(Debug, Parser)]
#[command(name = "dnaas-coordinator", version, about)]
struct Args {
    #[command(flatten)]
    listen: ListenArgs,
    #[command(flatten)]
    zenoh: ZenohArgs,
    #[command(flatten)]
    log: protocol::cli::LogArgs,
    /// Database directory (created if absent).
    #[arg(long, value_name = "DIR", default_value = "dnaas-db")]
    db: PathBuf,
    /// sled's page cache in bytes (memory for cached database pages; 1 MiB to 64 GiB).
    #[arg(long, value_name = "BYTES", default_value_t = 64 << 20, value_parser = u64_in(1 << 20, 64 << 30))]
    cache_capacity_bytes: u64,
    /// Seconds a finished job stays in memory (afterwards its status is read from the
    /// database; up to 30 days).
    #[arg(long, value_name = "S", default_value_t = 600, value_parser = u64_in(0, 30 * 86_400))]
    retention: u64,
    /// Finished jobs kept in memory at most (the oldest leave first; 0 to 1,000,000).
    #[arg(long, value_name = "N", default_value_t = 1000, value_parser = usize_in(0, 1_000_000))]
    retention_jobs: usize,
    /// In-process workers (0 to 64).
    #[arg(long, value_name = "N", default_value_t = 2, value_parser = u32_in(0, 64))]
    workers: u32,
    /// Slots of each in-process worker (1 to 256).
    #[arg(long, value_name = "K", default_value_t = 2, value_parser = slots_parser())]
    worker_slots: u32,
    /// Compute threads of each in-process worker (0: the in-process workers share one pool of
    /// every core, so a task's parallel parts use the threads the others leave idle).
    #[arg(long, value_name = "N", default_value_t = 0, value_parser = threads_parser())]
    worker_threads: usize,
    /// Lease length in milliseconds (100 to 3,600,000).
    #[arg(long, value_name = "MS", default_value_t = 10_000, value_parser = u64_in(100, 3_600_000))]
    lease_ms: u64,
    /// Failed or expired attempts before a task fails its job (1 to 100).
    #[arg(long, value_name = "N", default_value_t = 5, value_parser = u32_in(1, 100))]
    max_attempts: u32,
    /// Jobs queued or running at once; more are refused with a retry hint (1 to 100,000).
    #[arg(long, value_name = "N", default_value_t = 64, value_parser = usize_in(1, 100_000))]
    queue_capacity: usize,
    /// Grace period after a worker disappears before its leases expire (ms, up to 600,000).
    #[arg(long, value_name = "MS", default_value_t = 2_000, value_parser = u64_in(0, 600_000))]
    worker_grace_ms: u64,
    /// Long-poll length of an idle worker's claim (ms, up to 30,000); keep it below the
    /// workers' --claim-timeout-ms (default 8,000).
    #[arg(long, value_name = "MS", default_value_t = 2_000, value_parser = u64_in(0, 30_000))]
    claim_wait_ms: u64,
    /// Serve the HTTP API and web viewer here (`off` disables it). Default 127.0.0.1:8080;
    /// when the default address is taken the coordinator runs without HTTP (with a warning).
    #[arg(long, value_name = "ADDR|off")]
    http: Option<String>,
    /// Do not serve HTTP (same as `--http off`).
    #[arg(long, conflicts_with = "http")]
    no_http: bool,
    /// Largest accepted upload, bytes (also the mesh loader's file limit; 1 to 1 GiB).
    #[arg(long, value_name = "BYTES", default_value_t = 64 << 20, value_parser = usize_in(1, 1 << 30))]
    max_upload_bytes: usize,
    /// HTTP connections served at once; more wait until one closes (1 to 65,536).
    #[arg(long, value_name = "N", default_value_t = 256, value_parser = usize_in(1, 65_536))]
    http_max_connections: usize,
    /// Seconds a client has to send a request's headers (and a stalled body's next bytes;
    /// 1 to 3600).
    #[arg(long, value_name = "S", default_value_t = 10, value_parser = u64_in(1, 3_600))]
    http_header_timeout: u64,
    /// Seconds a client has to send a whole request body (1 to 86,400).
    #[arg(long, value_name = "S", default_value_t = 120, value_parser = u64_in(1, 86_400))]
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
        max_upload_bytes: args.max_upload_bytes,
        max_connections: args.http_max_connections,
        header_timeout: Duration::from_secs(args.http_header_timeout),
        body_timeout: Duration::from_secs(args.http_body_timeout),
        ..HttpConfig::default()
    };
    Ok(Some((cfg, explicit)))
}

async fn run(args: Args) -> anyhow::Result<()> {
    let keys = args.zenoh.keys();
    if args.workers > 0 && args.worker_threads.saturating_mul(args.workers as usize) > MAX_THREADS {
        anyhow::bail!(
            "--worker-threads {} x --workers {} is more than {MAX_THREADS} compute threads",
            args.worker_threads,
            args.workers
        );
    }
    let mut http = http_config(&args)?;
    if let Some((h, false)) = &http {
        // The default address: if something else holds it, run without HTTP rather than fail.
        if let Err(e) = std::net::TcpListener::bind(h.addr) {
            tracing::warn!(addr = %h.addr, error = %e, "HTTP disabled: the default address is taken (use --http ADDR)");
            if args.log.log_format == LogFormat::Text {
                eprintln!(
                    "dnaas-coordinator: HTTP disabled: {} is taken ({e}); use --http ADDR",
                    h.addr
                );
            }
            http = None;
        }
    }
    let resolved = args.zenoh.resolve(Program::Coordinator, &args.listen)?;
    let described = resolved.describe();
    if let Some(w) = resolved.warning() {
        tracing::warn!("{w}");
        if args.log.log_format == LogFormat::Text {
            eprintln!("dnaas-coordinator: warning: {w}");
        }
    }
    let session = zenoh::open(resolved.config).await.map_err(|e| {
        let why = protocol::session::zenoh_message(&e);
        anyhow::anyhow!("cannot open the zenoh session ({described}): {why}")
    })?;
    let line = format!("{described} (db {})", args.db.display());
    protocol::cli::notice(args.log.log_format, "dnaas-coordinator", &line);
    let engine = EngineConfig {
        lease_ms: args.lease_ms,
        max_attempts: args.max_attempts,
        max_active_jobs: args.queue_capacity,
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
    coordinator::run(session.clone(), cfg, http.map(|(h, _)| h), protocol::cli::shutdown_signal())
        .await?;
    let _ = tokio::time::timeout(Duration::from_secs(3), session.close()).await;
    Ok(())
}

fn main() -> ExitCode {
    let args: Args = protocol::cli::parse_args();
    let format = args.log.log_format;
    protocol::cli::init_logging(format, "info,zenoh=warn");
    let rt = match tokio::runtime::Builder::new_multi_thread().enable_all().build() {
        Ok(rt) => rt,
        Err(e) => {
            protocol::cli::fatal(format, &format!("cannot start the async runtime: {e}"));
            return ExitCode::from(2);
        }
    };
    match rt.block_on(run(args)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            protocol::cli::fatal(format, &format!("{e:#}"));
            ExitCode::from(2)
        }
    }
}
