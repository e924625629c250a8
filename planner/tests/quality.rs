//! Integration tests of the quality metrics: reference §13.1-13.2 oracles, analytic bounds,
//! invariances and a brute-force cross-check of the 6-D hull search.

use nalgebra::{Matrix6, Rotation3};
use planner::math::{Point3, Vec3};
use planner::quality::{
    Contact, QualityConfig, TangentRule, Wrench, boundary_distance, ferrari_canny_l1,
    force_closure, min_norm, min_norm_point, wrench_set,
};
use proptest::prelude::*;
use std::f64::consts::PI;

/// Contacts at (±r, 0, 0) with outward normals ±x, jaws closing along the x axis.
fn box_pair(r: f64) -> [Contact; 2] {
    [
        Contact::new(Point3::new(r, 0.0, 0.0), Vec3::x(), -Vec3::x()),
        Contact::new(Point3::new(-r, 0.0, 0.0), -Vec3::x(), Vec3::x()),
    ]
}

fn cfg(faces: usize, rf: f64, ts: f64) -> QualityConfig {
    QualityConfig {
        friction: 0.5,
        cone_faces: faces,
        soft_fingers: true,
        finger_radius: rf,
        torque_scaling: ts,
        wrench_norm_thresh: 1e-3,
        tangents: TangentRule::AlignX,
    }
}

#[test]
fn table_13_2() {
    let rows = [
        (0.02, 8, 0.005, 1.0, 3.92696e-05f64),
        (0.02, 3, 0.005, 1.0, 3.92687e-05),
        (0.02, 8, 0.01, 1.0, 1.57057e-04),
        (0.02, 8, 0.005, 100.0, 3.92678e-03),
        (0.02, 8, 0.01, 100.0, 1.56947e-02),
        (0.02, 3, 0.01, 100.0, 1.56674e-02),
        (0.05, 8, 0.01, 100.0, 1.56966e-02),
        (0.05, 3, 0.01, 100.0, 1.56739e-02),
    ];
    for (r, faces, rf, ts, expect) in rows {
        let eps = ferrari_canny_l1(&box_pair(r), &Point3::origin(), &cfg(faces, rf, ts));
        // The table has 6 significant digits: ε must round to it (|error| <= half a unit
        // in the 6th digit, i.e. <= 1.3e-6 relative at worst).
        let half_unit = 0.5 * 10f64.powf(expect.log10().floor() - 5.0);
        assert!(
            (eps - expect).abs() <= half_unit * (1.0 + 1e-9),
            "r {r} N_c {faces} r_f {rf} ts {ts}: {eps:.9e} vs {expect:e}"
        );
        // And never above the analytic bound π r_f² μ ts.
        assert!(eps <= PI * rf * rf * 0.5 * ts);
    }
}

#[test]
fn hard_fingers_two_contacts_score_zero() {
    for faces in [3, 4, 8] {
        let c = QualityConfig { soft_fingers: false, ..cfg(faces, 0.01, 100.0) };
        assert_eq!(ferrari_canny_l1(&box_pair(0.02), &Point3::origin(), &c), 0.0);
        // Also for a tilted, non-axis-aligned pair through the COM.
        let rot = Rotation3::from_euler_angles(0.3, -0.7, 1.1);
        let cs = box_pair(0.03).map(|k| rotate(&k, &rot, &Vec3::zeros()));
        assert_eq!(ferrari_canny_l1(&cs, &Point3::origin(), &c), 0.0);
        assert!(ferrari_canny_l1(&cs, &Point3::origin(), &cfg(faces, 0.01, 100.0)) > 0.0);
    }
}

#[test]
fn slipping_contact_scores_zero() {
    let mut cs = box_pair(0.02);
    cs[1].in_direction = Vec3::new(1.0, 0.6, 0.0).normalize(); // 31° > atan 0.5
    assert_eq!(ferrari_canny_l1(&cs, &Point3::origin(), &QualityConfig::dnaas()), 0.0);
    cs[1].in_direction = Vec3::new(1.0, 0.4, 0.0).normalize(); // 21.8° < 26.6°
    assert!(ferrari_canny_l1(&cs, &Point3::origin(), &QualityConfig::dnaas()) > 0.0);
}

