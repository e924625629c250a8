//! The `dnaas` profile's grasps against the real DNaaS service's stored grasps
//! (`../shared/meshes/dnaas_reference/<name>/grasps`: 100 candidates each, `metric_score`
//! -1 for a grasp in collision), reference §13.5. On all 11 objects, 10 seeds pooled,
//! collision-free grasps only, four checks:
//! 1. the robust-epsilon distributions agree: two-sample Kolmogorov-Smirnov p >= 0.01;
//! 2. the median quality is within [0.67, 1.5] x DNaaS's;
//! 3. the collision-free fraction of the candidates is within 0.17 of DNaaS's;
//! 4. at most 10 % of the grasps have quality exactly 0 (DNaaS: at most 8 % on every one);
//!
//! and a fifth on all the candidates, the evidence for the sampler's pairing (`sample::snap`):
//! 5. the share of gap pairs (the two ends' outward normals point at each other, as across
//!    a slot) is within 0.15 of DNaaS's.
//!
//! A second test holds the sampler out: our robust evaluation of DNaaS's own free grasps,
//! grasp by grasp, against the scores DNaaS stored for them
//! ([`dnaas_profile_scores_the_services_own_grasps_alike`]).
//!
//! Ten seeds, not three: DNaaS's side is one run, ours an estimate, and three seeds moved
//! the bar clamp's median ratio from 0.60 to 0.75 between seed sets.
//!
//! The table is printed (`cargo test -p planner --test fidelity -- --nocapture`). One check
//! does not hold yet ([`KNOWN_GAPS`]); every other one must.

#[path = "support/shared.rs"]
mod shared;

use planner::collision::first_free_angle;
use planner::gripper::GripperModel;
use planner::math::{Point3, Vec3};
use planner::mesh::{LoadOptions, load};
use planner::object::ObjectModel;
use planner::params::{PlanParams, Profile};
use planner::pipeline::local::{Chunking, plan, sample_pool};
use planner::pipeline::{PreparedMesh, prepare};
use planner::robust::{RobustContext, RobustInput, robust_chunk};

/// The 11 objects and the gripper opening DNaaS planned each with.
const OBJECTS: [(&str, f64); 11] = [
    ("bar_clamp", 0.06),
    ("endstop_holder", 0.05),
    ("gearbox", 0.05),
    ("mount1", 0.05),
    ("nozzle", 0.05),
    ("part1", 0.05),
    ("pawn", 0.05),
    ("pipe_connector", 0.05),
    ("spray", 0.05),
    ("turbine_housing", 0.05),
    ("vase", 0.05),
];
const SEEDS: [u64; 10] = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10];

/// The checks (0 KS, 1 median, 2 free fraction, 3 zeros, 4 gap pairs) that do not hold yet,
/// with what was measured: the test requires exactly these to fail, so a gap that closes
/// must leave this list, and any other check that stops holding fails the test.
/// - turbine_housing zeros: 11 % (needs <= 10 %; 11 % over 30 seeds too). Of the 23 in seeds 1-10,
///   16 are pairs whose jaws close on a face steeper than the sampled ends (0 before any
///   perturbation), 4 pinch walls 2.3-3.6 mm thick that the perturbed jaws miss, 3 lose their
///   contacts under perturbation elsewhere. DNaaS has 13 free grasps, none 0; at our rate, 13
///   grasps show no 0 one time in five (0.89^13 = 0.22), and our evaluation of those 13 expects 1.0
///   zero among them, so its data cannot tell the two rates apart.
const KNOWN_GAPS: [(&str, usize); 1] = [("turbine_housing", 3)];

