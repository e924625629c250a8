//! Incremental (beneath-beyond) convex hull in R^6: the fast path of [`super::hull6`].
//!
//! Starting from a 7-point simplex, each further point deletes the facets it sees and joins
//! itself to every horizon ridge (a ridge between a seen and an unseen facet). Facets are
//! simplices stored with their neighbour across each ridge; the new facets are linked to each
//! other by matching the 4-faces they share with the new point (a small hash table). Facet
//! hyperplanes: the first simplex's from its barycentric coordinates (one 6x6 inverse); a
//! new facet's by turning the seen facet's hyperplane about the ridge until it meets the new
//! point (a positive combination of the two outward normals). Each is accepted only if it
//! passes within `1e-13` of its 6 vertices, else recomputed from the vertices (QR) and
//! oriented away from the first simplex's centroid (inside every later hull).
//!
//! Coplanar points (a facet holding more than 6 points: every cone polygon with `N_c >= 4`
//! is planar, and exactly antipodal box grasps add more) are handled the beneath-beyond way:
//! a point on a facet's hyperplane (`|s| <= 1e-11`, relative) does not see it, so the facets
//! it adds next to it are coplanar with it and a flat facet ends up triangulated. A point
//! barely beyond a hyperplane (`1e-11 < s <= 1e-9`), an ill-conditioned new facet or a
//! horizon that does not close up make the hull give up (`None`), and the caller falls back
//! to exhaustive enumeration.

use super::hull6::{TOL_DEP, TOL_SIDE};
use super::min_norm::{axpy, dot, norm, sub};
use super::wrench::Wrench;

/// A point less than this (relative) but more than `TOL_SIDE` beyond a facet hyperplane is
/// ambiguous: give up.
const DANGER: f64 = 1e-9;
/// No neighbour yet.
const UNLINKED: u32 = u32::MAX;
/// Marks a pairing-table entry as matched.
const PAIRED: u64 = 0x80;

#[derive(Debug, Clone, Copy)]
struct Facet {
    /// Vertex indices; slot `k` of `nb` is the neighbour across the ridge without `v[k]`.
    v: [u8; 6],
    nb: [u32; 6],
    /// Outward unit normal and offset: the hull lies in `n·x ≤ b`.
    n: Wrench,
    b: f64,
    /// Index + 1 of the point that last saw this facet, and its side value then.
    seen_by: u32,
    side: f64,
}

/// Reusable buffers of the incremental hull.
#[derive(Debug, Default, Clone)]
pub(crate) struct BbScratch {
    facets: Vec<Facet>,
    alive: Vec<u32>,
    visible: Vec<u32>,
    /// `key << 40 | facet << 8 | slot` per 4-face of a new facet, and their pairing table.
    keys: Vec<u64>,
    table: Vec<u64>,
}

/// Smallest signed facet offset of `conv(q)` (`q` scaled to `max|q| = 1`, at most 64 points)
/// from the initial simplex `simplex`, or `None` when the points are not safely in general
/// position.
pub(crate) fn min_offset(q: &[Wrench], simplex: &[usize; 7], ws: &mut BbScratch) -> Option<f64> {
    if q.len() > 64 {
        return None;
    }
    let mut centroid = [0.0; 6];
    for &i in simplex {
        axpy(&mut centroid, 1.0 / 7.0, &q[i]);
    }
    ws.facets.clear();
    ws.alive.clear();
    let barycentric = simplex_planes(q, simplex);
    for skip in 0..7 {
        let mut v = [0u8; 6];
        let mut nb = [0u32; 6];
        for (slot, (j, &p)) in simplex.iter().enumerate().filter(|&(j, _)| j != skip).enumerate() {
            v[slot] = p as u8;
            nb[slot] = j as u32;
        }
        let (n, b) = match barycentric.and_then(|planes| accurate(q, &v, planes[skip])) {
            Some(plane) => plane,
            None => plane(q, &v, &centroid)?,
        };
        ws.alive.push(ws.facets.len() as u32);
        ws.facets.push(Facet { v, nb, n, b, seen_by: 0, side: 0.0 });
    }
    let mut in_simplex = 0u64;
    for &i in simplex {
        in_simplex |= 1 << i;
    }
    for p in (0..q.len()).filter(|&p| in_simplex >> p & 1 == 0) {
        insert(q, p, &centroid, ws)?;
    }
    ws.alive.iter().map(|&f| ws.facets[f as usize].b).reduce(f64::min)
}