#[test]
fn invalid_input_scores_zero_or_errors() {
    use planner::quality::{QualityError, try_ferrari_canny_l1};
    let c = QualityConfig::dnaas();
    assert_eq!(try_ferrari_canny_l1(&[], &Point3::origin(), &c), Err(QualityError::NoContacts));
    let bad = QualityConfig { friction: f64::NAN, ..c };
    assert!(try_ferrari_canny_l1(&box_pair(0.02), &Point3::origin(), &bad).is_err());
    assert_eq!(ferrari_canny_l1(&box_pair(0.02), &Point3::origin(), &bad), 0.0);
    let many = QualityConfig { cone_faces: 16, ..c };
    let four = [box_pair(0.02), box_pair(0.03)].concat();
    assert!(matches!(
        try_ferrari_canny_l1(&four, &Point3::origin(), &many),
        Err(QualityError::TooManyWrenches { count: 72, .. })
    ));
    let nan_com = Point3::new(f64::NAN, 0.0, 0.0);
    assert_eq!(
        try_ferrari_canny_l1(&box_pair(0.02), &nan_com, &c),
        Err(QualityError::CenterOfMass)
    );
}

/// Exactly antipodal box grasps: many wrench points share facet hyperplanes (qhull's failure
/// case). The true ε is positive and the brute-force enumeration agrees.
#[test]
fn degenerate_box_grasps_match_brute_force() {
    let coms = [Point3::origin(), Point3::new(0.0, 0.01, 0.0), Point3::new(0.003, 0.0, -0.02)];
    for faces in [3, 4, 8] {
        for com in &coms {
            for ts in [1.0, 100.0] {
                let c = cfg(faces, 0.01, ts);
                let cs = box_pair(0.02);
                let eps = ferrari_canny_l1(&cs, com, &c);
                let w = wrenches(&cs, com, &c);
                let brute = brute_epsilon(&w);
                assert!(eps > 0.0, "N_c {faces} com {com:?}");
                assert_close(eps, brute, &w);
            }
        }
    }
    // Four exactly antipodal contacts on two box faces (more coplanar points still).
    let mut four = box_pair(0.02).to_vec();
    for k in box_pair(0.02).iter_mut() {
        k.point.y += 0.01;
        four.push(*k);
    }
    for faces in [3, 4] {
        let c = cfg(faces, 0.01, 100.0);
        let com = Point3::new(0.0, 0.005, 0.0);
        let eps = ferrari_canny_l1(&four, &com, &c);
        let w = wrenches(&four, &com, &c);
        assert!(eps > 0.0);
        assert_close(eps, brute_epsilon(&w), &w);
    }
}

#[test]
fn min_norm_oracles_13_1() {
    let e = |i: usize, s: f64| -> Wrench { std::array::from_fn(|k| if k == i { s } else { 0.0 }) };
    let pm: Vec<Wrench> = (0..6).flat_map(|i| [e(i, 1.0), e(i, -1.0)]).collect();
    assert!(min_norm_point(&pm).0 < 1e-5);
    let (n, w) = min_norm_point(&(0..6).map(|i| e(i, 1.0)).collect::<Vec<_>>());
    assert!((n - 0.408_248_3).abs() < 1e-7);
    assert!(w.iter().all(|l| (l - 1.0 / 6.0).abs() < 1e-12));
    let (n, w) = min_norm_point(&[[1.0; 6]]);
    assert!((n - 2.449_489_7).abs() < 1e-7 && w == [1.0]);
}

fn rotate(c: &Contact, rot: &Rotation3<f64>, shift: &Vec3) -> Contact {
    Contact::new(rot * c.point + shift, rot * c.normal, rot * c.in_direction)
}

