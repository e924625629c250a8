//! `dnaas-bench`: the timing experiment of the DNaaS paper (Fig. 6-7), on this machine.
//!
//! The endstop holder (284 faces), bar clamp and spray bottle from `--meshes DIR` (default
//! `../shared/meshes` when present), each 4-way subdivided up to four times (284 → 72,704
//! faces), planned with the `dnaas` profile; per-stage wall times (prepare, sample, collide,
//! robust), median of `--repeat` runs, as a Markdown table on stdout and CSV in `--csv`. Also
//! the 20k-face icosphere (the paper's sphere anomaly) in both profiles. Without real meshes
//! it times generated parts instead (a 284-face cylinder and a box) and says so.
//!
//! `--request` profiles whole requests instead (see `bench/request.rs`).

#[path = "bench/request.rs"]
mod request;

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Parser;
use planner::mesh::{LoadOptions, LoadedMesh, from_triangles, load};
use planner::params::{PlanParams, Profile};
use planner::pipeline::PreparedMesh;
use planner::pipeline::local::{Chunking, StageDone, plan};
use planner::shapes::{bench_cylinder, cuboid, icosphere, subdivide};

/// Per-stage timing benchmark of the planner.
#[derive(Debug, Parser)]
struct Args {
    /// Folder holding the dnaas_*.obj meshes (default: ../shared/meshes when present,
    /// otherwise generated parts).
    #[arg(long)]
    meshes: Option<PathBuf>,
    /// Runs per configuration (the median is reported).
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// Largest subdivision level (each level multiplies the faces by 4).
    #[arg(long, default_value_t = 4)]
    max_level: u32,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Write the rows as CSV here too.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Profile to run the subdivided meshes with.
    #[arg(long, default_value = "dnaas")]
    profile: String,
    /// Profile whole requests instead: every load step and stage from an OBJ file, with 1
    /// and 2 threads, the whole `dnaas` process beside it, and faces vs time and memory
    /// from the first object as given to `--max-level` + 2 subdivisions (284 faces to over
    /// a million by default).
    #[arg(long)]
    request: bool,
    /// (Internal) one request from this OBJ file, printing faces, ms, the resident set
    /// before it and the peak (KiB): a row of `--request`'s growth table.
    #[arg(long, hide = true)]
    request_one: Option<PathBuf>,
    /// (Internal) the gripper opening of `--request-one`.
    #[arg(long, hide = true, default_value_t = 0.05)]
    width: f64,
}

struct Row {
    object: String,
    profile: &'static str,
    faces: usize,
    grasps: usize,
    poses: usize,
    /// Weld, orient, hash and BVH build of the triangles (what a worker does once per mesh).
    load: f64,
    stages: [f64; 5],
}

impl Row {
    /// The row's cells, times with `decimals` digits.
    fn cells(&self, decimals: usize) -> Vec<String> {
        let mut c = vec![
            self.object.clone(),
            self.profile.to_string(),
            self.faces.to_string(),
            self.grasps.to_string(),
            self.poses.to_string(),
        ];
        let times = [self.load].into_iter().chain(self.stages).chain([self.load + self.stages[4]]);
        c.extend(times.map(|t| format!("{t:.decimals$}")));
        c
    }
}

/// The subdivided objects: (name, gripper opening, mesh). The three shared meshes when a
/// folder holds them; otherwise generated parts, with a note on stderr.
fn bench_objects(
    explicit: Option<&std::path::Path>,
) -> Result<Vec<(String, f64, planner::mesh::Mesh)>> {
    let dir = protocol::cli::bench_meshes(explicit).map_err(anyhow::Error::msg)?;
    let mut out = Vec::new();
    if let Some(dir) = &dir {
        for (name, width) in [("endstop_holder", 0.05), ("bar_clamp", 0.06), ("spray", 0.05)] {
            let path = dir.join(format!("dnaas_{name}.obj"));
            let bytes = std::fs::read(&path)
                .with_context(|| format!("cannot read {} (--meshes DIR)", path.display()))?;
            let loaded = load(&bytes, &LoadOptions::default()).with_context(|| name.to_string())?;
            out.push((name.to_string(), width, loaded.mesh));
        }
        return Ok(out);
    }
    eprintln!(
        "note: no {} and no --meshes DIR: timing generated parts (a 284-face cylinder, as \
         many faces as the endstop holder, and a box)",
        protocol::cli::DEFAULT_BENCH_MESHES
    );
    out.push(("cylinder 3x6 cm".to_string(), 0.05, bench_cylinder()));
    out.push(("box 3x4x6 cm".to_string(), 0.05, cuboid(0.03, 0.04, 0.06)));
    Ok(out)
}

