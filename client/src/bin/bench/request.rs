//! `dnaas-bench --request`: where one whole request's time goes. Each object is written as
//! an OBJ file and timed from the file: read, every load step (parse, weld, degenerate
//! faces, topology, winding, renumbering, report), the mesh hash, the BVH and the area
//! table, then the plan's stages, with 1 and 2 threads; beside it, the whole `dnaas` process
//! (`dnaas hash` and `dnaas plan --local --profile dnaas`, the binary next to this one), and
//! a growth table (faces vs time and peak memory) from 284 faces to over a million.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use planner::mesh::{Limits, LoadOptions, LoadStep, Mesh, load_observed};
use planner::object::ObjectModel;
use planner::params::{PlanParams, Profile};
use planner::pipeline::PreparedMesh;
use planner::pipeline::local::{Chunking, StageDone, plan};
use planner::sample::SurfaceTable;

/// The columns of the profile table, in order.
pub(crate) const STEPS: [&str; 15] = [
    "read",
    "parse",
    "weld",
    "degenerate",
    "topology",
    "orient",
    "renumber",
    "report",
    "hash",
    "bvh",
    "areas",
    "prepare",
    "sample",
    "collide",
    "robust",
];

/// Limits that admit the million-face rows (the service's defaults stop at 500,000 faces).
pub(crate) fn bench_limits() -> Limits {
    Limits {
        max_faces: 4_000_000,
        max_vertices: 12_000_000,
        max_bytes: 1 << 30,
        ..Limits::default()
    }
}

/// One profiled request: the median of each step (ms) and of the total.
pub(crate) struct Profiled {
    /// Faces of the canonical mesh.
    pub(crate) faces: usize,
    /// Median ms per step, in [`STEPS`] order.
    pub(crate) steps: [f64; STEPS.len()],
    /// Median ms of the whole request (read to grasp set).
    pub(crate) total: f64,
}

/// Times one request from `path` on the current rayon pool, `repeat` times.
pub(crate) fn profile_file(path: &Path, params: &PlanParams, repeat: usize) -> Result<Profiled> {
    let opts = LoadOptions { limits: bench_limits(), ..LoadOptions::default() };
    let mut runs: Vec<[f64; STEPS.len()]> = Vec::new();
    let mut totals = Vec::new();
    let mut faces = 0;
    for _ in 0..repeat.max(1) {
        let mut t = [0.0; STEPS.len()];
        let start = Instant::now();
        let mut prev = start;
        let mark = |i: usize, t: &mut [f64; STEPS.len()], prev: &mut Instant| {
            let now = Instant::now();
            t[i] = (now - *prev).as_secs_f64() * 1e3;
            *prev = now;
        };
        let bytes =
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        mark(0, &mut t, &mut prev);
        let mut steps = Vec::with_capacity(7);
        let loaded = load_observed(&bytes, &opts, |s: LoadStep| steps.push((s, Instant::now())))
            .with_context(|| format!("{} was refused", path.display()))?;
        for (s, at) in steps {
            let i = match s {
                LoadStep::Parse => 1,
                LoadStep::Weld => 2,
                LoadStep::Degenerate => 3,
                LoadStep::Topology => 4,
                LoadStep::Orient => 5,
                LoadStep::Renumber => 6,
                LoadStep::Report => 7,
            };
            t[i] = (at - prev).as_secs_f64() * 1e3;
            prev = at;
        }
        // The parts of `PreparedMesh::new`, one by one (it may overlap them).
        let hash = loaded.mesh.hash();
        mark(8, &mut t, &mut prev);
        let object = ObjectModel::new(&loaded.mesh)?;
        mark(9, &mut t, &mut prev);
        let surface = SurfaceTable::new(&object);
        mark(10, &mut t, &mut prev);
        std::hint::black_box((hash, object, surface));
        let prepared = PreparedMesh::new(loaded)?;
        prev = Instant::now();
        let mut stages = Vec::with_capacity(4);
        let set = plan(&prepared, params, Chunking::default(), |s: StageDone| {
            stages.push((s, Instant::now()))
        })?;
        let end = Instant::now();
        for (s, at) in stages {
            let i = match s {
                StageDone::Prepare => 11,
                StageDone::Sample => 12,
                StageDone::Collide => 13,
                StageDone::Robust => 14,
            };
            t[i] = (at - prev).as_secs_f64() * 1e3;
            prev = at;
        }
        faces = set.mesh.faces;
        // The request builds the index once (in `PreparedMesh::new`): the step-by-step
        // build timed above is taken out of its total.
        let index: f64 = t[8..=10].iter().sum();
        totals.push((end - start).as_secs_f64() * 1e3 - index);
        runs.push(t);
    }
    let mut steps = [0.0; STEPS.len()];
    for (i, s) in steps.iter_mut().enumerate() {
        *s = super::median(runs.iter().map(|r| r[i]).collect());
    }
    Ok(Profiled { faces, steps, total: super::median(totals) })
}

/// The `dnaas` binary next to this one.
pub(crate) fn dnaas_binary() -> Result<PathBuf> {
    let me = std::env::current_exe().context("cannot find this binary's path")?;
    let bin = me.with_file_name(format!("dnaas{}", std::env::consts::EXE_SUFFIX));
    if !bin.is_file() {
        bail!("no dnaas binary at {} (build the client package)", bin.display());
    }
    Ok(bin)
}

/// Median wall time (ms) of `dnaas ARGS` over `repeat` runs.
pub(crate) fn time_process(bin: &Path, args: &[&str], repeat: usize) -> Result<f64> {
    let mut times = Vec::new();
    for _ in 0..repeat.max(1) {
        let start = Instant::now();
        let status = Command::new(bin)
            .args(args)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .status()
            .with_context(|| format!("cannot run {}", bin.display()))?;
        times.push(start.elapsed().as_secs_f64() * 1e3);
        if !status.success() {
            bail!("{} {} failed: {status}", bin.display(), args.join(" "));
        }
    }
    Ok(super::median(times))
}

/// The peak resident set of this process (KiB), from `/proc/self/status`; `None` where
/// that file is missing.
pub(crate) fn peak_rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The current resident set (KiB).
pub(crate) fn rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Writes `mesh` as `dir/<stem>.obj`.
pub(crate) fn write_obj(dir: &Path, stem: &str, mesh: &Mesh) -> Result<PathBuf> {
    let path = dir.join(format!("{stem}.obj"));
    std::fs::write(&path, mesh.to_obj())
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(path)
}

/// The plan parameters of every request row.
pub(crate) fn request_params(width: f64) -> PlanParams {
    let mut params = PlanParams { profile: Profile::Dnaas, ..PlanParams::default() };
    params.gripper.width = width;
    params
}
