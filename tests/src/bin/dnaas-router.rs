//! `dnaas-router`: a plain zenoh router for tests and the namespace test, standing in for
//! `zenohd` 1.10.2 (not installed here) with the same config file: it opens a zenoh session
//! from `--config FILE` (JSON5 or YAML), in router mode unless the file says otherwise (as
//! zenohd does), and routes until SIGTERM or SIGINT. `--listen` and `--cfg KEY:VALUE` are
//! zenohd's flags of the same names. Production deployments run zenohd itself (deploy/).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, anyhow, bail};
use clap::Parser;

/// A zenoh router (zenohd stand-in) for dnaas tests.
#[derive(Debug, Parser)]
#[command(name = "dnaas-router", version, about)]
struct Args {
    /// zenoh config file (JSON5 or YAML), e.g. deploy/zenoh/router.json5.
    #[arg(short, long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Listen here instead of the file's endpoints (repeatable), as zenohd's -l.
    #[arg(short, long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// Set one config value, as zenohd's --cfg (repeatable), e.g.
    /// 'transport/link/tx/lease:3000'.
    #[arg(long, value_name = "KEY:VALUE")]
    cfg: Vec<String>,
}

fn config(args: &Args) -> anyhow::Result<zenoh::Config> {
    let mut c = match &args.config {
        Some(p) => {
            zenoh::Config::from_file(p).map_err(|e| anyhow!("--config {}: {e}", p.display()))?
        }
        None => {
            let mut c = zenoh::Config::default();
            c.insert_json5("scouting/multicast/enabled", "false").map_err(|e| anyhow!("{e}"))?;
            c
        }
    };
    let mode: serde_json::Value =
        serde_json::from_str(&c.get_json("mode").map_err(|e| anyhow!("{e}"))?).context("mode")?;
    match mode.as_str() {
        None => c.insert_json5("mode", "\"router\"").map_err(|e| anyhow!("{e}"))?,
        Some("router") => {}
        Some(other) => bail!("the config sets mode {other:?}; dnaas-router only routes"),
    }
    if !args.listen.is_empty() {
        let list = serde_json::Value::from(args.listen.clone()).to_string();
        c.insert_json5("listen/endpoints", &list)
            .map_err(|e| anyhow!("--listen {}: {e}", args.listen.join(" ")))?;
    }
    for kv in &args.cfg {
        let Some((k, v)) = kv.split_once(':') else {
            bail!("--cfg {kv:?} is not KEY:VALUE");
        };
        c.insert_json5(k, v).map_err(|e| anyhow!("--cfg {kv:?}: {e}"))?;
    }
    Ok(c)
}

async fn run(args: Args) -> anyhow::Result<()> {
    let c = config(&args)?;
    let listen = c.get_json("listen/endpoints").unwrap_or_default();
    let acl = c.get_json("access_control/enabled").unwrap_or_default();
    let session = zenoh::open(c).await.map_err(|e| anyhow!("cannot start the router: {e}"))?;
    tracing::info!(zid = %session.zid(), %listen, %acl, "router up");
    eprintln!("dnaas-router: routing on {listen} (access control enabled: {acl})");
    protocol::cli::shutdown_signal().await;
    tracing::info!("router stopping");
    let _ = tokio::time::timeout(Duration::from_secs(3), session.close()).await;
    Ok(())
}

fn main() -> ExitCode {
    let args: Args = protocol::cli::parse_args();
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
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
