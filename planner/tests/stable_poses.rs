//! Stable poses: the analytic oracles of reference §13.3 in both modes, pose-frame
//! invariants, and the reproduction of the real DNaaS service's stored poses (§13.4).

#[path = "support/shared.rs"]
mod shared;

use std::collections::BTreeMap;
use std::path::Path;

use planner::hull3::convex_hull;
use planner::math::{Mat3, Point3, Vec3};
use planner::params::PoseMode;
use planner::shapes;
use planner::stable_pose::{PoseSet, StablePose, merged, stable_pose_set, stable_poses};
use proptest::prelude::*;

const BOTH: [PoseMode; 2] = [PoseMode::PerTriangle, PoseMode::MergedFacets];

/// Minimal OBJ reader for the test meshes: `v` and `f` lines, identical positions welded.
fn read_obj(path: &Path) -> Option<(Vec<Point3>, Vec<[u32; 3]>)> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut raw = Vec::new();
    let mut faces = Vec::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f64> = it.take(3).map(|s| s.parse().unwrap()).collect();
                raw.push(Point3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let idx: Vec<u32> =
                    it.map(|s| s.split('/').next().unwrap().parse::<u32>().unwrap() - 1).collect();
                for k in 1..idx.len() - 1 {
                    faces.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    let mut ids: BTreeMap<[u64; 3], u32> = BTreeMap::new();
    let mut points = Vec::new();
    let remap: Vec<u32> = raw
        .iter()
        .map(|p| {
            *ids.entry([p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]).or_insert_with(|| {
                points.push(*p);
                points.len() as u32 - 1
            })
        })
        .collect();
    let faces = faces.iter().map(|f| f.map(|i| remap[i as usize])).collect();
    Some((points, faces))
}

/// `shared/meshes/<rel>` (callers first pass the gate, [`shared::shared_meshes`]).
fn shared(rel: &str) -> std::path::PathBuf {
    shared::shared_dir().join("meshes").join(rel)
}

/// Every pose invariant: unit up = row 2, orthonormal rotation with det +1, translation puts
/// the lowest point at z = 0, sorted, probabilities sum to at most 1.
fn check_set(points: &[Point3], set: &PoseSet) {
    let mut total = 0.0;
    for (i, p) in set.poses.iter().enumerate() {
        check_pose(points, p);
        total += p.probability;
        if i > 0 {
            assert!(set.poses[i - 1].probability >= p.probability, "not sorted");
        }
    }
    assert!(total <= 1.0 + 1e-12, "probabilities sum to {total}");
    assert!(total + set.dropped_probability <= 1.0 + 1e-12);
}

fn check_pose(points: &[Point3], p: &StablePose) {
    let r = p.rotation;
    assert!((p.up.norm() - 1.0).abs() < 1e-12, "up not unit");
    assert!((r.row(2).transpose() - p.up).norm() < 1e-15, "row 2 is not up");
    assert!((r * r.transpose() - Mat3::identity()).norm() < 1e-12, "not orthonormal");
    assert!((r.determinant() - 1.0).abs() < 1e-12, "det {}", r.determinant());
    assert_eq!((p.translation.x, p.translation.y), (0.0, 0.0));
    let lowest = points.iter().map(|v| (r * v.coords).z).fold(f64::INFINITY, f64::min);
    assert!((lowest + p.translation.z).abs() < 1e-12, "lowest point not at z = 0");
    assert!(p.probability > 0.0 && !p.facet.is_empty());
}

fn poses_of(points: &[Point3], com: Point3, mode: PoseMode, min_prob: f64) -> PoseSet {
    let hull = convex_hull(points).unwrap();
    let set = stable_pose_set(points, &hull, &com, mode, min_prob);
    check_set(points, &set);
    // Before thresholding the probabilities sum to 1 (no toppling cycles in these shapes).
    let all = stable_pose_set(points, &hull, &com, mode, 0.0);
    let total: f64 = all.poses.iter().map(|p| p.probability).sum();
    assert!((total - 1.0).abs() < 1e-12, "{mode:?}: unthresholded total {total}");
    set
}

fn probs(set: &PoseSet) -> Vec<f64> {
    set.poses.iter().map(|p| p.probability).collect()
}

fn assert_probs(got: &[f64], want: &[(usize, f64)], tol: f64) {
    let mut expanded: Vec<f64> =
        want.iter().flat_map(|&(n, p)| std::iter::repeat_n(p, n)).collect();
    expanded.sort_by(|a, b| b.total_cmp(a));
    assert_eq!(got.len(), expanded.len(), "pose count: got {got:?}");
    for (g, w) in got.iter().zip(&expanded) {
        assert!((g - w).abs() < tol, "got {got:?}, want {expanded:?}");
    }
}

/// Exact per-face probability of a box's z faces (reference §13.3).
fn box_face(a: f64, b: f64, c: f64) -> f64 {
    let (x, y, z) = (a / 2.0, b / 2.0, c / 2.0);
    4.0 * (x * y / (z * (x * x + y * y + z * z).sqrt())).atan() / (4.0 * std::f64::consts::PI)
}

#[test]
fn cube_twelve_triangles_or_six_faces() {
    let m = shapes::cuboid(1.0, 1.0, 1.0);
    let o = Point3::origin();
    let per = poses_of(&m.vertices, o, PoseMode::PerTriangle, 0.01);
    assert_probs(&probs(&per), &[(12, 1.0 / 12.0)], 1e-12);
    let merged = poses_of(&m.vertices, o, PoseMode::MergedFacets, 0.01);
    assert_probs(&probs(&merged), &[(6, 1.0 / 6.0)], 1e-12);
    // Six distinct axis-aligned up vectors, each resting on a 2-triangle face.
    for p in &merged.poses {
        assert_eq!(p.facet.len(), 2);
        assert!((p.up.amax() - 1.0).abs() < 1e-12);
        assert!((p.translation.z - 0.5).abs() < 1e-12);
    }
    assert!(!merged.kept_below_threshold);
}

#[test]
fn boxes_match_the_closed_form() {
    let cases: [((f64, f64, f64), [f64; 3]); 3] = [
        ((1.0, 2.0, 3.0), [0.322511, 0.121364, 0.056126]),
        ((0.02, 0.04, 0.1), [0.340497, 0.136298, 0.023205]),
        ((1.0, 1.0, 2.0), [0.217953, 0.217953, 0.064094]),
    ];
    for ((a, b, c), table) in cases {
        let exact = [box_face(b, c, a), box_face(c, a, b), box_face(a, b, c)];
        for k in 0..3 {
            assert!((exact[k] - table[k]).abs() < 5e-7, "{exact:?} vs {table:?}");
        }
        // Subdivided twice: many coplanar points, the same hull.
        let m = shapes::subdivide(&shapes::subdivide(&shapes::cuboid(a, b, c)));
        let o = Point3::origin();
        let merged = poses_of(&m.vertices, o, PoseMode::MergedFacets, 0.01);
        let want: Vec<(usize, f64)> = exact.iter().map(|&p| (2, p)).collect();
        assert_probs(&probs(&merged), &want, 1e-12);
        let per = poses_of(&m.vertices, o, PoseMode::PerTriangle, 0.01);
        let want: Vec<(usize, f64)> = exact.iter().map(|&p| (4, p / 2.0)).collect();
        assert_probs(&probs(&per), &want, 1e-12);
    }
}

#[test]
fn long_box_loses_its_ends_to_the_threshold_in_both_modes() {
    let m = shapes::cuboid(1.0, 1.0, 10.0);
    let o = Point3::origin();
    let (side, end) = (box_face(1.0, 10.0, 1.0), box_face(1.0, 1.0, 10.0));
    assert!((side - 0.248424).abs() < 5e-7 && (end - 0.003152).abs() < 5e-7);
    let per = poses_of(&m.vertices, o, PoseMode::PerTriangle, 0.01);
    assert_probs(&probs(&per), &[(8, side / 2.0)], 1e-12);
    assert!((per.dropped_probability - 2.0 * end).abs() < 1e-12);
    assert_eq!(per.candidates, 12);
    let merged = poses_of(&m.vertices, o, PoseMode::MergedFacets, 0.01);
    assert_probs(&probs(&merged), &[(4, side)], 1e-12);
    assert!((merged.dropped_probability - 2.0 * end).abs() < 1e-12);
    // Without the threshold both ends are there, as one facet each when merged.
    let all = poses_of(&m.vertices, o, PoseMode::MergedFacets, 0.0);
    assert_probs(&probs(&all), &[(4, side), (2, end)], 1e-12);
}

#[test]
fn tetrahedra() {
    let t = shapes::regular_tetrahedron(0.05);
    for mode in BOTH {
        let set = poses_of(&t.vertices, Point3::origin(), mode, 0.01);
        assert_probs(&probs(&set), &[(4, 0.25)], 1e-12);
    }
    if shared::shared_meshes("tetrahedra").is_none() {
        return;
    }
    let (pts, _) = read_obj(&shared("meshpy_tetrahedron.obj")).expect("meshpy_tetrahedron.obj");
    let com = Point3::new(0.0, 0.25, 0.25);
    for mode in BOTH {
        let set = poses_of(&pts, com, mode, 0.0);
        assert_probs(&probs(&set), &[(2, 0.271364), (2, 0.228636)], 1e-6);
    }
}

#[test]
fn icospheres() {
    let o = Point3::origin();
    for mode in BOTH {
        let s20 = poses_of(&shapes::icosphere(0.05, 0).vertices, o, mode, 0.01);
        assert_probs(&probs(&s20), &[(20, 0.05)], 1e-12);
        let s80 = poses_of(&shapes::icosphere(0.05, 1).vertices, o, mode, 0.01);
        assert_eq!(s80.poses.len(), 80, "{mode:?}");
        for p in probs(&s80) {
            assert!((0.011895..=0.014315).contains(&p), "{p}");
        }
    }
    let sphere = shapes::icosphere(0.05, 2).vertices;
    let all = poses_of(&sphere, o, PoseMode::PerTriangle, 0.0);
    let (lo, hi) = all
        .poses
        .iter()
        .fold((1.0f64, 0.0f64), |(lo, hi), p| (lo.min(p.probability), hi.max(p.probability)));
    assert!((lo - 0.00292).abs() < 1e-5 && (hi - 0.00372).abs() < 1e-5, "{lo} {hi}");
    // DNaaS: the "sphere" failure mode, nothing survives 0.01.
    let per = poses_of(&sphere, o, PoseMode::PerTriangle, 0.01);
    assert!(per.poses.is_empty());
    assert_eq!(per.candidates, 320);
    assert!((per.dropped_probability - 1.0).abs() < 1e-12);
    // Ours: the most probable few are kept and flagged.
    let merged = poses_of(&sphere, o, PoseMode::MergedFacets, 0.01);
    assert!(merged.kept_below_threshold);
    assert_eq!(merged.poses.len(), merged::FALLBACK_POSES);
    let kept: f64 = probs(&merged).iter().sum();
    assert!((kept + merged.dropped_probability - 1.0).abs() < 1e-12);
}

#[test]
fn cylinder_caps_and_sides() {
    let m = shapes::cylinder(0.02, 0.1, 32);
    let o = Point3::origin();
    let cap = |set: &PoseSet, sign: f64| -> f64 {
        set.poses.iter().filter(|p| (p.up.z - sign).abs() < 1e-9).map(|p| p.probability).sum()
    };
    for mode in BOTH {
        let all = poses_of(&m.vertices, o, mode, 0.0);
        for sign in [1.0, -1.0] {
            assert!((cap(&all, sign) - 0.03556).abs() < 1e-5, "{mode:?}: {}", cap(&all, sign));
        }
        let sides: f64 =
            all.poses.iter().filter(|p| p.up.z.abs() < 1e-9).map(|p| p.probability).sum();
        assert!((sides + cap(&all, 1.0) + cap(&all, -1.0) - 1.0).abs() < 1e-12);
    }
    // Merged: each cap is one 32-gon facet, each side one rectangle (11.25° apart: no
    // clustering at 9.5°).
    let merged = poses_of(&m.vertices, o, PoseMode::MergedFacets, 0.01);
    assert_eq!(merged.poses.len(), 34);
    assert_eq!(merged.poses[0].facet.len(), 30);
    // A finely faceted cylinder: sides of 0.36 % each are clustered instead of dropped.
    let fine = shapes::cylinder(0.02, 0.1, 256);
    let per = poses_of(&fine.vertices, o, PoseMode::PerTriangle, 0.01);
    // DNaaS keeps only the caps (the fan's diameter through the cap centre may split each
    // cap into two sinks).
    assert!(!per.poses.is_empty() && per.poses.iter().all(|p| (p.up.z.abs() - 1.0).abs() < 1e-12));
    let merged = poses_of(&fine.vertices, o, PoseMode::MergedFacets, 0.01);
    let sides: Vec<&StablePose> = merged.poses.iter().filter(|p| p.up.z.abs() < 1e-9).collect();
    let side_total: f64 = sides.iter().map(|p| p.probability).sum();
    assert!(sides.len() >= 256 / 14 && sides.len() <= 256 / 6, "{} side poses", sides.len());
    assert!(side_total > 0.9 && merged.dropped_probability < 0.01);
    // Cluster seeds are at least the cluster angle apart.
    for (i, a) in sides.iter().enumerate() {
        for b in &sides[i + 1..] {
            assert!(a.up.dot(&b.up) < merged::CLUSTER_ANGLE_DEG.to_radians().cos());
        }
    }
}

#[test]
fn fine_icosphere_timing_and_fallback() {
    let m = shapes::icosphere(0.05, 5);
    assert_eq!(m.faces.len(), 20_480);
    let t = std::time::Instant::now();
    let hull = convex_hull(&m.vertices).unwrap();
    let t_hull = t.elapsed();
    let set = stable_pose_set(&m.vertices, &hull, &Point3::origin(), PoseMode::MergedFacets, 0.01);
    let t_total = t.elapsed();
    eprintln!(
        "icosphere 20480 faces: hull {:.2} ms, hull + merged poses {:.2} ms",
        t_hull.as_secs_f64() * 1e3,
        t_total.as_secs_f64() * 1e3
    );
    let t = std::time::Instant::now();
    let per = stable_pose_set(&m.vertices, &hull, &Point3::origin(), PoseMode::PerTriangle, 0.01);
    eprintln!(
        "icosphere 20480 faces: per-triangle poses {:.2} ms",
        t.elapsed().as_secs_f64() * 1e3
    );
    assert!(per.poses.is_empty());
    assert_eq!(per.candidates, 20_480);
    assert!(set.kept_below_threshold && set.poses.len() == merged::FALLBACK_POSES);
    check_set(&m.vertices, &set);
}

#[test]
fn poses_serialise_as_rows() {
    let m = shapes::cuboid(1.0, 2.0, 3.0);
    let hull = convex_hull(&m.vertices).unwrap();
    let poses = stable_poses(&m.vertices, &hull, &Point3::origin(), PoseMode::MergedFacets, 0.0);
    let json = serde_json::to_value(&poses[0]).unwrap();
    let rows: [[f64; 3]; 3] = serde_json::from_value(json["rotation"].clone()).unwrap();
    assert_eq!(rows[2], [poses[0].up.x, poses[0].up.y, poses[0].up.z]);
    let back: StablePose = serde_json::from_value(json).unwrap();
    assert_eq!(back, poses[0]);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// Random convex clouds with a random interior COM: invariants in both modes, and the
    /// two modes agree on total probability and on the set of resting planes.
    #[test]
    fn random_clouds_satisfy_the_invariants(
        pts in prop::collection::vec((-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64), 8..80),
        w in (0.1..1.0f64, 0.1..1.0f64, 0.1..1.0f64),
    ) {
        let points: Vec<Point3> = pts.iter().map(|&(x, y, z)| Point3::new(x, y, z)).collect();
        let Ok(hull) = convex_hull(&points) else { return Ok(()) };
        // COM: a convex combination of three hull vertices and their centroid.
        let v = |k: usize| points[hull.vertices[k % hull.vertices.len()] as usize].coords;
        let centroid = hull.vertices.iter().map(|&i| points[i as usize].coords).sum::<Vec3>()
            / hull.vertices.len() as f64;
        let s = w.0 + w.1 + w.2;
        let com = Point3::from(0.5 * centroid + 0.5 * (w.0 * v(0) + w.1 * v(1) + w.2 * v(2)) / s);
        for mode in BOTH {
            let set = stable_pose_set(&points, &hull, &com, mode, 0.0);
            check_set(&points, &set);
            prop_assert!(!set.poses.is_empty());
            let total: f64 = set.poses.iter().map(|p| p.probability).sum();
            // Merged never loses mass; meshpy's rule can in principle cycle.
            if mode == PoseMode::MergedFacets {
                prop_assert!((total - 1.0).abs() < 1e-9, "{}", total);
            }
        }
    }
}

/// A stored DNaaS pose: probability, z translation, up (third rotation row).
struct RefPose {
    p: f64,
    z: f64,
    up: Vec3,
    x: Vec3,
}

fn reference_poses(name: &str) -> Option<Vec<RefPose>> {
    let dir = shared(&format!("dnaas_reference/{name}/stable-poses"));
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).ok()? {
        let text = std::fs::read_to_string(entry.ok()?.path().join("transform")).ok()?;
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let q: Vec<f64> = v["quaternion"].as_array()?.iter().map(|c| c.as_f64().unwrap()).collect();
        let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
        let up =
            Vec3::new(2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y));
        let xrow =
            Vec3::new(1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y));
        let p = v["probablility"].as_f64()?;
        let tz = v["translation"][2].as_f64()?;
        out.push(RefPose { p, z: tz, up, x: xrow });
    }
    out.sort_by(|a, b| b.p.total_cmp(&a.p));
    Some(out)
}

