//! `dnaas-bench`: the timing experiment of the DNaaS paper (Fig. 6-7), on this machine.
//!
//! The endstop holder (284 faces), bar clamp and spray bottle from `--meshes DIR` (default
//! `../shared/meshes` when present), each 4-way subdivided up to four times (284 → 72,704
//! faces), planned with the `dnaas` profile; per-stage wall times (prepare, sample, collide,
//! robust), median of `--repeat` runs, as a Markdown table on stdout and CSV in `--csv`. Also
//! the 20k-face icosphere (the paper's sphere anomaly) in both profiles. Without real meshes
//! it times generated parts instead (a 284-face cylinder and a box) and says so.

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

fn main() -> Result<()> {
    let args: Args = protocol::cli::parse_args();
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
