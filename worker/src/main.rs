//! `dnaas-worker`: a stateless compute node. Connects to a coordinator (or a zenohd router
//! in front of it), pulls tasks, computes them, returns results. Start as many as you like,
//! on any machine.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use protocol::WorkerId;
use protocol::cli::{ListenArgs, ZenohArgs, slots_parser, threads_parser, u64_in, usize_in};
use protocol::session::Program;
use worker::{Faults, Timeouts, WorkerConfig};

/// Stateless dnaas compute node.
#[derive(Debug, Parser)]
#[command(name = "dnaas-worker", version, about)]
struct Args {
    #[command(flatten)]
    zenoh: ZenohArgs,
    #[command(flatten)]
    log: protocol::cli::LogArgs,
    /// Compute threads (0: one per core).
    #[arg(long, value_name = "N", default_value_t = 0, value_parser = threads_parser())]
    threads: usize,
    /// Tasks held at once (1 to 256).
    #[arg(long, value_name = "K", default_value_t = 2, value_parser = slots_parser())]
    slots: u32,
    /// Worker id (default: host name and process id).
    #[arg(long)]
    id: Option<String>,
    /// Prepared meshes kept in memory (1 to 1024).
    #[arg(long, value_name = "N", default_value_t = 8, value_parser = usize_in(1, 1024))]
    mesh_cache: usize,
    /// Seconds to let running tasks finish on SIGTERM before handing them back (0 to 3600).
    #[arg(long, value_name = "S", default_value_t = 10, value_parser = u64_in(0, 3600))]
    drain_secs: u64,
    /// Timeout of one claim, ms; must exceed the coordinator's --claim-wait-ms (long-poll).
    #[arg(long, value_name = "MS", default_value_t = 8_000, value_parser = u64_in(100, 600_000))]
    claim_timeout_ms: u64,
    /// Timeout of one lease renewal, ms.
    #[arg(long, value_name = "MS", default_value_t = 3_000, value_parser = u64_in(100, 600_000))]
    renew_timeout_ms: u64,
    /// Timeout of one result delivery (acknowledged once durable), ms.
    #[arg(long, value_name = "MS", default_value_t = 10_000, value_parser = u64_in(100, 600_000))]
    complete_timeout_ms: u64,
    /// Timeout of one mesh fetch, ms.
    #[arg(long, value_name = "MS", default_value_t = 30_000, value_parser = u64_in(100, 600_000))]
    fetch_timeout_ms: u64,
    /// First delay before retrying a failed claim or delivery, ms (doubles per failure).
    #[arg(long, value_name = "MS", default_value_t = 100, value_parser = u64_in(1, 60_000))]
    retry_min_ms: u64,
    /// Longest delay between retries, ms (at least --retry-min-ms).
    #[arg(long, value_name = "MS", default_value_t = 2_000, value_parser = u64_in(1, 600_000))]
    retry_max_ms: u64,
    /// Seconds to keep delivering one result before leaving it to its lease's expiry.
    #[arg(long, value_name = "S", default_value_t = 600, value_parser = u64_in(1, 86_400))]
    give_up_secs: u64,
}

impl Args {
    fn timeouts(&self) -> anyhow::Result<Timeouts> {
        if self.retry_max_ms < self.retry_min_ms {
            anyhow::bail!(
                "--retry-max-ms {} is below --retry-min-ms {}",
                self.retry_max_ms,
                self.retry_min_ms
            );
        }
        Ok(Timeouts {
            claim: Duration::from_millis(self.claim_timeout_ms),
            renew: Duration::from_millis(self.renew_timeout_ms),
            complete: Duration::from_millis(self.complete_timeout_ms),
            fetch: Duration::from_millis(self.fetch_timeout_ms),
            retry_min: Duration::from_millis(self.retry_min_ms),
            retry_max: Duration::from_millis(self.retry_max_ms),
            give_up: Duration::from_secs(self.give_up_secs),
            ..Timeouts::default()
        })
    }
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

async fn run(args: Args) -> anyhow::Result<()> {
    let id = WorkerId::new(args.id.clone().unwrap_or_else(default_id)).context("invalid --id")?;
    let timeouts = args.timeouts()?;
    let resolved = args.zenoh.resolve(Program::Worker, &ListenArgs::default())?;
    tracing::info!("{} (waits for the router)", resolved.describe());
    if let Some(w) = resolved.warning() {
        tracing::warn!("{w}");
    }
    let session = zenoh::open(resolved.config).await.map_err(|e| {
        let why = protocol::session::zenoh_message(&e);
        anyhow::anyhow!("cannot open the zenoh session: {why}")
    })?;
    let cfg = WorkerConfig {
        id,
        slots: args.slots,
        threads: args.threads,
        pool: None,
        keys: args.zenoh.keys(),
        mesh_cache: args.mesh_cache,
        shared_meshes: None,
        drain: Duration::from_secs(args.drain_secs),
        timeouts,
        faults: faults_from_env(),
    };
    worker::run(session.clone(), cfg, protocol::cli::shutdown_signal()).await?;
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
