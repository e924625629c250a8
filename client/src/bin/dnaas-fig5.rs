//! `dnaas-fig5`: Fig. 5 of the DNaaS paper, reproduced. The spray bottle planned with the
//! `dnaas` profile and gripper openings of 2, 4 and 6 cm (seeds pooled); one histogram of the
//! collision-free grasps' robust quality per opening, stacked on one quality axis, written as
//! a PNG (`--out`, default `fig5.png`), with the median (solid) and the 90th percentile
//! (dotted) marked. The rows (opening, grasps, median, p90) are printed as a Markdown table.
//! The wider the opening, the more of the bottle's body fits between the jaws: the
//! distribution shifts right (`planner/tests/fidelity.rs` asserts it).

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use planner::mesh::{LoadOptions, load};
use planner::params::{PlanParams, Profile};
use planner::pipeline::PreparedMesh;
use planner::pipeline::local::{Chunking, plan};

#[path = "fig5/raster.rs"]
mod raster;

use raster::{Canvas, Rgb};

/// The paper's Fig. 5 as a PNG.
#[derive(Debug, Parser)]
struct Args {
    /// Folder holding dnaas_spray.obj (default: ../shared/meshes).
    #[arg(long)]
    meshes: Option<PathBuf>,
    /// Where to write the PNG.
    #[arg(long, default_value = "fig5.png")]
    out: PathBuf,
    /// Seeds pooled per opening (1..=N).
    #[arg(long, default_value_t = 5, value_parser = protocol::cli::u64_in(1, 100))]
    seeds: u64,
}

/// Gripper openings of the figure, metres.
const OPENINGS: [f64; 3] = [0.02, 0.04, 0.06];
/// Histogram range and bins (every DNaaS score is at most 0.0157, reference §13.5).
const Q_MAX: f64 = 0.016;
const BINS: usize = 32;

const BAR: [Rgb; 3] = [[0x4c, 0x72, 0xb0], [0xdd, 0x84, 0x52], [0x55, 0xa8, 0x68]];
const INK: Rgb = [0x20, 0x20, 0x20];
const GRID: Rgb = [0xd8, 0xd8, 0xd8];

fn main() -> Result<()> {
    let args: Args = protocol::cli::parse_args();
    let dir = protocol::cli::bench_meshes(args.meshes.as_deref())
        .map_err(anyhow::Error::msg)?
        .context("no ../shared/meshes and no --meshes DIR: the figure needs dnaas_spray.obj")?;
    let path = dir.join("dnaas_spray.obj");
    let bytes = std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let prepared = PreparedMesh::new(load(&bytes, &LoadOptions::default())?)?;
    let mut rows = Vec::new();
    for width in OPENINGS {
        let mut q = Vec::new();
        for seed in 1..=args.seeds {
            let mut params = PlanParams { profile: Profile::Dnaas, seed, ..PlanParams::default() };
            params.gripper.width = width;
            let set = plan(&prepared, &params, Chunking::default(), |_| {})?;
            q.extend(set.grasps.iter().map(|g| g.quality.mean));
        }
        q.sort_by(f64::total_cmp);
        rows.push((width, q));
    }
    let mut table = String::from("| opening | grasps | median | p90 |\n|---:|---:|---:|---:|\n");
    for (w, q) in &rows {
        table += &format!(
            "| {:.0} cm | {} | {:.5} | {:.5} |\n",
            w * 100.0,
            q.len(),
            quantile(q, 0.5),
            quantile(q, 0.9)
        );
    }
    std::io::stdout().lock().write_all(table.as_bytes())?;
    let png = draw(&rows).png();
    std::fs::write(&args.out, png)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    eprintln!("wrote {}", args.out.display());
    Ok(())
}

/// The `p` quantile of sorted `v` (nearest rank), NaN when empty.
fn quantile(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let i = ((v.len() as f64 * p).ceil() as usize).clamp(1, v.len()) - 1;
    v[i]
}

/// Three stacked panels sharing the quality axis.
fn draw(rows: &[(f64, Vec<f64>)]) -> Canvas {
    const W: usize = 900;
    const PANEL: usize = 200;
    const LEFT: usize = 60;
    const RIGHT: usize = 30;
    const TOP: usize = 40;
    let height = TOP + PANEL * rows.len() + 50;
    let mut c = Canvas::new(W, height, [0xff; 3]);
    c.text(LEFT, 14, "robust quality, spray bottle, dnaas profile", INK, 2);
    let plot_w = W - LEFT - RIGHT;
    let x_of = |q: f64| LEFT + ((q / Q_MAX).clamp(0.0, 1.0) * plot_w as f64) as usize;
    for (k, (width, q)) in rows.iter().enumerate() {
        let y0 = TOP + k * PANEL + 10;
        let y1 = TOP + (k + 1) * PANEL - 10;
        let mut counts = [0usize; BINS];
        for &v in q {
            let b = ((v / Q_MAX) * BINS as f64) as usize;
            counts[b.min(BINS - 1)] += 1;
        }
        let top = counts.iter().copied().max().unwrap_or(0).max(1);
        for t in 0..=4 {
            let y = y1 - (y1 - y0) * t / 4;
            c.hline(LEFT, LEFT + plot_w, y, GRID);
        }
        for (b, &n) in counts.iter().enumerate() {
            let xa = LEFT + plot_w * b / BINS + 1;
            let xb = LEFT + plot_w * (b + 1) / BINS - 1;
            let h = (y1 - y0) * n / top;
            c.fill(xa, y1 - h, xb, y1, BAR[k % BAR.len()]);
        }
        c.vline(x_of(quantile(q, 0.5)), y0, y1, INK, 1);
        c.vline(x_of(quantile(q, 0.9)), y0, y1, INK, 3);
        c.hline(LEFT, LEFT + plot_w, y1, INK);
        c.vline(LEFT, y0, y1, INK, 1);
        let label = format!(
            "w={:.0}cm n={} med={:.4} p90={:.4}",
            width * 100.0,
            q.len(),
            quantile(q, 0.5),
            quantile(q, 0.9)
        );
        // Right-aligned (a character is 6 font pixels wide at scale 2).
        let label_x = (LEFT + plot_w).saturating_sub(label.len() * 12 + 8);
        c.text(label_x, y0 + 4, &label, INK, 2);
        // The tallest bar's count, at the top of the count axis.
        c.text(8, y0 + 4, &top.to_string(), INK, 2);
    }
    let axis_y = TOP + PANEL * rows.len() - 10;
    for t in 0..=4 {
        let q = Q_MAX * t as f64 / 4.0;
        let x = x_of(q);
        c.vline(x, axis_y, axis_y + 6, INK, 1);
        let s = format!("{q:.3}");
        c.text(x.saturating_sub(s.len() * 6), axis_y + 12, &s, INK, 2);
    }
    c
}