/// The objects on which [`dnaas_profile_scores_the_services_own_grasps_alike`] finds our
/// evaluation of DNaaS's own grasps lower than DNaaS's scores (sum ratio below 0.8):
/// turbine_housing, 0.68 over 20 seeds, lower on 10 of its 13 free grasps. On 7 of them
/// 40-69 % of our perturbed samples leave a jaw without a contact before the centre (two
/// close across a 3.6 mm wall); DNaaS's scores on the same grasps imply fewer such losses.
/// Every other object is within [0.8, 1.25].
const SCORE_GAPS: [&str; 1] = ["turbine_housing"];

/// How the outward normals at the two ends of the grasp line through `center` along `axis`
/// meet: the surface crossings at `-t` and `+t` (the pair's two ends, symmetric about the
/// centre) classified as a pinch (the normals point apart), a gap (at each other) or the
/// same way; `None` when no two crossings are symmetric within 20 µm.
fn pair_kind(object: &ObjectModel, center: &Point3, axis: &Vec3) -> Option<PairKind> {
    let mut hits = Vec::new();
    object.hits(&(center - axis * 0.1), axis, 0.0, 0.2, |h| {
        hits.push((h.distance - 0.1, h.normal.dot(axis)));
    });
    let mut best: Option<(f64, PairKind)> = None;
    for &(t1, s1) in hits.iter().filter(|h| h.0 < 0.0) {
        for &(t2, s2) in hits.iter().filter(|h| h.0 > 0.0) {
            let err = (t1 + t2).abs();
            if err < 2e-5 && best.is_none_or(|b| err < b.0) {
                let kind = match (s1 < 0.0, s2 > 0.0) {
                    (true, true) => PairKind::Pinch,
                    (false, false) => PairKind::Gap,
                    _ => PairKind::Same,
                };
                best = Some((err, kind));
            }
        }
    }
    best.map(|b| b.1)
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum PairKind {
    Pinch,
    Gap,
    Same,
}

/// A grasp line: centre and unit axis.
type Line = (Point3, Vec3);

/// The share of gap pairs among `lines` on `object`.
fn gap_share(object: &ObjectModel, lines: &[Line]) -> f64 {
    let gaps = lines.iter().filter(|(c, a)| pair_kind(object, c, a) == Some(PairKind::Gap));
    gaps.count() as f64 / lines.len().max(1) as f64
}

/// DNaaS's stored candidates of `name`, in file order: each one's line (centre, unit axis)
/// and its `metric_score` (-1 for a grasp in collision).
fn stored_candidates(name: &str) -> Option<Vec<(Line, f64)>> {
    let dir = shared::shared_meshes("fidelity")?;
    let path = dir.join(format!("dnaas_reference/{name}/grasps"));
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let list: Vec<serde_json::Value> = serde_json::from_str(&text).unwrap();
    let xyz = |v: &serde_json::Value| [0, 1, 2].map(|i| v[i].as_f64().unwrap());
    let candidates = list
        .iter()
        .map(|g| {
            let ([cx, cy, cz], [ax, ay, az]) = (xyz(&g["center"]), xyz(&g["axis"]));
            let line = (Point3::new(cx, cy, cz), Vec3::new(ax, ay, az).normalize());
            (line, g["metric_score"].as_f64().unwrap())
        })
        .collect();
    Some(candidates)
}

/// DNaaS's stored candidates: the collision-free qualities, the candidate count and every
/// candidate's line (centre, unit axis).
fn reference(name: &str) -> Option<(Vec<f64>, usize, Vec<Line>)> {
    let candidates = stored_candidates(name)?;
    let free = candidates.iter().map(|c| c.1).filter(|&s| s >= 0.0).collect();
    let lines = candidates.iter().map(|c| c.0).collect();
    Some((free, candidates.len(), lines))
}

/// A shared mesh file, loaded and prepared.
fn shared_prepared(file: &str) -> Option<PreparedMesh> {
    let bytes = shared::read_shared_mesh(file)?;
    Some(PreparedMesh::new(load(&bytes, &LoadOptions::default()).unwrap()).unwrap())
}

/// The `dnaas` profile with DNaaS's opening `width` for one of the shared objects. The shared
/// files are DNaaS's processed meshes: their COM is the origin by construction (see
/// dnaas_profile_centres_the_mesh_as_dnaas_did for the vase).
fn dnaas_params(width: f64, seed: u64) -> PlanParams {
    let mut params =
        PlanParams { profile: Profile::Dnaas, seed, com: Some([0.0; 3]), ..PlanParams::default() };
    params.gripper.width = width;
    params
}

/// Ours over the seeds: the grasps' qualities, the candidates sampled, the free ones, and
/// the share of gap pairs among the candidates and among `their_lines` (DNaaS's, classified
/// on the same mesh).
fn ours(
    name: &str,
    width: f64,
    their_lines: &[Line],
) -> Option<(Vec<f64>, usize, usize, [f64; 2])> {
    let prepared = shared_prepared(&format!("dnaas_{name}.obj"))?;
    let (mut qualities, mut lines, mut free) = (Vec::new(), Vec::new(), 0);
    for seed in SEEDS {
        let params = dnaas_params(width, seed);
        let set = plan(&prepared, &params, Chunking::default(), |_| {}).unwrap();
        let pool = sample_pool(&prepared, &params);
        lines.extend(pool.iter().map(|g| (g.center, g.axis)));
        free += set.grasps.len();
        qualities.extend(set.grasps.iter().map(|g| g.quality.mean));
    }
    let gaps = [gap_share(&prepared.object, &lines), gap_share(&prepared.object, their_lines)];
    Some((qualities, lines.len(), free, gaps))
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) }
}

