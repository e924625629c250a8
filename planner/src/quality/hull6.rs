//! Signed distance from the origin to the boundary of a convex hull in R^6 (no qhull).
//!
//! The points are scaled to `max|w| = 1` and a well-conditioned initial simplex is chosen
//! greedily (which also settles the affine rank). The incremental hull (`beneath_beyond`)
//! answers whenever its orientation tests keep a safe margin, which covers general position
//! and exact coplanarity (planar cone polygons, exactly antipodal box grasps); otherwise
//! Wolfe's min-norm point decides whether the origin is inside and, if it is, the exhaustive
//! degenerate-safe enumeration (`facet_enum`) answers. Tolerances, relative to `max|w|`:
//! dependence `1e-9`, coplanarity `1e-11`, origin inside when its min-norm is `<= 1e-10`.

use super::beneath_beyond::{self, BbScratch};
use super::facet_enum;
use super::min_norm::{dot, min_norm, norm, sub};
use super::wrench::Wrench;

/// A point whose residual against an affine span is below this is dependent.
pub(crate) const TOL_DEP: f64 = 1e-9;
/// A point this far beyond a candidate hyperplane still counts as on it.
pub(crate) const TOL_SIDE: f64 = 1e-11;
/// The origin is inside when the hull's min-norm point is this close (enumeration path).
const INSIDE_TOL: f64 = 1e-10;

/// Most points [`boundary_distance`] accepts (the fallback search is combinatorial in their
/// number).
pub const MAX_HULL_POINTS: usize = 64;

/// Signed distance from the origin to the boundary of `conv(points)`: with the origin
/// inside, the smallest facet offset `b_F` over the facets `n_F·x ≤ b_F` (unit `n_F`), i.e.
/// the radius of the largest ball about the origin in the hull; with the origin outside,
/// minus its distance to the hull. `None` when the points do not span R^6 affinely (the
/// origin cannot be interior) or number more than [`MAX_HULL_POINTS`].
pub fn boundary_distance(points: &[Wrench]) -> Option<f64> {
    let d = inside_depth(points, &mut HullScratch::default())?;
    if d > 0.0 { Some(d) } else { Some(-min_norm(points).map_or(0.0, |m| m.norm)) }
}

/// Reusable buffers of the hull search.
#[derive(Debug, Default, Clone)]
pub(crate) struct HullScratch {
    q: Vec<Wrench>,
    coords: Vec<Wrench>,
    bb: BbScratch,
}

/// [`boundary_distance`] when the origin is inside; otherwise some value `<= 0` (cheaper: no
/// distance to the hull is computed on the fast path).
pub(crate) fn inside_depth(points: &[Wrench], ws: &mut HullScratch) -> Option<f64> {
    let m = points.len();
    if !(7..=MAX_HULL_POINTS).contains(&m) {
        return None;
    }
    let scale = points.iter().map(norm).fold(0.0, f64::max);
    if !(scale.is_finite() && scale > 0.0) {
        return None;
    }
    ws.q.clear();
    ws.q.extend(points.iter().map(|p| p.map(|x| x / scale)));
    let simplex = initial_simplex(&ws.q)?;
    if let Some(d) = beneath_beyond::min_offset(&ws.q, &simplex, &mut ws.bb) {
        return Some(d * scale);
    }
    let outside = min_norm(&ws.q).map_or(f64::INFINITY, |m| m.norm);
    let inside = outside <= INSIDE_TOL; // NaN: outside
    if !inside {
        return Some(-outside * scale);
    }
    Some(facet_enum::min_offset(&ws.q, &mut ws.coords) * scale)
}

/// Each path alone (for cross-checks): (incremental, `None` if it gave up; enumeration).
#[cfg(test)]
pub(crate) fn both_paths(points: &[Wrench]) -> Option<(Option<f64>, f64)> {
    let scale = points.iter().map(norm).fold(0.0, f64::max);
    let q: Vec<Wrench> = points.iter().map(|p| p.map(|x| x / scale)).collect();
    let simplex = initial_simplex(&q)?;
    let fast = beneath_beyond::min_offset(&q, &simplex, &mut BbScratch::default());
    Some((fast.map(|d| d * scale), facet_enum::min_offset(&q, &mut Vec::new()) * scale))
}

