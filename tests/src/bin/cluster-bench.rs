//! `cluster-bench`: the queue and cache figures of issue 3, with real processes on loopback.
//!
//! 1. Coordinator round trips: a no-op job of `--noop-tasks` tasks through a coordinator
//!    with no in-process workers and 1, 2 and 4 `dnaas-worker` processes; leases+results/s.
//! 2. The 72,704-face request (the endstop holder subdivided 4 times, `dnaas` profile; a
//!    284-face generated cylinder subdivided the same way without real meshes):
//!    `dnaas submit --wait` to the embedded cluster vs `dnaas plan --local`, whole-command
//!    wall time: the first request (cold) and the median of the later ones (distinct seeds,
//!    so none is a cache hit; the workers keep the prepared mesh).
//! 3. A cached grasp set read over zenoh by (mesh hash, params hash) and by mesh hash
//!    (list, then set): p50 and p99 of `--reads` reads.
//! 4. With `--dataset`: the shared meshes (when there are any) plus `--parts` generated
//!    parts through `dnaas submit DIR --wait --out-dir OUT` against a coordinator with 1, 2
//!    and 4 worker processes: meshes per minute and grasps per second, then the same batch
//!    again (every mesh answered from the cache).
//!
//! Binaries are taken from the same folder as this one (`cargo build --release --workspace`).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use clap::Parser;
use dnaas_tests::{Cluster, read_set};
use planner::mesh::{LoadOptions, MeshHash, load};
use planner::shapes::{bench_cylinder, subdivide};
use protocol::msg::{GraspsReply, JobState, StatusReply, Submission, SubmitReply};
use protocol::session::{Program, SessionSpec, resolve};
use protocol::{JobId, KeySpace, ParamsHash, rpc};

/// Queue, embedded-cluster and cached-read benchmarks.
#[derive(Debug, Parser)]
struct Args {
    /// Folder holding dnaas_endstop_holder.obj and the dataset's real meshes (default:
    /// ../shared/meshes when present, otherwise generated parts only).
    #[arg(long)]
    meshes: Option<PathBuf>,
    /// Tasks of each no-op job.
    #[arg(long, default_value_t = 20_000)]
    noop_tasks: u32,
    /// Worker process counts for the no-op runs.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4")]
    workers: Vec<usize>,
    /// Slot counts of each no-op worker (one row per worker count and slot count).
    #[arg(long, value_delimiter = ',', default_value = "4,16,64")]
    slots: Vec<u32>,
    /// Runs of the 72k request in each mode: each of the first `--cold` is on a mesh the
    /// cluster has not seen (the endstop moved by a micrometre per run), the rest submit the
    /// first file again with a new seed.
    #[arg(long, default_value_t = 8)]
    repeat: usize,
    /// How many of the runs are first requests for a mesh (at least 1, at most `--repeat`).
    #[arg(long, default_value_t = 4)]
    cold: usize,
    /// Cached reads timed.
    #[arg(long, default_value_t = 1000)]
    reads: usize,
    /// Skip the 72k comparison.
    #[arg(long)]
    no_plan: bool,
    /// One JSON object per line (each with a `bench` field) instead of markdown tables.
    #[arg(long)]
    json: bool,
    /// Skip the no-op runs.
    #[arg(long)]
    no_noop: bool,
    /// Run the dataset benchmark (batch submission of a folder of meshes).
    #[arg(long)]
    dataset: bool,
    /// Generated parts added to the shared meshes in the dataset.
    #[arg(long, default_value_t = 200)]
    parts: usize,
    /// Worker process counts for the dataset runs.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4")]
    dataset_workers: Vec<usize>,
}

/// Prints markdown (headings, tables, notes) or, with `--json`, only the rows as JSON lines.
struct Out {
    json: bool,
}

impl Out {
    fn text(&self, s: impl std::fmt::Display) {
        if !self.json {
            println!("{s}");
        }
    }