/// Builds the prepared mesh `repeat` times; returns the last and the median time (ms).
fn load_timed(mesh: &planner::mesh::Mesh, repeat: usize) -> Result<(PreparedMesh, f64)> {
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..repeat.max(1) {
        let start = Instant::now();
        let loaded: LoadedMesh =
            from_triangles(mesh.vertices.clone(), mesh.faces.clone(), &LoadOptions::default())?;
        last = Some(PreparedMesh::new(loaded)?);
        times.push(start.elapsed().as_secs_f64() * 1e3);
    }
    Ok((last.context("no run")?, median(times)))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time_plan(
    prepared: &PreparedMesh,
    params: &PlanParams,
    repeat: usize,
) -> Result<(usize, usize, [f64; 5])> {
    let mut runs: Vec<[f64; 5]> = Vec::new();
    let mut counts = (0, 0);
    for _ in 0..repeat.max(1) {
        let start = Instant::now();
        let mut marks = Vec::new();
        let set = plan(prepared, params, Chunking::default(), |_s: StageDone| {
            marks.push(Instant::now())
        })?;
        let end = Instant::now();
        let mut prev = start;
        let mut t = [0.0; 5];
        for (i, m) in marks.iter().enumerate() {
            t[i] = (*m - prev).as_secs_f64() * 1e3;
            prev = *m;
        }
        t[4] = (end - start).as_secs_f64() * 1e3;
        runs.push(t);
        counts = (set.grasps.len(), set.stable_poses.len());
    }
    let mut out = [0.0; 5];
    for (i, o) in out.iter_mut().enumerate() {
        *o = median(runs.iter().map(|r| r[i]).collect());
    }
    Ok((counts.0, counts.1, out))
}

/// Writes a Markdown table to stdout; `false` when the reader is gone.
fn print_table(header: &[&str], rows: &[Vec<String>]) -> Result<bool> {
    let mut table = format!("| {} |\n", header.join(" | "));
    table += &format!("|---|{}\n", "---:|".repeat(header.len() - 1));
    for r in rows {
        table += &format!("| {} |\n", r.join(" | "));
    }
    table += "\n";
    match std::io::stdout().lock().write_all(table.as_bytes()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(false),
        other => other.context("cannot write to stdout").map(|()| true),
    }
}

/// `--request`: the three tables of `bench/request.rs`.
fn run_request(args: &Args) -> Result<()> {
    let objects = bench_objects(args.meshes.as_deref())?;
    let dir = TempDir::new()?;
    let (first, first_width, first_mesh) = &objects[0];
    // (label, width, file): every object at `--max-level` (4: 72,704 faces for the endstop
    // holder), and the first two levels further (6: 1,163,264), which the growth table
    // climbs to.
    let (level, top) = (args.max_level, args.max_level + 2);
    let mut files = Vec::new();
    let mut growth = Vec::new();
    let mut mesh = first_mesh.clone();
    for l in 0..=top {
        if l > 0 {
            mesh = subdivide(&mesh);
        }
        let path = request::write_obj(dir.path(), &format!("growth{l}"), &mesh)?;
        if l == level || l == top {
            files.push((first.clone(), *first_width, path.clone()));
        }
        growth.push(path);
    }
    for (name, width, base) in &objects[1..] {
        let mut m = base.clone();
        for _ in 0..level {
            m = subdivide(&m);
        }
        let stem = name.replace(|c: char| !c.is_ascii_alphanumeric(), "_");
        files.push((name.clone(), *width, request::write_obj(dir.path(), &stem, &m)?));
    }
    files.sort_by_key(|f| std::fs::metadata(&f.2).map(|m| m.len()).unwrap_or(0));

    let mut header = vec!["object", "faces", "threads"];
    header.extend(request::STEPS.iter().copied());
    header.push("request");
    let mut rows = Vec::new();
    let mut faces_of = Vec::new();
    for (name, width, path) in &files {
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
            let params = request::request_params(*width);
            let p = pool.install(|| request::profile_file(path, &params, args.repeat))?;
            eprintln!("{name} {} faces, {threads} thread(s): {:.0} ms", p.faces, p.total);
            if threads == 1 {
                faces_of.push(p.faces);
            }
            let mut row = vec![name.clone(), p.faces.to_string(), threads.to_string()];
            row.extend(p.steps.iter().map(|t| format!("{t:.1}")));
            row.push(format!("{:.1}", p.total));
            rows.push(row);
        }
    }
    println!(
        "Request profile (ms, median of {}; from the OBJ file, in this process)\n",
        args.repeat
    );
    if !print_table(&header, &rows)? {
        return Ok(());
    }

    let bin = request::dnaas_binary()?;
    let mut rows = Vec::new();
    for ((name, width, path), faces) in files.iter().zip(faces_of) {
        let size = std::fs::metadata(path)?.len();
        let p = path.to_str().context("temporary path is not UTF-8")?;
        // The CLI keeps the service's limits: a larger mesh is refused, so not timed.
        let limits = planner::mesh::Limits::default();
        let under_limit = faces <= limits.max_faces && size <= limits.max_bytes as u64;
        let hash_cell = if under_limit {
            format!("{:.1}", request::time_process(&bin, &["hash", p], args.repeat)?)
        } else {
            "over the CLI's limit".into()
        };
        let mut row = vec![name.clone(), format!("{:.1}", size as f64 / 1e6), hash_cell];
        let w = format!("{width}");
        for threads in ["1", "2"] {
            if under_limit {
                let ms = request::time_process(
                    &bin,
                    &[
                        "plan",
                        "--local",
                        "--profile",
                        "dnaas",
                        "--gripper-width",
                        &w,
                        "--threads",
                        threads,
                        "--out",
                        "/dev/null",
                        p,
                    ],
                    args.repeat,
                )?;
                row.push(format!("{ms:.1}"));
            } else {
                row.push("over the CLI's limit".into());
            }
        }
        rows.push(row);
    }
    println!("Whole process (ms, median of {}; `{}`)\n", args.repeat, bin.display());
    let header = ["object", "MB", "dnaas hash", "plan, 1 thread", "plan, 2 threads"];
    if !print_table(&header, &rows)? {
        return Ok(());
    }

    let mut rows = Vec::new();
    // Each row in a fresh process (this binary with `--request-one`), so that its peak
    // memory is its own: the median time of `--repeat` runs and the largest peak.
    let me = std::env::current_exe().context("cannot find this binary's path")?;
    for path in &growth {
        let mut times = Vec::new();
        let (mut faces, mut peak, mut base) = (0usize, 0u64, 0u64);
        for _ in 0..args.repeat.max(1) {
            let out = std::process::Command::new(&me)
                .arg("--request-one")
                .arg(path)
                .arg("--width")
                .arg(first_width.to_string())
                .output()
                .with_context(|| format!("cannot run {}", me.display()))?;
            anyhow::ensure!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
            let text = String::from_utf8_lossy(&out.stdout);
            let v: Vec<f64> = text.split_whitespace().filter_map(|w| w.parse().ok()).collect();
            let [f, ms, b, p] = v[..] else { anyhow::bail!("unexpected output {text:?}") };
            times.push(ms);
            (faces, base, peak) = (f as usize, b as u64, peak.max(p as u64));
        }
        let over = peak.saturating_sub(base);
        let total = median(times);
        rows.push(vec![
            first.clone(),
            faces.to_string(),
            format!("{total:.1}"),
            format!("{:.2}", total * 1e3 / faces as f64),
            format!("{:.1}", peak as f64 / 1024.0),
            format!("{:.0}", over as f64 * 1024.0 / faces as f64),
        ]);
    }
    println!("Growth (whole request, one process per run, all threads)\n");
    let header = [
        "object",
        "faces",
        "request ms",
        "us per face",
        "peak RSS MiB",
        "bytes per face over the empty process",
    ];
    print_table(&header, &rows)?;
    Ok(())
}