/// Two-sample Kolmogorov-Smirnov: the statistic D and its asymptotic p-value, the
/// Kolmogorov distribution's tail at `sqrt(n m / (n + m)) D` (scipy's `method='asymp'`).
fn ks(a: &[f64], b: &[f64]) -> (f64, f64) {
    let (mut a, mut b) = (a.to_vec(), b.to_vec());
    a.sort_by(f64::total_cmp);
    b.sort_by(f64::total_cmp);
    let (n, m) = (a.len() as f64, b.len() as f64);
    let (mut i, mut j, mut d) = (0, 0, 0.0f64);
    while i < a.len() && j < b.len() {
        let x = a[i].min(b[j]);
        while i < a.len() && a[i] <= x {
            i += 1;
        }
        while j < b.len() && b[j] <= x {
            j += 1;
        }
        d = d.max((i as f64 / n - j as f64 / m).abs());
    }
    let ne = n * m / (n + m);
    let lambda = ne.sqrt() * d;
    let mut p = 0.0;
    for k in 1..=100 {
        let k = k as f64;
        let term = 2.0 * (-1f64).powf(k - 1.0) * (-2.0 * k * k * lambda * lambda).exp();
        p += term;
        if term.abs() < 1e-12 {
            break;
        }
    }
    (d, if lambda < 0.3 { 1.0 } else { p.clamp(0.0, 1.0) })
}

#[test]
fn ks_matches_known_values() {
    // Identical samples: D = 0, p = 1; disjoint ones: D = 1, p ~ 0.
    let a: Vec<f64> = (0..50).map(|i| i as f64).collect();
    assert_eq!(ks(&a, &a), (0.0, 1.0));
    let b: Vec<f64> = (100..150).map(|i| i as f64).collect();
    let (d, p) = ks(&a, &b);
    assert_eq!(d, 1.0);
    assert!(p < 1e-10, "{p}");
    // scipy.stats.ks_2samp([0..9], [5..14]), method='asymp': D = 0.5, p = 0.1641.
    let x: Vec<f64> = (0..10).map(f64::from).collect();
    let y: Vec<f64> = (5..15).map(f64::from).collect();
    let (d, p) = ks(&x, &y);
    assert_eq!(d, 0.5);
    assert!((p - 0.1641).abs() < 1e-3, "{p}");
}