/// Matches every reference pose to our pose with the nearest up vector; returns rows
/// `(ref p, our p, |Δp|, |Δz|, |Δup|, x axes agree up to sign)` and the total variation
/// distance between the two distributions (unmatched poses count fully).
/// One matched reference pose: `(ref p, our p, |dp|, |dz|, |dup|, x axes agree)`.
type Row = (f64, f64, f64, f64, f64, bool);

fn compare(name: &str) -> Option<(Vec<Row>, usize, f64)> {
    let refs = reference_poses(name)?;
    let (points, _) = read_obj(&shared(&format!("dnaas_{name}.obj")))?;
    let hull = convex_hull(&points).unwrap();
    let ours = stable_poses(&points, &hull, &Point3::origin(), PoseMode::PerTriangle, 0.01);
    for p in &ours {
        check_pose(&points, p);
    }
    let mut used = vec![false; ours.len()];
    let mut rows = Vec::new();
    let mut tv = 0.0;
    for r in &refs {
        let best = (0..ours.len())
            .filter(|&i| !used[i])
            .max_by(|&a, &b| ours[a].up.dot(&r.up).total_cmp(&ours[b].up.dot(&r.up)));
        match best {
            Some(i) if (ours[i].up - r.up).norm() < 2e-3 => {
                used[i] = true;
                let o = &ours[i];
                let x_agree = o.rotation.row(0).transpose().dot(&r.x) > 5f64.to_radians().cos();
                rows.push((
                    r.p,
                    o.probability,
                    (o.probability - r.p).abs(),
                    (o.translation.z - r.z).abs(),
                    (o.up - r.up).norm(),
                    x_agree,
                ));
                tv += (o.probability - r.p).abs();
            }
            _ => {
                rows.push((r.p, f64::NAN, f64::NAN, f64::NAN, f64::NAN, false));
                tv += r.p;
            }
        }
    }
    tv += (0..ours.len()).filter(|&i| !used[i]).map(|i| ours[i].probability).sum::<f64>();
    Some((rows, ours.len(), 0.5 * tv))
}

