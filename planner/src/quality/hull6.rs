//! Distance from an interior origin to the boundary of a convex hull in R^6, by exact facet
//! enumeration (no qhull).
//!
//! Every facet of a full-dimensional polytope in R^6 is spanned by 6 affinely independent
//! points of the set, so the facets are exactly the hyperplanes through affinely independent
//! 6-subsets that leave every point on one side. A depth-first search over sorted subsets
//! builds the orthogonal complement of the subset's difference vectors with one Householder
//! update per level, skips (numerically) dependent prefixes, and at the last level gets each
//! candidate normal from a 2-D complement. Coplanar points (more than 6 on a facet, as in
//! exactly antipodal box grasps) are handled naturally: every independent 6-subset of a facet
//! gives the same hyperplane and the others test as on it. Candidate hyperplanes whose offset
//! cannot beat the best so far are not tested; the search starts from the upper bound
//! `min_u max_i u·w_i` over the 12 signed coordinate axes and the directions `−w_i`.
//!
//! The search runs in coordinates scaled per axis to unit range (facets are invariant under
//! an invertible linear map); offsets are mapped back to the original metric. Tolerances
//! (scaled coordinates): dependence `1e-9`, side test `1e-11`.

use super::min_norm::{dot, norm, sub};
use super::wrench::Wrench;

/// A new point whose residual against the subset's span is below this is dependent.
const TOL_DEP: f64 = 1e-9;
/// A point this far beyond a candidate hyperplane still counts as on it.
const TOL_SIDE: f64 = 1e-11;
/// Axes whose range is below this fraction of the largest range are scaled as if at it.
const SCALE_FLOOR: f64 = 1e-6;

/// Distance from the origin to the boundary of `conv(points)`: the smallest signed offset
/// `b_F` over the facets `n_F·x ≤ b_F` (unit `n_F`), or `None` when the points do not span R^6
/// affinely (then the origin cannot be interior).
///
/// Exact when the origin is inside the hull. Callers must establish that first (e.g. with
/// [`super::min_norm`]); when the origin is within about `1e-10·max|w|` outside, the result
/// is `≤ 0`; farther outside it is unspecified.
pub fn boundary_distance(points: &[Wrench]) -> Option<f64> {
    boundary_distance_with(points, &mut Vec::new())
}

/// [`boundary_distance`] with a reusable buffer for the scaled points.
pub(crate) fn boundary_distance_with(points: &[Wrench], scaled: &mut Vec<Wrench>) -> Option<f64> {
    let m = points.len();
    if m < 7 {
        return None;
    }
    let mut range = [0.0f64; 6];
    for p in points {
        for (r, v) in range.iter_mut().zip(p) {
            *r = r.max(v.abs());
        }
    }
    let top = range.iter().copied().fold(0.0, f64::max);
    if !(top.is_finite() && top > 0.0) {
        return None;
    }
    let inv = range.map(|r| 1.0 / r.max(SCALE_FLOOR * top));
    scaled.clear();
    scaled.extend(points.iter().map(|p| std::array::from_fn(|k| p[k] * inv[k])));
    if affine_rank(scaled) < 6 {
        return None;
    }
    let mut dfs = Search { q: scaled, inv, best: support_bound(points) };
    let identity: [Wrench; 6] = std::array::from_fn(|i| std::array::from_fn(|k| f64::from(i == k)));
    for i0 in 0..m - 5 {
        dfs.level(i0, i0 + 1, 0, &identity);
    }
    Some(dfs.best)
}

/// `min_u h(u)` over the signed axes and the directions `−p_i`: an upper bound on the
/// boundary distance when the origin is inside (the inscribed ball touches every support).
fn support_bound(points: &[Wrench]) -> f64 {
    let mut best = f64::INFINITY;
    for k in 0..6 {
        let (lo, hi) = points
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p[k]), hi.max(p[k])));
        best = best.min(hi).min(-lo);
    }
    for u in points {
        let n = norm(u);
        if n > 0.0 {
            let h = points.iter().map(|p| -dot(p, u)).fold(f64::NEG_INFINITY, f64::max) / n;
            best = best.min(h);
        }
    }
    best
}

/// Affine rank (at most 6) of the points, with the dependence tolerance.
fn affine_rank(q: &[Wrench]) -> usize {
    let mut basis = [[0.0; 6]; 6];
    let mut rank = 0;
    for p in &q[1..] {
        let mut v = sub(p, &q[0]);
        for b in &basis[..rank] {
            let h = dot(b, &v);
            for (vi, bi) in v.iter_mut().zip(b) {
                *vi -= h * bi;
            }
        }
        let n = norm(&v);
        if n > TOL_DEP {
            basis[rank] = v.map(|x| x / n);
            rank += 1;
            if rank == 6 {
                break;
            }
        }
    }
    rank
}