fn wrenches(cs: &[Contact], com: &Point3, c: &QualityConfig) -> Vec<Wrench> {
    let mut w = Vec::new();
    assert!(wrench_set(cs, com, c, &mut w).unwrap());
    w
}

fn scale(w: &[Wrench]) -> f64 {
    w.iter().map(|p| p.iter().map(|x| x * x).sum::<f64>().sqrt()).fold(0.0, f64::max)
}

fn assert_close(a: f64, b: f64, w: &[Wrench]) {
    let tol = 1e-9 * scale(w) + 1e-9 * a.abs().max(b.abs());
    assert!((a - b).abs() <= tol, "{a:e} vs {b:e} (diff {:e})", (a - b).abs());
}

/// Naive reference: every 6-subset, hyperplane normal from an SVD of its difference
/// vectors (independent when the 5th singular value exceeds `1e-9·max|w|`), side test with a
/// relative tolerance. Returns the signed minimum offset (negative: origin outside), or
/// `None` when no subset spans a hyperplane.
fn brute_facets(w: &[Wrench]) -> Option<f64> {
    let m = w.len();
    let s = scale(w);
    let mut best: Option<f64> = None;
    let mut idx = [0usize, 1, 2, 3, 4, 5];
    loop {
        let p0 = w[idx[0]];
        let rows = Matrix6::from_fn(|r, c| if r < 5 { w[idx[r + 1]][c] - p0[c] } else { 0.0 });
        let svd = rows.svd(false, true);
        let mut order: Vec<usize> = (0..6).collect();
        order.sort_by(|&a, &b| svd.singular_values[a].total_cmp(&svd.singular_values[b]));
        if svd.singular_values[order[1]] > 1e-9 * s {
            let vt = svd.v_t.expect("requested");
            let n: [f64; 6] = std::array::from_fn(|c| vt[(order[0], c)]);
            let b: f64 = n.iter().zip(&p0).map(|(a, c)| a * c).sum();
            let side: Vec<f64> =
                w.iter().map(|p| n.iter().zip(p).map(|(a, c)| a * c).sum::<f64>() - b).collect();
            let tol = 1e-10 * s;
            let above = side.iter().any(|&x| x > tol);
            let below = side.iter().any(|&x| x < -tol);
            if !(above && below) {
                let signed = if above { -b } else { b };
                best = Some(best.map_or(signed, |v| v.min(signed)));
            }
        }
        // Next combination in lexicographic order.
        let mut i = 5;
        loop {
            if idx[i] < m - 6 + i {
                idx[i] += 1;
                for k in i + 1..6 {
                    idx[k] = idx[k - 1] + 1;
                }
                break;
            }
            if i == 0 {
                return best;
            }
            i -= 1;
        }
    }
}

fn brute_epsilon(w: &[Wrench]) -> f64 {
    match brute_facets(w) {
        Some(d) if d > 1e-12 * scale(w) => d,
        _ => 0.0,
    }
}

/// A two-contact grasp along `axis` through `com` (half-widths `r1`, `r2`), each outward
/// normal tilted by `tilt_i` from the axis about a random direction.
fn through_com(
    com: Point3,
    axis: Vec3,
    r: (f64, f64),
    tilt: (f64, f64),
    spin: (f64, f64),
) -> [Contact; 2] {
    let a = axis.normalize();
    let (u, v) = {
        let t = if a.x.abs() < 0.9 { Vec3::x() } else { Vec3::y() };
        let u = a.cross(&t).normalize();
        (u, a.cross(&u))
    };
    let tilted =
        |base: Vec3, t: f64, s: f64| base * t.cos() + (u * s.cos() + v * s.sin()) * t.sin();
    [
        Contact::new(com - a * r.0, tilted(-a, tilt.0, spin.0), a),
        Contact::new(com + a * r.1, tilted(a, tilt.1, spin.1), -a),
    ]
}

