//! Times the Ferrari-Canny metric per evaluation (run with `--release`).
//!
//! `cargo run --release -p planner --example epsilon_timing`
//!
//! Figures are on-CPU time of the timing thread (the machine may be shared), per evaluation.

use planner::math::{Point3, Vec3};
use planner::quality::{
    Contact, EpsilonWorkspace, QualityConfig, boundary_distance, ferrari_canny_l1_with, min_norm,
    wrench_set,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// A perturbed antipodal grasp: random axis, half-widths 1-5 cm, normals tilted up to
/// `max_tilt` rad, COM up to 1 cm off the axis (what the robust Monte-Carlo evaluates).
fn grasp(rng: &mut ChaCha8Rng, max_tilt: f64) -> ([Contact; 2], Point3) {
    let unit = |rng: &mut ChaCha8Rng| loop {
        let v = Vec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if v.norm_squared() > 0.1 && v.norm_squared() < 1.0 {
            return v.normalize();
        }
    };
    let a = unit(rng);
    let tilt = |rng: &mut ChaCha8Rng, n: Vec3| {
        let t = unit(rng);
        (n + t * rng.random_range(0.0..max_tilt)).normalize()
    };
    let (r1, r2) = (rng.random_range(0.01..0.05), rng.random_range(0.01..0.05));
    let n1 = tilt(rng, -a);
    let n2 = tilt(rng, a);
    let com = Point3::from(unit(rng) * rng.random_range(0.0..0.01));
    ([Contact::new(Point3::from(-a * r1), n1, a), Contact::new(Point3::from(a * r2), n2, -a)], com)
}

/// On-CPU time of this thread in ns (Linux `schedstat`; falls back to wall time elsewhere).
fn cpu_ns(wall: &Instant) -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse::<f64>().ok()))
        .unwrap_or_else(|| wall.elapsed().as_nanos() as f64)
}

/// Mean on-CPU µs per item of `f` (over `n` items), repeated for at least 0.3 s.
fn time(n: usize, mut f: impl FnMut() -> f64) -> (f64, f64) {
    let wall = Instant::now();
    let start = cpu_ns(&wall);
    let mut sink = 0.0;
    let mut reps = 0;
    while reps < 3 || wall.elapsed().as_secs_f64() < 0.3 {
        sink += f();
        reps += 1;
    }
    ((cpu_ns(&wall) - start) * 1e-3 / (n * reps) as f64, sink / reps as f64)
}

fn main() {
    let mut ws = EpsilonWorkspace::new();
    let box_pair = [
        Contact::new(Point3::new(0.02, 0.0, 0.0), Vec3::x(), -Vec3::x()),
        Contact::new(Point3::new(-0.02, 0.0, 0.0), -Vec3::x(), Vec3::x()),
    ];
    for faces in [3usize, 4, 8] {
        let cfg = QualityConfig { cone_faces: faces, ..QualityConfig::dnaas() };
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let grasps: Vec<_> = (0..2000).map(|_| grasp(&mut rng, 0.25)).collect();
        let (eps_us, _) = time(grasps.len(), || {
            grasps
                .iter()
                .map(|(cs, com)| ferrari_canny_l1_with(&mut ws, cs, com, &cfg).unwrap_or(0.0))
                .sum()
        });
        let sets: Vec<Vec<_>> = grasps
            .iter()
            .map(|(cs, com)| {
                let mut w = Vec::new();
                let _ = wrench_set(cs, com, &cfg, &mut w);
                w
            })
            .collect();
        let (mn_us, _) =
            time(sets.len(), || sets.iter().map(|w| min_norm(w).map_or(0.0, |m| m.norm)).sum());
        let (hull_us, _) =
            time(sets.len(), || sets.iter().map(|w| boundary_distance(w).unwrap_or(0.0)).sum());
        let positive = grasps
            .iter()
            .filter(|(cs, com)| ferrari_canny_l1_with(&mut ws, cs, com, &cfg).unwrap_or(0.0) > 0.0)
            .count();
        let (box_us, e_box) = time(200, || {
            (0..200)
                .map(|_| {
                    ferrari_canny_l1_with(&mut ws, &box_pair, &Point3::origin(), &cfg)
                        .unwrap_or(0.0)
                })
                .sum::<f64>()
                / 200.0
        });
        println!(
            "N_c {faces} ({} wrenches): epsilon {eps_us:.2} us/eval (min-norm {mn_us:.2}, hull \
             {hull_us:.2}); {positive}/{} positive; exact box grasp {box_us:.2} us (eps {:.6e})",
            2 * (faces + 2),
            grasps.len(),
            e_box
        );
    }
}