#[test]
fn dnaas_profile_grasps_match_the_real_service() {
    if shared::shared_meshes("dnaas profile fidelity").is_none() {
        return;
    }
    println!(
        "| object | KS p | median ours / DNaaS | free ours / DNaaS | quality 0 | gap pairs ours / DNaaS | checks |"
    );
    println!("|---|---|---|---|---|---|---|");
    let mut failed = Vec::new();
    for (name, width) in OBJECTS {
        let Some((theirs, total, their_lines)) = reference(name) else { return };
        let Some((q, candidates, free, [gaps, their_gaps])) = ours(name, width, &their_lines)
        else {
            return;
        };
        let (_, p) = ks(&q, &theirs);
        let ratio = median(&q) / median(&theirs);
        let (f_ours, f_theirs) =
            (free as f64 / candidates as f64, theirs.len() as f64 / total as f64);
        let zeros = q.iter().filter(|&&v| v == 0.0).count() as f64 / q.len().max(1) as f64;
        let checks = [
            p >= 0.01,
            (0.67..=1.5).contains(&ratio),
            (f_ours - f_theirs).abs() <= 0.17,
            zeros <= 0.10,
            (gaps - their_gaps).abs() <= 0.15,
        ];
        let marks: String = checks.iter().map(|&c| if c { 'y' } else { 'n' }).collect();
        println!(
            "| {name} | {p:.3} | {:.5} / {:.5} = {ratio:.2} | {f_ours:.2} / {f_theirs:.2} | {:.0} % | {gaps:.2} / {their_gaps:.2} | {marks} |",
            median(&q),
            median(&theirs),
            zeros * 100.0
        );
        for (i, &held) in checks.iter().enumerate() {
            let known_gap = KNOWN_GAPS.contains(&(name, i));
            if held == known_gap {
                let what = if held { "now holds: remove it from KNOWN_GAPS" } else { "fails" };
                failed.push(format!("{name} check {i} {what} ({marks})"));
            }
        }
    }
    assert!(
        failed.is_empty(),
        "checks (0 KS, 1 median, 2 free, 3 zeros, 4 gaps): {}",
        failed.join(", ")
    );
}