    fn row(&self, md: impl std::fmt::Display, json: serde_json::Value) {
        if self.json {
            println!("{json}");
        } else {
            println!("{md}");
        }
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

async fn session(endpoint: &str) -> Result<zenoh::Session> {
    let spec = SessionSpec { connect: vec![endpoint.to_string()], ..SessionSpec::default() };
    let cfg = resolve(Program::Client, &spec)?.config;
    zenoh::open(cfg).await.map_err(|e| anyhow!("zenoh: {e}"))
}

async fn wait_done(
    s: &zenoh::Session,
    keys: &KeySpace,
    job: &JobId,
    limit: Duration,
) -> Result<()> {
    let deadline = Instant::now() + limit;
    while Instant::now() < deadline {
        match rpc::call::<_, StatusReply>(s, &keys.job_status(job), &(), Duration::from_secs(10))
            .await?
        {
            StatusReply::Status(st) if st.state == JobState::Done => return Ok(()),
            StatusReply::Status(st) if st.state.is_terminal() => {
                bail!("job ended {:?}: {:?}", st.state, st.error)
            }
            StatusReply::Status(_) => tokio::time::sleep(Duration::from_millis(5)).await, // ok: poll interval
            StatusReply::Refused(r) => bail!("status refused: {}", r.message),
        }
    }
    bail!("job {job} not done after {limit:?}")
}

async fn noop_runs(args: &Args, out: &Out) -> Result<()> {
    out.text(format!("## Coordinator round trips (no-op tasks, {} per job)\n", args.noop_tasks));
    out.text(
        "| worker processes | slots each | tasks | seconds | leases+results per s | coordinator CPU µs per task |",
    );
    out.text("|---:|---:|---:|---:|---:|---:|");
    for &slots in &args.slots {
        for &n in &args.workers {
            let tasks = args.noop_tasks;
            let (secs, rate, cpu_us) = noop_run(n, slots, tasks).await?;
            out.row(
                format!("| {n} | {slots} | {tasks} | {secs:.2} | {rate:.0} | {cpu_us:.1} |"),
                serde_json::json!({
                    "bench": "noop", "workers": n, "slots": slots, "tasks": tasks,
                    "tasks_per_s": rate.round(), "coordinator_cpu_us_per_task": cpu_us,
                }),
            );
        }
    }
    out.text("");
    Ok(())
}

/// CPU seconds (user + system) a process has used so far, from `/proc/<pid>/stat`.
fn cpu_seconds(pid: u32) -> Result<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))?;
    // Fields after the command name (which is in parentheses and may hold spaces).
    let rest = stat.rsplit_once(')').context("malformed /proc stat")?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 =
        f.get(11).context("utime")?.parse::<f64>()? + f.get(12).context("stime")?.parse::<f64>()?;
    // USER_HZ is 100 on Linux.
    Ok(ticks / 100.0)
}

/// One no-op job of `tasks` through `n` worker processes of `slots` slots: (seconds,
/// tasks/s, the coordinator's CPU µs per task).
async fn noop_run(n: usize, slots: u32, tasks: u32) -> Result<(f64, f64, f64)> {
    let mut c = Cluster::new();
    c.start_coordinator(&["--workers", "0"]);
    let slot_arg = slots.to_string();
    for _ in 0..n {
        c.start_worker(&[], &["--slots", &slot_arg]);
    }
    let s = session(&c.endpoint()).await?;
    let keys = KeySpace::new("dnaas")?;
    // Wait until every worker is registered (a warm-up job of one task per slot).
    let warm = submit_noop(&s, &keys, n as u32 * slots).await?;
    wait_done(&s, &keys, &warm, Duration::from_secs(60)).await?;
    let pid = c.coordinator.as_ref().context("coordinator not running")?.id();
    let cpu = cpu_seconds(pid)?;
    let start = Instant::now();
    let job = submit_noop(&s, &keys, tasks).await?;
    wait_done(&s, &keys, &job, Duration::from_secs(600)).await?;
    let secs = start.elapsed().as_secs_f64();
    let cpu_us = (cpu_seconds(pid)? - cpu) * 1e6 / tasks as f64;
    Ok((secs, tasks as f64 / secs, (cpu_us * 10.0).round() / 10.0))
}

async fn submit_noop(s: &zenoh::Session, keys: &KeySpace, tasks: u32) -> Result<JobId> {
    match rpc::call::<_, SubmitReply>(
        s,
        &keys.jobs_submit(),
        &Submission::Noop { tasks },
        Duration::from_secs(10),
    )
    .await?
    {
        SubmitReply::Accepted { job, .. } => Ok(job),
        other => bail!("no-op job not accepted: {other:?}"),
    }
}

