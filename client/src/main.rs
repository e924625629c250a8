//! `dnaas`: the command-line client of dnaas-rs.
//!
//! Exit codes: 0 ok (also when stdout's reader went away, as in `dnaas list | head`); 1 the
//! job failed or the input was refused (for `submit --out-dir`: any mesh of the batch);
//! 2 usage or connection error. Results go to stdout (or `--out`, `--out-dir`); progress,
//! logs and errors go to stderr.

/// mimalloc, not the system allocator: a one-shot process that loads a mesh gets its large
/// buffers as transparent huge pages and reuses what it frees, where the system allocator
/// faults in fresh 4 KiB pages for each of them. Its v2 line (the workspace's `v2` feature),
/// faster here than the default v3 (ARCHITECTURE.md, "Memory").
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

mod batch;
mod cli;
mod cluster;
mod examples;
mod exit;
mod grippers;
mod mesh_input;
mod out;
mod plan_local;

use std::process::ExitCode;

use crate::cli::{Cli, Command};
use crate::exit::Failure;

fn main() -> ExitCode {
    let cli: Cli = protocol::cli::parse_args();
    // zenoh's own warnings (a refused connection, with source paths) would come before the
    // command's one-line error; RUST_LOG brings them back.
    protocol::cli::init_logging(cli.log.log_format, "warn,zenoh=error");
    let result = match cli.command {
        Command::Plan(args) => plan_local::run_plan(&args),
        Command::Hash(args) => plan_local::run_hash(&args),
        Command::Submit(args) => cluster::run_submit(&args),
        Command::Status(args) => cluster::run_status(&args, false),
        Command::Cancel(args) => cluster::run_status(&args, true),
        Command::Grasps(args) => cluster::run_grasps(&args),
        Command::List(args) => cluster::run_list(&args),
        Command::Workers(args) => cluster::run_workers(&args),
        Command::Grippers(args) => grippers::run_grippers(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Refused(e)) => {
            out::note!("error: {}", out::render(&e));
            ExitCode::from(1)
        }
        Err(Failure::Usage(e)) => {
            out::note!("error: {}", out::render(&e));
            ExitCode::from(2)
        }
        Err(Failure::StdoutClosed) => ExitCode::SUCCESS,
    }
}