/// The `dnaas` profile's robust evaluation (perturbations, contacts, metric) applied to
/// DNaaS's own collision-free grasps, grasp by grasp: their centre and axis, our first free
/// approach angle, the mean over 20 seeds of our 10-sample estimate, against the one
/// 10-sample estimate DNaaS stored. The checks above compare grasp sets; this one holds the
/// sampler out and tests the evaluation alone. Pooled over the 11 objects (527 grasps: our
/// checker finds 6 of DNaaS's 533 in collision) the two correlate at r = 0.94; per object, the sum of ours over the sum of theirs is within
/// [0.8, 1.25] (0.91 to 1.05 measured) except on [`SCORE_GAPS`]; and the zeros we expect
/// among DNaaS's grasps are as rare as DNaaS's own (14.7 expected, 11 stored, of 527).
#[test]
fn dnaas_profile_scores_the_services_own_grasps_alike() {
    if shared::shared_meshes("dnaas profile evaluation of the service's grasps").is_none() {
        return;
    }
    const EVAL_SEEDS: u64 = 20;
    let (mut theirs_all, mut ours_all, mut zeros_theirs, mut zeros_ours) =
        (Vec::new(), Vec::new(), 0usize, 0.0f64);
    let mut failed = Vec::new();
    println!("| object | grasps | sum ours / DNaaS | zeros expected / DNaaS |");
    println!("|---|---|---|---|");
    for (name, width) in OBJECTS {
        let Some(prepared) = shared_prepared(&format!("dnaas_{name}.obj")) else { return };
        let Some(candidates) = stored_candidates(name) else { return };
        let scored: Vec<(Line, f64)> = candidates.into_iter().filter(|c| c.1 >= 0.0).collect();
        let params = dnaas_params(width, 1);
        let settings = params.settings();
        let gripper = GripperModel::new(&params.gripper);
        let (mut inputs, mut scores) = (Vec::new(), Vec::new());
        for (id, &((center, axis), score)) in scored.iter().enumerate() {
            // DNaaS's free grasps are free for our checker too (all but 6 of 533).
            let Some(theta) =
                first_free_angle(&prepared.object, &gripper, &center, &axis, &settings)
            else {
                continue;
            };
            inputs.push(RobustInput { id: id as u32, center, axis, approach_angle: theta });
            scores.push(score);
        }
        let mut mean = vec![0.0; inputs.len()];
        let mut zero_share = 0.0;
        for seed in 1..=EVAL_SEEDS {
            let p = PlanParams { seed, ..params.clone() };
            let ctx = RobustContext {
                object: &prepared.object,
                gripper: &gripper,
                com: Point3::origin(),
                params: &p,
                settings: &settings,
            };
            for (m, q) in mean.iter_mut().zip(robust_chunk(&ctx, &inputs)) {
                *m += q.mean / EVAL_SEEDS as f64;
                if q.mean == 0.0 {
                    zero_share += 1.0 / EVAL_SEEDS as f64;
                }
            }
        }
        let ratio = mean.iter().sum::<f64>() / scores.iter().sum::<f64>();
        let their_zeros = scores.iter().filter(|&&s| s == 0.0).count();
        println!("| {name} | {} | {ratio:.2} | {zero_share:.1} / {their_zeros} |", inputs.len());
        let held = (0.8..=1.25).contains(&ratio);
        if held == SCORE_GAPS.contains(&name) {
            let what = if held { "now holds: remove it from SCORE_GAPS" } else { "fails" };
            failed.push(format!("{name}: sum ratio {ratio:.2} {what}"));
        }
        assert!(
            inputs.len() + 2 >= scored.len(),
            "{name}: {} of {} free",
            inputs.len(),
            scored.len()
        );
        theirs_all.extend(scores);
        ours_all.extend(mean);
        zeros_theirs += their_zeros;
        zeros_ours += zero_share;
    }
    let r = pearson(&ours_all, &theirs_all);
    println!(
        "pooled: {} grasps, r = {r:.3}, zeros expected {zeros_ours:.1} / DNaaS {zeros_theirs}",
        ours_all.len()
    );
    assert!(r >= 0.9, "correlation {r:.3} with DNaaS's scores of its own grasps");
    let n = ours_all.len() as f64;
    assert!(
        zeros_ours <= 0.04 * n && (zeros_theirs as f64) <= 0.04 * n,
        "zeros among DNaaS's grasps: expected {zeros_ours:.1}, stored {zeros_theirs}, of {n}"
    );
    assert!(failed.is_empty(), "{}", failed.join(", "));
}

/// Pearson's correlation of two equally long samples.
fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

/// The `p` quantile of `v` (nearest rank, as `dnaas-fig5` reports it).
fn quantile(v: &[f64], p: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let i = ((s.len() as f64 * p).ceil() as usize).clamp(1, s.len().max(1)) - 1;
    s.get(i).copied().unwrap_or(f64::NAN)
}