/// The 72,704-face mesh, and what it is (the endstop, or its generated stand-in).
fn mesh_72k(meshes: Option<&Path>) -> Result<(planner::mesh::Mesh, &'static str)> {
    let (mut mesh, what) = match meshes {
        Some(dir) => {
            let path = dir.join("dnaas_endstop_holder.obj");
            let bytes = std::fs::read(&path)
                .with_context(|| format!("cannot read {} (--meshes DIR)", path.display()))?;
            (load(&bytes, &LoadOptions::default())?.mesh, "endstop holder")
        }
        None => (bench_cylinder(), "generated 284-face cylinder (no real meshes)"),
    };
    for _ in 0..4 {
        mesh = subdivide(&mesh);
    }
    if mesh.faces.len() != 72_704 {
        bail!("subdivided {what} has {} faces, not 72,704", mesh.faces.len());
    }
    Ok((mesh, what))
}

/// Writes `mesh` moved by `shift` metres along x: the same part to plan, another mesh hash.
fn write_shifted(mesh: &planner::mesh::Mesh, shift: f64, out: &Path) -> Result<()> {
    let mut m = mesh.clone();
    for v in &mut m.vertices {
        v.x += shift;
    }
    std::fs::write(out, m.to_obj())?;
    Ok(())
}

fn timed(cmd: &mut Command) -> Result<f64> {
    let start = Instant::now();
    let o = cmd.stdout(Stdio::null()).stderr(Stdio::piped()).output()?;
    if !o.status.success() {
        bail!("{cmd:?} failed: {}", String::from_utf8_lossy(&o.stderr));
    }
    Ok(start.elapsed().as_secs_f64())
}

async fn plan_runs(args: &Args, out: &Out) -> Result<()> {
    let mut c = Cluster::new();
    let (base, what) = mesh_72k(meshes_dir(args)?.as_deref())?;
    let runs = args.repeat.max(1);
    let cold = args.cold.clamp(1, runs);
    let meshes: Vec<PathBuf> = (0..cold)
        .map(|r| {
            let path = c.path(&format!("endstop_72704_{r}.obj"));
            write_shifted(&base, r as f64 * 1e-6, &path).map(|_| path)
        })
        .collect::<Result<_>>()?;
    c.start_coordinator(&["--workers", "2"]);
    let dnaas = dnaas_tests::bin("dnaas");
    let (mut local, mut cluster) = (Vec::new(), Vec::new());
    let mut last = None;
    for r in 0..runs {
        // The first `cold` runs each plan a mesh the cluster has not seen; the rest submit
        // the first file again with a new seed.
        let (mesh, seed) = match meshes.get(r) {
            Some(m) => (m, "1000".to_string()),
            None => (&meshes[0], (1000 + r).to_string()),
        };
        let lo = c.path(&format!("local-{r}.json"));
        let cl = c.path(&format!("cluster-{r}.json"));
        let common = ["--profile", "dnaas", "--seed", &seed];
        local.push(timed(
            Command::new(&dnaas)
                .arg("plan")
                .arg(mesh)
                .arg("--local")
                .args(common)
                .arg("--out")
                .arg(&lo),
        )?);
        cluster.push(timed(
            Command::new(&dnaas)
                .arg("submit")
                .arg(mesh)
                .args(common)
                .arg("--wait")
                .arg("--out")
                .arg(&cl)
                .arg("--connect")
                .arg(c.endpoint()),
        )?);
        if read_set(&lo) != read_set(&cl) {
            bail!("run {r}: the cluster's grasp set differs from plan --local");
        }
        last = Some(cl);
    }
    // A first request: the client, the coordinator (load, store) and the in-process workers
    // (index) each see the mesh for the first time. Later ones on the same file are
    // recognised by its bytes and reuse the workers' index, as repeated requests on one
    // part do.
    out.text(format!("## 72,704 faces: {what}, dnaas profile (whole command, seconds)\n"));
    out.text(
        "| request | runs | plan --local (2 threads) | submit --wait (embedded, 2 workers) | cluster / local |",
    );
    out.text("|---|---:|---:|---:|---:|");
    let plan_row = |request: &str, l: &[f64], k: &[f64]| {
        let (l, k, runs) = (median(l.to_vec()), median(k.to_vec()), l.len());
        out.row(
            format!("| {request} | {runs} | {l:.3} | {k:.3} | {:.2} |", k / l),
            serde_json::json!({
                "bench": "plan", "request": request, "runs": runs, "local_s": l,
                "cluster_s": k, "ratio": k / l,
            }),
        );
    };
    plan_row("first request for a mesh (median)", &local[..cold], &cluster[..cold]);
    if runs > cold {
        plan_row("the same file again, new seed (median)", &local[cold..], &cluster[cold..]);
    }
    out.text(format!(
        "\nThe cluster's grasp set equalled `plan --local`'s in each of the {runs} runs \
         (compared as JSON without `timings_ms`).\n"
    ));

    let set: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(last.context("no run")?)?)?;
    let mesh_hash: MeshHash = set["mesh"]["hash"].as_str().context("mesh.hash")?.parse()?;
    let params_hash: ParamsHash = set["params_hash"].as_str().context("params_hash")?.parse()?;
    cached_reads(args, out, &c, &mesh_hash, &params_hash).await
}

