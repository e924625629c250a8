//! `dnaas plan --local` and `dnaas hash`: read a mesh (see `mesh_input`), load it with the
//! planner, plan in process on a rayon pool, write the grasp set.

use std::io::IsTerminal;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, anyhow};
use planner::export::Format;
use planner::mesh::{LoadOptions, load};
use planner::pipeline::PreparedMesh;
use planner::pipeline::local::{Chunking, StageDone, plan, stage_timings};

use crate::cli::{HashArgs, PlanArgs};
use crate::exit::{CmdResult, Failure};
use crate::mesh_input::{declared_format, max_bytes, read_mesh};
use crate::out::note;

fn write_output(bytes: &[u8], out: Option<&Path>, format: Format) -> CmdResult {
    match out {
        Some(p) => std::fs::write(p, bytes)
            .with_context(|| format!("cannot write {}", p.display()))
            .map_err(Failure::Usage),
        // JSON ends with the newline a terminal wants; the other formats end their own.
        None if format == Format::Json => crate::out::stdout(bytes),
        None if !format.is_text() && std::io::stdout().is_terminal() => Err(Failure::Usage(
            anyhow!("--format {} is binary: write it with --out FILE or a redirect", format.name()),
        )),
        None => crate::out::stdout_raw(bytes),
    }
}

/// A grasp set in `format` (JSON pretty-printed unless `compact`), as every command
/// writes it.
pub(crate) fn encode_set(
    set: &planner::output::GraspSet,
    compact: bool,
    format: Format,
) -> Result<Vec<u8>, Failure> {
    planner::export::encode(set, format, compact)
        .context("cannot encode the grasp set")
        .map_err(Failure::Usage)
}

/// Writes a grasp set in `format` to `out` or stdout.
pub(crate) fn write_set(
    set: &planner::output::GraspSet,
    out: Option<&Path>,
    compact: bool,
    format: Format,
) -> CmdResult {
    write_output(&encode_set(set, compact, format)?, out, format)
}

/// The threads of a command that loads (and plans) in this process: `threads` in all
/// (default: one per core), this thread one of them (its pool is then never freed, which
/// is moot for a command). A pool beside an idle main thread starts one more thread, and
/// under mimalloc each thread's first allocation takes a fresh 2 MiB page that the kernel
/// zeroes: on the 72,704-face endstop one `dnaas hash` took about 14 such pages, and 9
/// with this thread in the pool.
fn command_pool(threads: Option<usize>) -> rayon::ThreadPoolBuilder {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .use_current_thread()
        .thread_name(|i| format!("dnaas-plan-{i}"))
}

/// Files under this size are hashed on this thread alone: a second thread costs more to
/// start (and to give its first 2 MiB page) than it saves on them. Measured on the shared
/// meshes, whole `dnaas hash` processes: one thread 2.6-3.7 ms against 3.6-5.4 ms with two
/// from 30 to 424 KB, about even from 0.8 to 1.9 MB, and 2 ms slower at 3 MB.
const ONE_THREAD_HASH_BYTES: u64 = 1 << 20;

pub(crate) fn run_hash(args: &HashArgs) -> CmdResult {
    // The load's pool has this thread in it (see `command_pool`); a small regular file gets
    // no other thread (stdin and examples get the default).
    let small =
        std::fs::metadata(&args.mesh).is_ok_and(|m| m.is_file() && m.len() < ONE_THREAD_HASH_BYTES);
    let _ = command_pool(small.then_some(1)).build_global();
    let bytes = read_mesh(&args.mesh, max_bytes())?;
    let opts = LoadOptions {
        declared: declared_format(&args.mesh),
        units: args.units.into(),
        ..Default::default()
    };
    let loaded = load(&bytes, &opts)
        .with_context(|| format!("{} was refused", args.mesh.display()))
        .map_err(Failure::Refused)?;
    crate::out::stdout(loaded.mesh.hash().to_string().as_bytes())
}

pub(crate) fn run_plan(args: &PlanArgs) -> CmdResult {
    if !args.local {
        return Err(Failure::Usage(anyhow!(
            "`dnaas plan` plans in this process and needs --local; use `dnaas submit` for a cluster"
        )));
    }
    let params = args.params.to_params().map_err(Failure::Usage)?;
    params.validate().map_err(|e| Failure::Refused(e.into()))?;
    // One pool for the whole request: loading and indexing run on it too.
    let pool = command_pool(args.threads)
        .build()
        .context("cannot start the worker threads")
        .map_err(Failure::Usage)?;
    let start = Instant::now();
    let bytes = pool.install(|| read_mesh(&args.mesh, max_bytes()))?;
    let opts = LoadOptions {
        declared: declared_format(&args.mesh),
        units: params.units,
        ..Default::default()
    };
    let loaded = pool
        .install(|| load(&bytes, &opts))
        .with_context(|| format!("{} was refused", args.mesh.display()))
        .map_err(Failure::Refused)?;
    drop(bytes);
    for w in &loaded.report.warnings {
        tracing::warn!("{w}");
    }
    let shown = loaded.report.warnings.clone();
    let prepared =
        pool.install(|| PreparedMesh::new(loaded)).map_err(|e| Failure::Refused(e.into()))?;
    let mut marks = Vec::with_capacity(4);
    let mut set = pool
        .install(|| {
            plan(&prepared, &params, Chunking::default(), |s: StageDone| {
                marks.push((s, Instant::now()))
            })
        })
        .map_err(|e| Failure::Refused(e.into()))?;
    set.timings_ms = stage_timings(start, &marks, Instant::now());
    write_set(&set, args.out.as_deref(), args.compact, args.output.get())?;
    // Planning warnings (the loader's were shown above).
    for w in set.mesh.warnings.iter().filter(|w| !shown.contains(w)) {
        tracing::warn!("{w}");
    }
    let t = &set.timings_ms;
    note!(
        "{} grasps, {} stable poses for mesh {} ({} faces) in {:.0} ms (prepare {:.0}, sample {:.0}, collide {:.0}, robust {:.0})",
        set.grasps.len(),
        set.stable_poses.len(),
        &set.mesh.hash[..12],
        set.mesh.faces,
        t.total,
        t.prepare,
        t.sample,
        t.collide,
        t.robust
    );
    Ok(())
}
