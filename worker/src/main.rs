//! `dnaas-worker`: a stateless compute node. Connects to a coordinator (or a zenohd router
//! in front of it), pulls tasks, computes them, returns results. Start as many as you like,
//! on any machine.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use protocol::session::{DEFAULT_ENDPOINT, Mode, zenoh_config};
use protocol::{KeySpace, WorkerId};
use worker::{Faults, WorkerConfig};

/// Stateless dnaas compute node.
#[derive(Debug, Parser)]
#[command(name = "dnaas-worker", version, about)]
struct Args {
    /// Router or coordinator endpoint to connect to (repeatable).
    #[arg(long, value_name = "ENDPOINT", default_value = DEFAULT_ENDPOINT)]
    connect: Vec<String>,
    /// A zenoh JSON5 config file; the flags override it.
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// Compute threads (default: all cores).
    #[arg(long, value_name = "N", default_value_t = 0)]
    threads: usize,
    /// Tasks held at once.
    #[arg(long, value_name = "K", default_value_t = 2)]
    slots: u32,
    /// Worker id (default: host name and process id).
    #[arg(long)]
    id: Option<String>,
    /// Key prefix of the cluster.
    #[arg(long, default_value = "dnaas")]
    prefix: String,
    /// Prepared meshes kept in memory.
    #[arg(long, default_value_t = 8)]
    mesh_cache: usize,
    /// Seconds to let running tasks finish on SIGTERM before handing them back.
    #[arg(long, default_value_t = 10)]
    drain_secs: u64,
}

fn default_id() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|_| "worker".into());
    let host: String =
        host.chars().filter(|c| c.is_ascii_alphanumeric() || *c == '-' || *c == '.').collect();
    format!("{host}-{}", std::process::id())
}

fn faults_from_env() -> Faults {
    let delay =
        std::env::var("DNAAS_TEST_TASK_DELAY_MS").ok().and_then(|v| v.parse().ok()).unwrap_or(0);
    Faults {
        task_delay: Duration::from_millis(delay),
        duplicate_results: std::env::var("DNAAS_TEST_DUPLICATE_RESULTS").is_ok_and(|v| v == "1"),
    }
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
    let id = WorkerId::new(args.id.clone().unwrap_or_else(default_id)).context("invalid --id")?;
    let config =
        zenoh_config(Mode::Client, &[], &args.connect, args.zenoh_config.as_deref(), true)?;
    tracing::info!(connect = ?args.connect, "connecting (waits for the router)");
    let session = zenoh::open(config)
        .await
        .map_err(|e| anyhow::anyhow!("cannot open the zenoh session: {e}"))?;
    let cfg = WorkerConfig {
        id,
        slots: args.slots.max(1),
        threads: args.threads,
        keys,
        mesh_cache: args.mesh_cache,
        drain: Duration::from_secs(args.drain_secs),
        faults: faults_from_env(),
    };
    worker::run(session.clone(), cfg, shutdown_signal()).await?;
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