/// The DNaaS paper's Fig. 5 (drawn by `dnaas-fig5`): on the spray bottle a wider opening
/// shifts the robust-quality distribution right; the median and the 90th percentile grow
/// from 2 to 4 to 6 cm (seeds 1 to 5 pooled, as the figure pools them).
#[test]
fn fig5_quality_grows_with_the_opening() {
    let Some(prepared) = shared_prepared("dnaas_spray.obj") else { return };
    let mut stats = Vec::new();
    for width in [0.02, 0.04, 0.06] {
        let mut q = Vec::new();
        for seed in 1..=5 {
            let mut params = PlanParams { profile: Profile::Dnaas, seed, ..PlanParams::default() };
            params.gripper.width = width;
            let set = plan(&prepared, &params, Chunking::default(), |_| {}).unwrap();
            q.extend(set.grasps.iter().map(|g| g.quality.mean));
        }
        let (m, p90) = (quantile(&q, 0.5), quantile(&q, 0.9));
        println!("opening {width} m: {} grasps, median {m:.5}, p90 {p90:.5}", q.len());
        assert!(q.len() >= 20, "{width} m: only {} grasps", q.len());
        stats.push((width, m, p90));
    }
    for w in stats.windows(2) {
        assert!(w[1].1 > w[0].1, "median does not grow from {} to {} m: {stats:?}", w[0].0, w[1].0);
        assert!(w[1].2 > w[0].2, "p90 does not grow from {} to {} m: {stats:?}", w[0].0, w[1].0);
    }
}

/// Reference §2.1 step 5: DNaaS moved every mesh so that its centre of mass is the origin.
/// The shared files are its output, so the `dnaas` profile's COM of each must be the origin:
/// within 1 µm on the ten consistently wound ones. The vase is wound inconsistently: the
/// cone sum DNaaS used is then not translation-equivariant, so recomputing it from the
/// already moved file does not give back the origin (the repaired mesh's COM is 11 mm off);
/// its stored poses match the origin, which is why the fidelity checks pass the origin.
/// And a part as shipped is centred: the YCB sugar box gets its six resting poses, the same
/// box 10 cm away the same ones, its COM 10 cm away.
#[test]
fn dnaas_profile_centres_the_mesh_as_dnaas_did() {
    if shared::shared_meshes("dnaas profile centre of mass").is_none() {
        return;
    }
    let params = PlanParams { profile: Profile::Dnaas, ..PlanParams::default() };
    let prep = |bytes: &[u8]| {
        let prepared = PreparedMesh::new(load(bytes, &LoadOptions::default()).unwrap()).unwrap();
        prepare(&prepared, &params).unwrap()
    };
    for (name, _) in OBJECTS {
        let bytes = shared::read_shared_mesh(&format!("dnaas_{name}.obj")).unwrap();
        let com = prep(&bytes).com;
        let off = com.iter().map(|c| c * c).sum::<f64>().sqrt();
        if name == "vase" {
            assert!(off > 0.005, "vase: COM {com:?} (the inconsistent winding moved it)");
        } else {
            assert!(off < 1e-6, "{name}: COM {com:?} is not the origin");
        }
    }
    let Some(bytes) = shared::read_shared_mesh("ycb_004_sugar_box_textured.obj") else { return };
    let shipped = prep(&bytes);
    assert_eq!(shipped.poses.len(), 6, "{:?}", shipped.poses);
    assert!(shipped.poses[0].probability < 0.5, "{:?}", shipped.poses[0]);
    let text = String::from_utf8(bytes).unwrap();
    let moved: String = text
        .lines()
        .map(|l| match l.strip_prefix("v ") {
            Some(rest) => {
                let v: Vec<f64> = rest.split_whitespace().map(|t| t.parse().unwrap()).collect();
                format!("v {} {} {}\n", v[0] + 0.1, v[1], v[2])
            }
            None => format!("{l}\n"),
        })
        .collect();
    let moved = prep(moved.as_bytes());
    assert!((moved.com[0] - shipped.com[0] - 0.1).abs() < 1e-9);
    assert_eq!(moved.poses.len(), shipped.poses.len());
    for (a, b) in moved.poses.iter().zip(&shipped.poses) {
        assert!((a.probability - b.probability).abs() < 1e-9, "{a:?} vs {b:?}");
        for (ra, rb) in a.rotation.iter().zip(&b.rotation) {
            for (x, y) in ra.iter().zip(rb) {
                assert!((x - y).abs() < 1e-9, "{a:?} vs {b:?}");
            }
        }
    }
}