/// 7 affinely independent points chosen greedily (each next point the farthest from the
/// affine span of those before), or `None` when the affine rank is below 6.
fn initial_simplex(q: &[Wrench]) -> Option<[usize; 7]> {
    // Start from the point farthest from q[0], so the first edge is long.
    let far = |from: &Wrench| {
        q.iter().enumerate().fold((0, -1.0), |best, (i, p)| {
            let d = norm(&sub(p, from));
            if d > best.1 { (i, d) } else { best }
        })
    };
    let a = far(&q[0]).0;
    let mut chosen = [a; 7];
    // Residuals of every point against the span so far, updated one direction at a time
    // (modified Gram-Schmidt).
    let mut residual = [[0.0; 6]; MAX_HULL_POINTS];
    for (r, p) in residual.iter_mut().zip(q) {
        *r = sub(p, &q[a]);
    }
    let residual = &mut residual[..q.len()];
    for slot in chosen.iter_mut().skip(1) {
        let (best, len) = residual.iter().enumerate().fold((usize::MAX, TOL_DEP), |acc, (i, r)| {
            let n = norm(r);
            if n > acc.1 { (i, n) } else { acc }
        });
        if best == usize::MAX {
            return None;
        }
        *slot = best;
        let dir = residual[best].map(|x| x / len);
        for r in residual.iter_mut() {
            let h = dot(&dir, r);
            for (ri, di) in r.iter_mut().zip(&dir) {
                *ri -= h * di;
            }
        }
    }
    Some(chosen)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cross_polytope_and_degenerate_variants() {
        let expect = 1.0 / 6f64.sqrt();
        // Both paths, and the public entry, on one set.
        let check = |pts: &[Wrench], expect: f64| {
            let d = boundary_distance(pts).unwrap();
            assert!((d - expect).abs() < 1e-12, "{d} vs {expect}");
            let (fast, slow) = both_paths(pts).unwrap();
            assert!((slow - expect).abs() < 1e-12, "enumeration {slow} vs {expect}");
            assert!(fast.is_none_or(|f| (f - expect).abs() < 1e-12), "incremental {fast:?}");
        };
        // conv(±e_i): facets x·(±1,..)/√6 ≤ 1/√6, 2^6 of them, 6 points each.
        let pts: Vec<Wrench> = (0..12)
            .map(|i| {
                std::array::from_fn(|k| if k == i / 2 { 1.0 - 2.0 * (i % 2) as f64 } else { 0.0 })
            })
            .collect();
        check(&pts, expect);
        // Degenerate: add points inside facets (facet centroids s/6) and a duplicate.
        let mut deg = pts.clone();
        for s in [[1.0, 1.0, 1.0, 1.0, 1.0, 1.0], [1.0, -1.0, 1.0, -1.0, 1.0, 1.0]] {
            deg.push(s.map(|x: f64| x / 6.0));
            deg.push(s.map(|x: f64| -x / 6.0));
        }
        deg.push(pts[3]);
        check(&deg, expect);
        // Moving e_1 out to 2·e_1: the facets through −e_1 are unchanged.
        let mut shifted = pts.clone();
        shifted[0][0] = 2.0;
        check(&shifted, expect);
        // Translated: conv(±e_i) + t with t = (0.1, 0, …): nearest facets move by t·n.
        let mut moved = pts.clone();
        for p in &mut moved {
            p[0] += 0.1;
        }
        check(&moved, (1.0 - 0.1) / 6f64.sqrt());
        // Origin outside: minus its distance to the hull (the min-norm point).
        for p in &mut moved {
            p[0] += 1.9;
        }
        let d = boundary_distance(&moved).unwrap();
        assert!((d + 1.0).abs() < 1e-12, "{d}");
    }

    /// The incremental hull agrees with the enumeration and does not give up on generic
    /// input.
    #[test]
    fn incremental_matches_enumeration() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut uniform = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut compared = 0;
        for trial in 0..300 {
            let m = 8 + trial % 13;
            let shift: Wrench = std::array::from_fn(|_| 0.15 * uniform());
            let pts: Vec<Wrench> =
                (0..m).map(|_| std::array::from_fn(|k| uniform() + shift[k])).collect();
            let Some((fast, slow)) = both_paths(&pts) else { continue };
            let fast = fast.expect("generic input stays on the fast path");
            // The enumeration is only exact with the origin inside; the incremental hull
            // is exact anywhere (negative when the origin is outside).
            let outside = super::super::min_norm(&pts).unwrap().norm;
            if outside < 1e-12 {
                compared += 1;
                assert!((fast - slow).abs() < 1e-12, "m {m}: {fast} vs {slow}");
            } else {
                assert!(fast < 0.0, "origin {outside} outside: {fast}");
            }
        }
        assert!(compared > 50, "{compared}");
        let pts: Vec<Wrench> = (0..12)
            .map(|i| {
                std::array::from_fn(|k| if k == i / 2 { 1.0 - 2.0 * (i % 2) as f64 } else { 0.0 })
            })
            .collect();
        let (fast, slow) = both_paths(&pts).unwrap();
        assert!((slow - 1.0 / 6f64.sqrt()).abs() < 1e-12);
        assert!(fast.is_none_or(|d| (d - slow).abs() < 1e-12), "{fast:?}");
    }

    /// Structured degeneracy (planar cone polygons for N_c >= 4, exactly antipodal box
    /// grasps, rotated so coplanarity is only up to rounding): the incremental hull either
    /// agrees with the enumeration or gives up; for the unrotated grasps it must not give up.
    #[test]
    fn incremental_on_degenerate_grasps() {
        use crate::math::{Point3, Vec3};
        use crate::quality::{Contact, QualityConfig, wrench_set};
        use nalgebra::Rotation3;
        let pair = |r: f64, rot: &Rotation3<f64>| {
            [
                Contact::new(rot * Point3::new(r, 0.0, 0.0), rot * Vec3::x(), rot * -Vec3::x()),
                Contact::new(rot * Point3::new(-r, 0.0, 0.0), rot * -Vec3::x(), rot * Vec3::x()),
            ]
        };
        let mut fast_runs = 0;
        for faces in [3, 4, 5, 6, 8] {
            for (i, rot) in [
                Rotation3::identity(),
                Rotation3::from_euler_angles(0.3, -1.1, 2.0),
                Rotation3::from_euler_angles(1.3, 0.2, -0.4),
            ]
            .iter()
            .enumerate()
            {
                for com in [Point3::origin(), Point3::new(0.0, 0.004, -0.002)] {
                    let cfg = QualityConfig { cone_faces: faces, ..QualityConfig::dnaas() };
                    let mut w = Vec::new();
                    assert!(wrench_set(&pair(0.02, rot), &(rot * com), &cfg, &mut w).unwrap());
                    let (fast, slow) = both_paths(&w).unwrap();
                    assert!(slow > 1e-3, "N_c {faces}: {slow}");
                    if i == 0 {
                        assert!(fast.is_some(), "N_c {faces} gave up on the unrotated grasp");
                    }
                    if let Some(fast) = fast {
                        fast_runs += 1;
                        assert!(
                            (fast - slow).abs() < 1e-12,
                            "N_c {faces} rot {i}: {fast} vs {slow}"
                        );
                    }
                }
            }
        }
        assert!(fast_runs >= 20, "{fast_runs}");
    }

    #[test]
    fn rank_deficient_is_none() {
        let pts: Vec<Wrench> = (0..10)
            .map(|i| {
                let t = i as f64;
                [t.sin(), t.cos(), (2.0 * t).sin(), (3.0 * t).cos(), (0.5 * t).sin(), 0.0]
            })
            .collect();
        assert_eq!(boundary_distance(&pts), None);
        assert_eq!(boundary_distance(&pts[..6]), None);
    }
}