/// A folder under the system's temporary one, removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> Result<TempDir> {
        let p = std::env::temp_dir().join(format!("dnaas-bench-{}", std::process::id()));
        std::fs::create_dir_all(&p).with_context(|| format!("cannot make {}", p.display()))?;
        Ok(TempDir(p))
    }

    fn path(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn pool_all() -> Result<rayon::ThreadPool> {
    Ok(rayon::ThreadPoolBuilder::new().build()?)
}

fn main() -> Result<()> {
    let args: Args = protocol::cli::parse_args();
    if let Some(path) = &args.request_one {
        let base = request::rss_kib().unwrap_or(0);
        let params = request::request_params(args.width);
        let p = pool_all()?.install(|| request::profile_file(path, &params, 1))?;
        let peak = request::peak_rss_kib().unwrap_or(0);
        println!("{} {:.3} {base} {peak}", p.faces, p.total);
        return Ok(());
    }
    if args.request {
        return run_request(&args);
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(args.threads.unwrap_or(0)).build()?;
    let profile = match args.profile.as_str() {
        "dnaas" => Profile::Dnaas,
        "default" => Profile::Default,
        other => anyhow::bail!("unknown profile {other:?}: expected dnaas or default"),
    };
    let pname = if profile == Profile::Dnaas { "dnaas" } else { "default" };
    let mut rows = Vec::new();
    for (name, width, base) in bench_objects(args.meshes.as_deref())? {
        let mut mesh = base;
        for level in 0..=args.max_level {
            if level > 0 {
                mesh = subdivide(&mesh);
            }
            let (prepared, load) = load_timed(&mesh, args.repeat)?;
            let mut params = PlanParams { profile, ..PlanParams::default() };
            params.gripper.width = width;
            let (g, p, t) = pool.install(|| time_plan(&prepared, &params, args.repeat))?;
            eprintln!("{name} {} faces: {:.0} ms", prepared.mesh.faces.len(), t[4]);
            rows.push(Row {
                object: name.clone(),
                profile: pname,
                faces: prepared.mesh.faces.len(),
                grasps: g,
                poses: p,
                load,
                stages: t,
            });
        }
    }
    for profile in [Profile::Dnaas, Profile::Default] {
        // 4 cm across: fits the default 5 cm opening (a 10 cm sphere has no grasp at all).
        let s = icosphere(0.02, 5);
        let (prepared, load) = load_timed(&s, args.repeat)?;
        let params = PlanParams { profile, ..PlanParams::default() };
        let (g, p, t) = pool.install(|| time_plan(&prepared, &params, args.repeat))?;
        let pn = if profile == Profile::Dnaas { "dnaas" } else { "default" };
        rows.push(Row {
            object: "icosphere r=2cm".into(),
            profile: pn,
            faces: prepared.mesh.faces.len(),
            grasps: g,
            poses: p,
            load,
            stages: t,
        });
    }
    const HEADER: [&str; 12] = [
        "object",
        "profile",
        "faces",
        "grasps",
        "poses",
        "load ms",
        "prepare ms",
        "sample ms",
        "collide ms",
        "robust ms",
        "plan ms",
        "load + plan ms",
    ];
    let header = HEADER;
    let mut table = format!("| {} |\n", header.join(" | "));
    table += &format!("|---|---|{}\n", "---:|".repeat(header.len() - 2));
    for r in &rows {
        table += &format!("| {} |\n", r.cells(1).join(" | "));
    }
    // `dnaas-bench | head -3`: a reader that is gone ends the output quietly.
    match std::io::stdout().lock().write_all(table.as_bytes()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(()),
        other => other.context("cannot write to stdout")?,
    }
    if let Some(csv) = &args.csv {
        let names: Vec<String> =
            header.iter().map(|h| h.replace(" + ", "_").replace(' ', "_")).collect();
        let mut text = names.join(",") + "\n";
        for r in &rows {
            text += &(r.cells(3).join(",") + "\n");
        }
        std::fs::write(csv, text).with_context(|| format!("cannot write {}", csv.display()))?;
    }
    Ok(())
}