/// The real DNaaS service's stored stable poses (COM = file origin, per-triangle, 0.01).
///
/// Our per-triangle output on these files equals an independent Python port of meshpy run
/// on scipy 1.17's qhull (checked to the printed 6 digits for pawn, turbine_housing and
/// vase, the three that differ). The residual differences come from the inputs: the stored
/// OBJ files are rounded to 6 decimals (1e-6 m) while DNaaS computed on the unrounded mesh,
/// and meshpy's absolute 1e-6 m edge-tie rule and the diagonal choice of nearly coplanar
/// hull quadrilaterals react to sub-micron changes:
/// - pawn: 10 of 12 poses to ~1e-6; two small poses (0.0197, 0.0115) each differ by
///   ~1.3e-4, the prior of one triangle (~6.4e-5) twice over whose third edge is within
///   1.2e-8 m of the tie threshold. Perturbing the coordinates by uniform ±5e-7 m reproduces
///   the reference values exactly for some perturbations. Bound: 2e-4 per pose.
/// - turbine_housing: same 8 poses, |dp| up to 1.6e-3 (total variation 2e-3) in poses made
///   of many nearly coplanar slivers around two hull vertices. Bound: TV 5e-3.
/// - vase: 10 of 14 reference poses found (same resting planes and z); the other four
///   (two pairs with nearly equal up vectors, e.g. (-0.802, 0.245, -0.545) twice) rest on
///   nearly coplanar hull quadruples (4-5 vertices within 1e-6 m of one plane) whose
///   triangulation differs, so their mass goes to neighbouring facets here. Bound: TV 0.3
///   (measured 0.25), at least 10 matches, top pose within 2e-3.
#[test]
fn dnaas_reference_poses_are_reproduced() {
    // (object, max |dp|, max total variation, minimum matched reference poses or 0 = all)
    const CASES: [(&str, f64, f64, usize); 11] = [
        ("bar_clamp", 1e-4, 1e-4, 0),
        ("endstop_holder", 1e-4, 1e-4, 0),
        ("gearbox", 1e-4, 1e-4, 0),
        ("mount1", 1e-4, 1e-4, 0),
        ("nozzle", 1e-4, 1e-4, 0),
        ("part1", 1e-4, 1e-4, 0),
        ("pipe_connector", 1e-4, 1e-4, 0),
        ("spray", 1e-4, 1e-4, 0),
        ("pawn", 2e-4, 5e-4, 0),
        ("turbine_housing", 2e-3, 5e-3, 0),
        ("vase", f64::INFINITY, 0.3, 10),
    ];
    if shared::shared_meshes("dnaas reference poses").is_none() {
        return;
    }
    assert!(shared("dnaas_reference").is_dir(), "shared/meshes/dnaas_reference is missing");
    eprintln!("| object | poses ref / ours / matched | max dp | max dz | TV | ref p | our p |");
    eprintln!("|---|---|---|---|---|---|---|");
    let mut failures = Vec::new();
    for (name, max_dp, max_tv, min_matched) in CASES {
        let Some((rows, n_ours, tv)) = compare(name) else {
            failures.push(format!("{name}: files missing"));
            continue;
        };
        let matched: Vec<_> = rows.iter().filter(|r| !r.1.is_nan()).collect();
        let dp = matched.iter().map(|r| r.2).fold(0.0, f64::max);
        let dz = matched.iter().map(|r| r.3).fold(0.0, f64::max);
        let fmt = |v: Vec<f64>| {
            v.iter()
                .map(|p| if p.is_nan() { "-".into() } else { format!("{p:.6}") })
                .collect::<Vec<String>>()
                .join(" ")
        };
        eprintln!(
            "| {name} | {} / {n_ours} / {} | {dp:.1e} | {dz:.1e} | {tv:.1e} | {} | {} |",
            rows.len(),
            matched.len(),
            fmt(rows.iter().map(|r| r.0).collect()),
            fmt(rows.iter().map(|r| r.1).collect()),
        );
        let x_agree = matched.iter().filter(|r| r.5).count();
        eprintln!(
            "  x axes (PCA, signed) within 5 degrees of the reference: {x_agree}/{}",
            matched.len()
        );
        let all = min_matched == 0;
        let count_ok = if all {
            matched.len() == rows.len() && n_ours == rows.len()
        } else {
            matched.len() >= min_matched
        };
        let top_ok = rows[0].2 < 2e-3;
        if !count_ok || dp >= max_dp || dz >= 1e-4 || tv >= max_tv || !top_ok {
            failures.push(format!(
                "{name}: {}/{} matched of {n_ours}, dp {dp:e}, dz {dz:e}, tv {tv:e}",
                matched.len(),
                rows.len()
            ));
        }
        if all && x_agree != matched.len() {
            failures.push(format!("{name}: x axis differs in {} poses", matched.len() - x_agree));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
