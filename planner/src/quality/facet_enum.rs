//! Exhaustive facet enumeration in R^6: the degenerate-safe path of [`super::hull6`].
//!
//! Every facet of a full-dimensional polytope in R^6 is spanned by 6 affinely independent
//! points of the set, so the facets are exactly the hyperplanes through affinely independent
//! 6-subsets that leave every other point on one side. A depth-first search over sorted
//! subsets `i0 < j1 < … < j5` carries, for the points still to be chosen and for the origin,
//! their coordinates in the orthogonal complement of the subset's difference vectors; each
//! level applies one Householder reflection to those coordinates and drops one dimension, and
//! (numerically) dependent prefixes are skipped. At the last level a candidate hyperplane and
//! its offset cost a few flops; only candidates whose offset beats the best so far have their
//! normal rebuilt in R^6 (four stored reflections) and the other points side-tested.
//!
//! Coplanar points (more than 6 on a facet, as in exactly antipodal box grasps) are handled
//! naturally: every independent 6-subset of a facet gives the same hyperplane and the other
//! points test as on it. The search starts from the upper bound `min_u max_i u·w_i` over the
//! 12 signed axes and the directions `−w_i`. Cost: about `C(m, 6)` candidates.

use super::hull6::{TOL_DEP, TOL_SIDE};
use super::min_norm::{dot, norm, sub};
use super::wrench::Wrench;

/// Smallest signed facet offset of `conv(q)` (`q` scaled to `max|q| = 1`, affinely spanning
/// R^6, at most 64 points); `coords` is a reusable buffer.
pub(crate) fn min_offset(q: &[Wrench], coords: &mut Vec<Wrench>) -> f64 {
    let m = q.len();
    let stride = m + 1;
    coords.clear();
    coords.resize(5 * stride, [0.0; 6]);
    let mut dfs = Search {
        q,
        best: support_bound(q),
        path: [Reflection { u: [0.0; 6], beta: 0.0, point: 0 }; 4],
        root: 0,
        witness: [0, 0],
    };
    let (top, rest) = coords.split_at_mut(stride);
    for i0 in 0..m - 5 {
        let base = q[i0];
        let n = m - i0 - 1;
        for (row, p) in top.iter_mut().zip(&q[i0 + 1..]) {
            *row = sub(p, &base);
        }
        top[n] = base.map(|x| -x);
        dfs.root = i0;
        dfs.level::<6>(i0 + 1, &top[..=n], rest);
    }
    dfs.best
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

/// One level's Householder reflection `H = I − β u uᵀ` (on the first `6 − depth` coordinates)
/// and the point it added.
#[derive(Debug, Clone, Copy)]
struct Reflection {
    u: [f64; 6],
    beta: f64,
    point: usize,
}

struct Search<'a> {
    /// Points scaled to `max|q| = 1`.
    q: &'a [Wrench],
    /// Smallest facet offset found so far (scaled), or the initial bound.
    best: f64,
    /// Reflections of levels 0..4 of the current subset.
    path: [Reflection; 4],
    /// First point of the current subset.
    root: usize,
    /// A point above and a point below the last rejected candidate.
    witness: [usize; 2],
}