async fn cached_reads(
    args: &Args,
    out: &Out,
    c: &Cluster,
    mesh: &MeshHash,
    params: &ParamsHash,
) -> Result<()> {
    let s = session(&c.endpoint()).await?;
    let keys = KeySpace::new("dnaas")?;
    let t = Duration::from_secs(10);
    let mut direct = Vec::new();
    let mut by_mesh = Vec::new();
    for _ in 0..args.reads.max(1) {
        let start = Instant::now();
        match rpc::call::<_, GraspsReply>(&s, &keys.grasps(mesh, params), &(), t).await? {
            GraspsReply::Set(_) => {}
            other => bail!("cached read: {other:?}"),
        }
        direct.push(start.elapsed().as_secs_f64() * 1e3);
        let start = Instant::now();
        let p = match rpc::call::<_, GraspsReply>(&s, &keys.grasps_of_mesh(mesh), &(), t).await? {
            GraspsReply::List(l) if !l.is_empty() => l[0].params_hash.clone(),
            other => bail!("list by mesh: {other:?}"),
        };
        match rpc::call::<_, GraspsReply>(&s, &keys.grasps(mesh, &p), &(), t).await? {
            GraspsReply::Set(_) => {}
            other => bail!("cached read: {other:?}"),
        }
        by_mesh.push(start.elapsed().as_secs_f64() * 1e3);
    }
    direct.sort_by(f64::total_cmp);
    by_mesh.sort_by(f64::total_cmp);
    out.text(format!(
        "## Cached grasp set over zenoh, loopback ({} reads, 72,704-face mesh's set)\n",
        args.reads
    ));
    out.text("| read | p50 ms | p99 ms |");
    out.text("|---|---:|---:|");
    for (read, times) in
        [("by (mesh hash, params hash)", &direct), ("by mesh hash (list, then set)", &by_mesh)]
    {
        let (p50, p99) = (percentile(times, 0.5), percentile(times, 0.99));
        out.row(
            format!("| {read} | {p50:.2} | {p99:.2} |"),
            serde_json::json!({
                "bench": "read", "read": read, "reads": args.reads, "p50_ms": p50, "p99_ms": p99,
            }),
        );
    }
    out.text("");
    Ok(())
}

/// Part `i` of the generated dataset: boxes, cylinders, spheres and tetrahedra of 1.5 to
/// 6 cm, sizes drawn from a fixed sequence (the same dataset every run).
fn generated_part(i: usize) -> planner::mesh::Mesh {
    use planner::shapes::{cuboid, cylinder, icosphere, regular_tetrahedron};
    // A small linear congruential sequence: deterministic, no dependency.
    let mut state = (i as u64).wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    let mut next = move || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        0.015 + 0.045 * ((state >> 11) as f64 / (1u64 << 53) as f64)
    };
    match i % 4 {
        0 => cuboid(next(), next(), next()),
        1 => cylinder(next() / 2.0, next(), 12 + (i % 5) as u32 * 4),
        2 => icosphere(next() / 2.0, 1 + (i % 3) as u32),
        _ => regular_tetrahedron(next() / 2.0),
    }
}