fn unit_vec() -> impl Strategy<Value = Vec3> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64)
        .prop_filter("non-degenerate", |(x, y, z)| x * x + y * y + z * z > 0.05)
        .prop_map(|(x, y, z)| Vec3::new(x, y, z).normalize())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// §13.1: antipodal pairs with normals tilted inside the cone close, outside do not.
    #[test]
    fn force_closure_follows_the_cone(
        axis in unit_vec(), mu in 0.1..1.0f64, frac in 0.0..0.98f64, out in 1.02..1.5f64,
        spin in (0.0..6.3f64, 0.0..6.3f64), r in (0.005..0.05f64, 0.005..0.05f64),
    ) {
        let limit = mu.atan();
        let inside = through_com(Point3::origin(), axis, r, (frac * limit, frac * limit), spin);
        prop_assert!(force_closure(&inside[0], &inside[1], mu));
        let outside = through_com(Point3::origin(), axis, r, (frac * limit, out * limit), spin);
        prop_assert!(!force_closure(&outside[0], &outside[1], mu));
        prop_assert!(!force_closure(&outside[1], &outside[0], mu));
    }

    /// §13.2: for a grasp through the COM only the torsion wrenches have torque about the
    /// axis, so ε <= π r_f² μ ts; strictly inside the polyhedral cones the grasp closes.
    #[test]
    fn epsilon_bounded_by_torsion(
        com in (-0.05..0.05f64, -0.05..0.05f64, -0.05..0.05f64), axis in unit_vec(),
        r in (0.005..0.05f64, 0.005..0.05f64), frac in (0.0..0.8f64, 0.0..0.8f64),
        spin in (0.0..6.3f64, 0.0..6.3f64), faces in 3usize..9, rf in 0.002..0.02f64,
        ts in prop::sample::select(vec![1.0, 10.0, 100.0]), mu in 0.2..0.9f64,
    ) {
        let c = QualityConfig { friction: mu, ..cfg(faces, rf, ts) };
        let inner = (mu * (PI / faces as f64).cos()).atan();
        let com = Point3::new(com.0, com.1, com.2);
        let cs = through_com(com, axis, r, (frac.0 * inner, frac.1 * inner), spin);
        let eps = ferrari_canny_l1(&cs, &com, &c);
        prop_assert!(eps > 0.0);
        prop_assert!(eps <= PI * rf * rf * mu * ts * (1.0 + 1e-9), "{} > bound", eps);
    }

    /// The tangent rule commutes with rotations about the object x axis, so ε is invariant
    /// when the whole grasp (and its COM) is rotated about x and translated.
    #[test]
    fn epsilon_invariant_under_x_rotation_and_translation(
        com in (-0.02..0.02f64, -0.02..0.02f64, -0.02..0.02f64), axis in unit_vec(),
        r in (0.005..0.05f64, 0.005..0.05f64), frac in (0.0..1.2f64, 0.0..1.2f64),
        spin in (0.0..6.3f64, 0.0..6.3f64), angle in -PI..PI,
        shift in (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64), faces in 3usize..6,
        off in (-0.01..0.01f64, -0.01..0.01f64, -0.01..0.01f64),
    ) {
        let c = cfg(faces, 0.01, 100.0);
        let com = Point3::new(com.0, com.1, com.2);
        let limit = 0.5f64.atan();
        let cs = through_com(com, axis, r, (frac.0 * limit, frac.1 * limit), spin);
        // Move the COM off the axis so torques are generic.
        let com = com + Vec3::new(off.0, off.1, off.2);
        let eps = ferrari_canny_l1(&cs, &com, &c);
        let rot = Rotation3::from_axis_angle(&Vec3::x_axis(), angle);
        let shift = Vec3::new(shift.0, shift.1, shift.2);
        let moved = cs.map(|k| rotate(&k, &rot, &shift));
        let eps2 = ferrari_canny_l1(&moved, &(rot * com + shift), &c);
        // Epsilon is a distance between wrench-space points whose coordinates are of order
        // 1, so rounding leaves an absolute error near 1e-14 even when epsilon itself is
        // tiny (a case with epsilon 5.7e-6 differed by 1.2e-14): relative 1e-9 plus 1e-12.
        prop_assert!((eps - eps2).abs() <= 1e-9 * eps.abs() + 1e-12, "{} vs {}", eps, eps2);
    }

    /// The hull search agrees with naive enumeration of all 6-subsets on random grasps
    /// (2 or 3 contacts, COM off the axis).
    #[test]
    fn epsilon_matches_brute_force_on_grasps(
        com in (-0.02..0.02f64, -0.02..0.02f64, -0.02..0.02f64), axis in unit_vec(),
        r in (0.005..0.05f64, 0.005..0.05f64), frac in (0.0..1.0f64, 0.0..1.0f64),
        spin in (0.0..6.3f64, 0.0..6.3f64), faces in 3usize..5, third in any::<bool>(),
        ts in prop::sample::select(vec![1.0, 100.0]),
    ) {
        let c = cfg(faces, 0.01, ts);
        let limit = 0.5f64.atan();
        let cs = through_com(Point3::origin(), axis, r, (frac.0 * limit, frac.1 * limit), spin);
        let mut cs = cs.to_vec();
        if third {
            let n = Vec3::new(0.3, -0.8, 0.5).normalize();
            cs.push(Contact::new(Point3::new(0.0, 0.02, 0.01), n, -n));
        }
        let com = Point3::new(com.0, com.1, com.2);
        let eps = ferrari_canny_l1(&cs, &com, &c);
        let w = wrenches(&cs, &com, &c);
        let brute = brute_epsilon(&w);
        let tol = 1e-9 * scale(&w);
        prop_assert!((eps - brute).abs() <= tol, "{} vs {}", eps, brute);
    }

    /// Same on random point sets in R^6; with the origin outside, the signed distance is
    /// minus the min-norm distance.
    #[test]
    fn hull_matches_brute_force_on_point_sets(
        pts in prop::collection::vec(prop::array::uniform6(-1.0..1.0f64), 10..16),
        shift in prop::array::uniform6(-0.12..0.12f64),
    ) {
        let w: Vec<Wrench> = pts.iter().map(|p| std::array::from_fn(|k| p[k] + shift[k])).collect();
        let brute = brute_facets(&w);
        let inside = min_norm(&w).unwrap().norm <= 1e-10 * scale(&w);
        match brute {
            Some(b) if b > 1e-9 => {
                prop_assert!(inside);
                let d = boundary_distance(&w).unwrap();
                prop_assert!((d - b).abs() <= 1e-9, "{} vs {}", d, b);
            }
            Some(b) if b < -1e-9 => {
                prop_assert!(!inside);
                let d = boundary_distance(&w).unwrap();
                prop_assert!((d + min_norm(&w).unwrap().norm).abs() <= 1e-12, "{}", d);
                prop_assert!(d < 0.0);
            }
            _ => {}
        }
    }

    /// Wolfe's min-norm point satisfies the optimality conditions.
    #[test]
    fn min_norm_is_optimal(
        pts in prop::collection::vec(prop::array::uniform6(-1.0..1.0f64), 1..20),
        shift in prop::array::uniform6(-1.0..1.0f64),
    ) {
        let w: Vec<Wrench> = pts.iter().map(|p| std::array::from_fn(|k| p[k] + shift[k])).collect();
        let (n, lam) = min_norm_point(&w);
        prop_assert!(lam.iter().all(|&l| l >= 0.0));
        prop_assert!((lam.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let x: Wrench = std::array::from_fn(|k| w.iter().zip(&lam).map(|(p, l)| p[k] * l).sum());
        let xn = x.iter().map(|v| v * v).sum::<f64>().sqrt();
        prop_assert!((xn - n).abs() < 1e-12);
        // No point of the set lies beyond the supporting plane at x: p·x >= |x|².
        for p in &w {
            let px: f64 = p.iter().zip(&x).map(|(a, b)| a * b).sum();
            prop_assert!(px >= n * n - 1e-10, "{} < {}", px, n * n);
        }
    }
}