/// Adds point `p` to the hull (nothing if it is inside).
fn insert(q: &[Wrench], p: usize, centroid: &Wrench, ws: &mut BbScratch) -> Option<()> {
    let stamp = p as u32 + 1;
    let x = q[p];
    ws.visible.clear();
    for &fi in &ws.alive {
        // Beyond: seen. On the hyperplane (coplanar, |s| <= TOL_SIDE): not seen, so new
        // facets through it are coplanar with it. Barely beyond: ambiguous, give up.
        let f = &mut ws.facets[fi as usize];
        let s = dot(&f.n, &x) - f.b;
        f.side = s;
        f.seen_by = stamp;
        if s > DANGER {
            ws.visible.push(fi);
        } else if s > TOL_SIDE {
            return None;
        }
    }
    if ws.visible.is_empty() {
        return Some(());
    }
    let seen = |f: &Facet| f.seen_by == stamp && f.side > DANGER;
    ws.keys.clear();
    let first_new = ws.facets.len() as u32;
    for vi in 0..ws.visible.len() {
        let fi = ws.visible[vi];
        for slot in 0..6 {
            let f = ws.facets[fi as usize];
            let g = ws.facets[f.nb[slot] as usize];
            if seen(&g) {
                continue;
            }
            // Horizon ridge: f without v[slot]; the new facet puts p in that slot. Its
            // hyperplane turns f's about the ridge until it meets p: a positive combination
            // of the two outward normals (exact), checked on its vertices, else recomputed.
            let mut v = f.v;
            v[slot] = p as u8;
            let (n, b) =
                rotated(q, &v, &f, &g, f.side, -g.side).or_else(|| plane(q, &v, centroid))?;
            let new = ws.facets.len() as u32;
            let gi = f.nb[slot] as usize;
            let back = ws.facets[gi].nb.iter().position(|&y| y == fi)?;
            ws.facets[gi].nb[back] = new;
            let mut nb = [UNLINKED; 6];
            nb[slot] = gi as u32;
            ws.facets.push(Facet { v, nb, n, b, seen_by: 0, side: 0.0 });
            for k in (0..6).filter(|&k| k != slot) {
                let key = u64::from(face_key(&v, k, slot));
                ws.keys.push(key << 40 | u64::from(new) << 8 | k as u64);
            }
        }
    }
    // Each 4-face of the horizon (with p) is shared by exactly two new facets: pair them
    // through a small open-addressing table (0 = empty: entries hold a facet index >= 7).
    let size = (4 * ws.keys.len()).next_power_of_two();
    ws.table.clear();
    ws.table.resize(size, 0);
    let mut open = 0usize;
    for &entry in &ws.keys {
        let key = entry >> 40;
        let mut h = (key.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 40) as usize & (size - 1);
        loop {
            let slot = ws.table[h];
            if slot == 0 {
                ws.table[h] = entry;
                open += 1;
                break;
            }
            if slot >> 40 == key && slot & PAIRED == 0 {
                let (fa, sa) = ((slot >> 8) as u32 as usize, (slot & 0x7f) as usize);
                let (fb, sb) = ((entry >> 8) as u32 as usize, (entry & 0x7f) as usize);
                ws.facets[fa].nb[sa] = fb as u32;
                ws.facets[fb].nb[sb] = fa as u32;
                ws.table[h] = slot | PAIRED;
                open -= 1;
                break;
            }
            if slot >> 40 == key {
                return None; // a third facet on one 4-face: the horizon is broken
            }
            h = (h + 1) & (size - 1);
        }
    }
    if open != 0 {
        return None;
    }
    let facets = &ws.facets;
    ws.alive.retain(|&f| !seen(&facets[f as usize]));
    ws.alive.extend(first_new..ws.facets.len() as u32);
    Some(())
}

/// The hyperplane through the ridge shared by `f` (seen, side `a > 0`) and `g` (unseen,
/// side `−c <= 0`) and the new point: normal `∝ c·n_f + a·n_g`. `None` when it is not
/// accurate on the new facet's vertices `v` (cancellation at a very sharp ridge).
fn rotated(
    q: &[Wrench],
    v: &[u8; 6],
    f: &Facet,
    g: &Facet,
    a: f64,
    c: f64,
) -> Option<(Wrench, f64)> {
    let mut n: Wrench = std::array::from_fn(|i| c * f.n[i] + a * g.n[i]);
    let len = norm(&n);
    // NaN fails this too.
    let well_conditioned = len > 1e-3 * (a + c);
    if !well_conditioned {
        return None;
    }
    for x in &mut n {
        *x /= len;
    }
    accurate(q, v, (n, (c * f.b + a * g.b) / len))
}