/// The dataset folder: every `.obj` mesh of `meshes` (if any) and `parts` generated ones.
fn write_dataset(meshes: Option<&Path>, parts: usize, dir: &Path) -> Result<usize> {
    std::fs::create_dir_all(dir)?;
    let mut n = 0;
    let mut shared: Vec<PathBuf> = match meshes {
        Some(m) => std::fs::read_dir(m)
            .with_context(|| format!("cannot list {}", m.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "obj"))
            .collect(),
        None => Vec::new(),
    };
    shared.sort();
    for p in &shared {
        std::fs::copy(p, dir.join(p.file_name().context("file name")?))?;
        n += 1;
    }
    for i in 0..parts {
        std::fs::write(dir.join(format!("part_{i:03}.obj")), generated_part(i).to_obj())?;
        n += 1;
    }
    Ok(n)
}

/// Rows of `index.jsonl`: (status counts done/cached/failed, grasps).
fn read_index(path: &Path) -> Result<([usize; 3], u64)> {
    let mut counts = [0usize; 3];
    let mut grasps = 0u64;
    for line in std::fs::read_to_string(path)?.lines() {
        let row: serde_json::Value = serde_json::from_str(line)?;
        match row["status"].as_str() {
            Some("done") => counts[0] += 1,
            Some("cached") => counts[1] += 1,
            Some("failed") => counts[2] += 1,
            other => bail!("index row with status {other:?}"),
        }
        grasps += row["grasps"].as_u64().unwrap_or(0);
    }
    Ok((counts, grasps))
}

async fn dataset_runs(args: &Args, out: &Out) -> Result<()> {
    let data = tempfile::tempdir()?;
    let n = write_dataset(meshes_dir(args)?.as_deref(), args.parts, data.path())?;
    out.text(format!(
        "## Dataset: {n} meshes ({} shared, {} generated) through `dnaas submit DIR --wait \
         --out-dir OUT` (whole command)\n",
        n - args.parts,
        args.parts
    ));
    out.text("| worker processes | run | done | cached | failed | seconds | meshes/min | grasps | grasps/s |");
    out.text("|---:|---|---:|---:|---:|---:|---:|---:|---:|");
    let dnaas = dnaas_tests::bin("dnaas");
    for &w in &args.dataset_workers {
        let mut c = Cluster::new();
        c.start_coordinator(&["--workers", "0"]);
        for _ in 0..w {
            c.start_worker(&[], &[]);
        }
        let s = session(&c.endpoint()).await?;
        let keys = KeySpace::new("dnaas")?;
        let warm = submit_noop(&s, &keys, 8 * w as u32).await?;
        wait_done(&s, &keys, &warm, Duration::from_secs(60)).await?;
        for run in ["first", "again (cache)"] {
            let dir = c.path(&format!("out-{}", run.len()));
            let start = Instant::now();
            let o = Command::new(&dnaas)
                .arg("submit")
                .arg(data.path())
                .args(["--wait", "--connect", &c.endpoint(), "--out-dir"])
                .arg(&dir)
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .output()?;
            let secs = start.elapsed().as_secs_f64();
            let ([done, cached, failed], grasps) = read_index(&dir.join("index.jsonl"))
                .with_context(|| String::from_utf8_lossy(&o.stderr).into_owned())?;
            if done + cached + failed != n {
                bail!("index.jsonl has {} rows for {n} meshes", done + cached + failed);
            }
            let (per_min, per_s) = (n as f64 * 60.0 / secs, grasps as f64 / secs);
            out.row(
                format!(
                    "| {w} | {run} | {done} | {cached} | {failed} | {secs:.1} | {per_min:.0} | \
                     {grasps} | {per_s:.0} |"
                ),
                serde_json::json!({
                    "bench": "dataset", "workers": w, "run": run, "meshes": n, "done": done,
                    "cached": cached, "failed": failed, "seconds": secs,
                    "meshes_per_min": per_min.round(), "grasps": grasps,
                    "grasps_per_s": per_s.round(),
                }),
            );
        }
    }
    out.text("");
    Ok(())
}

/// The real meshes' folder, or `None` for generated parts only.
fn meshes_dir(args: &Args) -> Result<Option<PathBuf>> {
    protocol::cli::bench_meshes(args.meshes.as_deref()).map_err(anyhow::Error::msg)
}

#[tokio::main(flavor = "multi_thread")]

async fn main() -> Result<()> {
    let args = Args::parse();
    let out = Out { json: args.json };
    if !args.no_noop {
        noop_runs(&args, &out).await?;
    }
    if !args.no_plan {
        plan_runs(&args, &out).await?;
    }
    if args.dataset {
        dataset_runs(&args, &out).await?;
    }
    Ok(())
}