struct Search<'a> {
    /// Scaled points.
    q: &'a [Wrench],
    /// Per-axis scale factors (scaled = original · inv).
    inv: [f64; 6],
    /// Smallest facet offset found so far (original metric), or the initial bound.
    best: f64,
}

impl Search<'_> {
    /// Extends the subset whose first point is `base` and whose differences have the
    /// orthonormal complement `comp` (`6 − depth` rows) with each point from `start` on.
    fn level(&mut self, base: usize, start: usize, depth: usize, comp: &[Wrench]) {
        if depth == 4 {
            self.leaves(base, start, &comp[0], &comp[1]);
            return;
        }
        let m = self.q.len();
        let dim = comp.len();
        let p0 = self.q[base];
        let mut next = [[0.0; 6]; 5];
        for j in start..m - (4 - depth) {
            let v = sub(&self.q[j], &p0);
            let mut c = [0.0; 6];
            for (ck, row) in c.iter_mut().zip(comp) {
                *ck = dot(row, &v);
            }
            let r2: f64 = c[..dim].iter().map(|x| x * x).sum();
            if r2 <= TOL_DEP * TOL_DEP {
                continue;
            }
            // Householder reflector H = I − 2uuᵀ/uᵀu with H c ∥ e_0; rows 1.. of H·comp span
            // the part of the complement orthogonal to v.
            let r = r2.sqrt();
            let mut u = c;
            u[0] += r.copysign(c[0]);
            let scale = 1.0 / (r * (r + c[0].abs()));
            let mut z = [0.0; 6];
            for (uk, row) in u[..dim].iter().zip(comp) {
                for (zi, ri) in z.iter_mut().zip(row) {
                    *zi += uk * ri;
                }
            }
            for k in 1..dim {
                let f = u[k] * scale;
                next[k - 1] = std::array::from_fn(|i| comp[k][i] - f * z[i]);
            }
            self.level(base, j + 1, depth + 1, &next[..dim - 1]);
        }
    }

    /// Completes 5 points (base, complement `{a, b}`) with each point from `start` on and
    /// tests the resulting hyperplane.
    fn leaves(&mut self, base: usize, start: usize, a: &Wrench, b: &Wrench) {
        let p0 = self.q[base];
        let (ap, bp) = (dot(a, &p0), dot(b, &p0));
        for j in start..self.q.len() {
            let ca = dot(a, &self.q[j]) - ap;
            let cb = dot(b, &self.q[j]) - bp;
            let r2 = ca * ca + cb * cb;
            if r2 <= TOL_DEP * TOL_DEP {
                continue;
            }
            let r = r2.sqrt();
            let (sa, sb) = (cb / r, -ca / r);
            let n: Wrench = std::array::from_fn(|i| sa * a[i] + sb * b[i]);
            let off = sa * ap + sb * bp;
            // Offset in the original metric: the original normal is n ⊙ inv.
            let nu = n.iter().zip(&self.inv).map(|(x, s)| (x * s) * (x * s)).sum::<f64>().sqrt();
            if off.abs() >= self.best * nu {
                continue;
            }
            let (mut above, mut below) = (false, false);
            for p in self.q {
                let s = dot(&n, p) - off;
                above |= s > TOL_SIDE;
                below |= s < -TOL_SIDE;
                if above && below {
                    break;
                }
            }
            if above && below {
                continue;
            }
            let signed = if above { -off } else { off } / nu;
            if signed < self.best {
                self.best = signed;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cross_polytope_and_cube() {
        // conv(±e_i): facets x·(±1,..)/√6 ≤ 1/√6.
        let pts: Vec<Wrench> = (0..12)
            .map(|i| {
                std::array::from_fn(|k| if k == i / 2 { 1.0 - 2.0 * (i % 2) as f64 } else { 0.0 })
            })
            .collect();
        let d = boundary_distance(&pts).unwrap();
        assert!((d - 1.0 / 6f64.sqrt()).abs() < 1e-12, "{d}");
        // Degenerate: add points inside facets (facet centroids s/6) and duplicates.
        let mut deg = pts.clone();
        for s in [[1.0, 1.0, 1.0, 1.0, 1.0, 1.0], [1.0, -1.0, 1.0, -1.0, 1.0, 1.0]] {
            deg.push(s.map(|x: f64| x / 6.0));
            deg.push(s.map(|x: f64| -x / 6.0));
        }
        deg.push(pts[3]);
        let d = boundary_distance(&deg).unwrap();
        assert!((d - 1.0 / 6f64.sqrt()).abs() < 1e-12, "{d}");
        // Shifted box [-1, 2] x [-1, 1]^5 cross-polytope-like set: axis points only.
        let mut shifted = pts.clone();
        shifted[0][0] = 2.0;
        let d = boundary_distance(&shifted).unwrap();
        // Facets through -e_1 are unchanged, so the minimum stays 1/√6.
        assert!((d - 1.0 / 6f64.sqrt()).abs() < 1e-12, "{d}");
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