impl Search<'_> {
    /// One level of the search, `K = 6 − depth` complement dimensions. `rows`: complement
    /// coordinates (first `K` entries) of points `first..m`, then of the origin. `spare`:
    /// buffers of the deeper levels.
    fn level<const K: usize>(&mut self, first: usize, rows: &[Wrench], spare: &mut [Wrench]) {
        let m = self.q.len();
        let (next, spare) = spare.split_at_mut(m + 1);
        let Some((origin, _)) = rows.split_last() else { return };
        for j in first..m - (K - 2) {
            let c = rows[j - first];
            let r2: f64 = (0..K).map(|i| c[i] * c[i]).sum();
            if r2 <= TOL_DEP * TOL_DEP {
                continue;
            }
            // H c = −sign(c_0) r e_0; coordinates 1.. of H x are x's coordinates in the
            // complement that also excludes the new difference vector.
            let r = r2.sqrt();
            let mut u = c;
            u[0] += r.copysign(c[0]);
            let beta = 1.0 / (r * (r + c[0].abs()));
            let n = m - j - 1;
            for (out, x) in next.iter_mut().zip(&rows[j + 1 - first..]) {
                *out = reflect_drop::<K>(x, &u, beta);
            }
            next[n] = reflect_drop::<K>(origin, &u, beta);
            self.path[6 - K] = Reflection { u, beta, point: j };
            let rows = &next[..=n];
            match K {
                6 => self.level::<5>(j + 1, rows, spare),
                5 => self.level::<4>(j + 1, rows, spare),
                4 => self.level::<3>(j + 1, rows, spare),
                _ => self.leaves(j + 1, rows),
            }
        }
    }

    /// Last level: 2-D complement coordinates of points `first..m` and of the origin.
    fn leaves(&mut self, first: usize, rows: &[Wrench]) {
        let Some((origin, points)) = rows.split_last() else { return };
        for (j, c) in (first..).zip(points) {
            let r2 = c[0] * c[0] + c[1] * c[1];
            if r2 <= TOL_DEP * TOL_DEP {
                continue;
            }
            // Offset of the hyperplane with normal (c1, −c0)/r: n·base = −n·(origin − base).
            let off_r = c[0] * origin[1] - c[1] * origin[0];
            if off_r * off_r >= self.best * self.best * r2 {
                continue;
            }
            let r = r2.sqrt();
            self.test(j, c[1] / r, -c[0] / r);
        }
    }

    /// Rebuilds the normal of the candidate through the current subset and `last` (2-D
    /// complement direction `(n0, n1)`) and records its offset if it is a facet.
    fn test(&mut self, last: usize, n0: f64, n1: f64) {
        let mut n = [0.0, 0.0, 0.0, 0.0, n0, n1];
        // Level d's coordinates sit in n[d..]; undo the reflections from the deepest up.
        unreflect::<3>(&mut n, &self.path[3]);
        unreflect::<4>(&mut n, &self.path[2]);
        unreflect::<5>(&mut n, &self.path[1]);
        unreflect::<6>(&mut n, &self.path[0]);
        let base = self.q[self.root];
        let off = dot(&n, &base);
        let members = self.path.iter().fold(1u64 << self.root | 1 << last, |m, h| m | 1 << h.point);
        let side = |t: usize| {
            let s = dot(&n, &self.q[t]) - off;
            (s > TOL_SIDE, s < -TOL_SIDE)
        };
        // Most candidates cut through the hull; the two points that showed it last time
        // usually show it again (neighbouring candidates share 5 of their 6 points).
        let [wa, wb] = self.witness;
        if members & (1 << wa | 1 << wb) == 0 && side(wa).0 && side(wb).1 {
            return;
        }
        let (mut above, mut below) = (None, None);
        for t in 0..self.q.len() {
            if members >> t & 1 == 1 {
                continue;
            }
            let (a, b) = side(t);
            if a {
                above = Some(t);
            }
            if b {
                below = Some(t);
            }
            if let (Some(a), Some(b)) = (above, below) {
                self.witness = [a, b];
                return;
            }
        }
        let signed = if above.is_some() { -off } else { off };
        if signed < self.best {
            self.best = signed;
        }
    }
}

/// Coordinates `1..K` of `H x` (in entries `0..K−1`), `H = I − β u uᵀ` on `0..K`.
#[inline(always)]
fn reflect_drop<const K: usize>(x: &Wrench, u: &Wrench, beta: f64) -> Wrench {
    let g = beta * (0..K).map(|i| x[i] * u[i]).sum::<f64>();
    let mut out = [0.0; 6];
    for i in 1..K {
        out[i - 1] = x[i] - g * u[i];
    }
    out
}

/// Maps a direction from level `7 − K` coordinates (in `n[7−K..]`, with `n[6−K] = 0`) to level
/// `6 − K` coordinates (in `n[6−K..]`): `H [0; x]`.
#[inline(always)]
fn unreflect<const K: usize>(n: &mut Wrench, h: &Reflection) {
    let o = 6 - K;
    let g = h.beta * (0..K).map(|i| n[o + i] * h.u[i]).sum::<f64>();
    for i in 0..K {
        n[o + i] -= g * h.u[i];
    }
}
