//! Times the Ferrari-Canny metric per evaluation (run with `--release`).
//!
//! `cargo run --release -p planner --example epsilon_timing`

use planner::math::{Point3, Vec3};
use planner::quality::{
    Contact, EpsilonWorkspace, QualityConfig, ferrari_canny_l1_with, min_norm, wrench_set,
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
    let cs =
        [Contact::new(Point3::from(-a * r1), n1, a), Contact::new(Point3::from(a * r2), n2, -a)];
    (cs, com)
}

fn main() {
    let mut ws = EpsilonWorkspace::new();
    for faces in [3usize, 4, 8] {
        let cfg = QualityConfig { cone_faces: faces, ..QualityConfig::dnaas() };
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let grasps: Vec<_> = (0..2000).map(|_| grasp(&mut rng, 0.25)).collect();
        let reps = if faces == 8 { 1 } else { 10 };
        let mut positive = 0;
        let mut sum = 0.0;
        let start = Instant::now();
        for _ in 0..reps {
            for (cs, com) in &grasps {
                let e = ferrari_canny_l1_with(&mut ws, cs, com, &cfg).unwrap_or(0.0);
                positive += usize::from(e > 0.0);
                sum += e;
            }
        }
        let per = start.elapsed().as_secs_f64() * 1e6 / (reps * grasps.len()) as f64;
        // Min-norm share of the cost.
        let mut w = Vec::new();
        let start = Instant::now();
        let mut k = 0;
        for _ in 0..reps {
            for (cs, com) in &grasps {
                if wrench_set(cs, com, &cfg, &mut w).unwrap_or(false) {
                    k += usize::from(min_norm(&w).map_or(0.0, |m| m.norm) < 1e-9);
                }
            }
        }
        let per_mn = start.elapsed().as_secs_f64() * 1e6 / (reps * grasps.len()) as f64;
        // Exactly antipodal box grasp (degenerate wrench set).
        let box_pair = [
            Contact::new(Point3::new(0.02, 0.0, 0.0), Vec3::x(), -Vec3::x()),
            Contact::new(Point3::new(-0.02, 0.0, 0.0), -Vec3::x(), Vec3::x()),
        ];
        let n = 2000 / reps.max(1);
        let start = Instant::now();
        let mut e_box = 0.0;
        for _ in 0..n {
            e_box =
                ferrari_canny_l1_with(&mut ws, &box_pair, &Point3::origin(), &cfg).unwrap_or(0.0);
        }
        let per_box = start.elapsed().as_secs_f64() * 1e6 / n as f64;
        println!(
            "N_c {faces} ({} wrenches): {per:.2} us/eval (wrench set + min-norm {per_mn:.2} us), \
             {positive}/{} positive, mean eps {:.3e} [{k}]; exact box grasp {per_box:.2} us (eps {e_box:.6e})",
            2 * (faces + 2),
            reps * grasps.len(),
            sum / (reps * grasps.len()) as f64
        );
    }
}