/// Outward facet planes of the simplex `q[simplex]` from its barycentric coordinates
/// (`λ = D⁻¹ (x − x0)`, `D` the edge vectors from `x0`): facet `j` is `λ_j = 0`, facet 0 is
/// `Σ λ = 1`. `None` if `D` is singular.
fn simplex_planes(q: &[Wrench], simplex: &[usize; 7]) -> Option<[(Wrench, f64); 7]> {
    let x0 = q[simplex[0]];
    let d = nalgebra::Matrix6::from_fn(|r, c| q[simplex[c + 1]][r] - x0[r]);
    let inv = d.try_inverse()?;
    let unit = |n: Wrench, b: f64| {
        let len = norm(&n);
        (n.map(|x| x / len), b / len)
    };
    let mut planes = [([0.0; 6], 0.0); 7];
    let mut sum = [0.0; 6];
    for (j, plane) in planes.iter_mut().enumerate().skip(1) {
        // λ_j >= 0 inside: outward normal −row_j, through x0.
        let row: Wrench = std::array::from_fn(|c| inv[(j - 1, c)]);
        axpy(&mut sum, 1.0, &row);
        let n = row.map(|x| -x);
        *plane = unit(n, dot(&n, &x0));
    }
    planes[0] = unit(sum, 1.0 + dot(&sum, &x0));
    Some(planes)
}

/// `plane` if it passes within `1e-13` of every vertex of `v`.
fn accurate(q: &[Wrench], v: &[u8; 6], (n, b): (Wrench, f64)) -> Option<(Wrench, f64)> {
    let worst = v.iter().map(|&i| (dot(&n, &q[usize::from(i)]) - b).abs()).fold(0.0, f64::max);
    (worst <= 1e-13).then_some((n, b))
}

/// The 4 vertices of `v` other than slots `a` and `b`, sorted and packed 6 bits each.
fn face_key(v: &[u8; 6], a: usize, b: usize) -> u32 {
    let mut f = [0u8; 4];
    let mut n = 0;
    for (k, &x) in v.iter().enumerate() {
        if k != a && k != b {
            f[n] = x;
            n += 1;
        }
    }
    f.sort_unstable();
    f.iter().fold(0, |acc, &x| acc << 6 | u32::from(x))
}

/// Outward unit normal and offset of the hyperplane through `q[v]`, oriented so `centroid`
/// is strictly below; `None` when the points are (nearly) dependent or the centroid is
/// (nearly) on the hyperplane.
fn plane(q: &[Wrench], v: &[u8; 6], centroid: &Wrench) -> Option<(Wrench, f64)> {
    let x0 = q[usize::from(v[0])];
    let mut basis = [[0.0; 6]; 5];
    for k in 0..5 {
        let mut d = sub(&q[usize::from(v[k + 1])], &x0);
        for _ in 0..2 {
            for b in &basis[..k] {
                let h = dot(b, &d);
                axpy(&mut d, -h, b);
            }
        }
        let r = norm(&d);
        if r <= TOL_DEP {
            return None;
        }
        basis[k] = d.map(|x| x / r);
    }
    // Complement: project out the basis from the axis it covers least.
    let mut axis = 0;
    let mut least = f64::INFINITY;
    for c in 0..6 {
        let w: f64 = basis.iter().map(|b| b[c] * b[c]).sum();
        if w < least {
            least = w;
            axis = c;
        }
    }
    let mut n = [0.0; 6];
    n[axis] = 1.0;
    for _ in 0..2 {
        for b in &basis {
            let h = dot(b, &n);
            axpy(&mut n, -h, b);
        }
    }
    let len = norm(&n);
    let n = n.map(|x| x / len);
    let b = v.iter().map(|&i| dot(&n, &q[usize::from(i)])).sum::<f64>() / 6.0;
    let s = dot(&n, centroid) - b;
    if s.abs() <= DANGER {
        return None;
    }
    Some(if s > 0.0 { (n.map(|x| -x), -b) } else { (n, b) })
}
