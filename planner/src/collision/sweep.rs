//! The exact narrow phase: which approach offsets `s` put a gripper part in contact with one
//! object triangle.
//!
//! Every part is a prism `P × [−h, h]` (convex polygon `P` in the grasp frame's `(x, y)`
//! plane), and backing off by `s` along the approach translates it by `−s·x̂`. A triangle `T`
//! meets the part at offset `s` iff the projection `Q` onto `(x, y)` of `T ∩ {|z| ≤ h}` meets
//! `P − s·x̂`. Two convex polygons meet iff no edge normal of either separates them; each
//! such axis `n` keeps the `s` with `pmin − s·n_x ≤ qmax` and `qmin ≤ pmax − s·n_x`, so the
//! offsets in contact form one closed interval, computed exactly (no sampling). Touching
//! counts as contact. The swept check asks whether that interval meets `[0, D]`, the
//! discrete (DNaaS) check whether it contains one of the offsets `k·step`.

use crate::gripper::GripperPart;

/// A part's cross-section with its outward edge normals and its projections on them.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Profile {
    pts: [[f64; 2]; 4],
    normals: [[f64; 2]; 4],
    /// `[min, max]` of the profile projected on each of its own normals.
    spans: [[f64; 2]; 4],
    /// `[xmin, xmax, ymin, ymax]`.
    pub(crate) bounds: [f64; 4],
}

impl Profile {
    pub(crate) fn new(part: &GripperPart) -> Profile {
        let pts = part.profile;
        let mut normals = [[0.0; 2]; 4];
        let mut spans = [[0.0; 2]; 4];
        for i in 0..4 {
            let (a, b) = (pts[i], pts[(i + 1) % 4]);
            // Counter-clockwise polygon: the outward normal is the edge turned clockwise.
            let n = [b[1] - a[1], a[0] - b[0]];
            normals[i] = n;
            spans[i] = project(&pts, n);
        }
        let mut bounds = [f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY];
        for p in &pts {
            bounds[0] = bounds[0].min(p[0]);
            bounds[1] = bounds[1].max(p[0]);
            bounds[2] = bounds[2].min(p[1]);
            bounds[3] = bounds[3].max(p[1]);
        }
        Profile { pts, normals, spans, bounds }
    }

    /// The cross-section corners `(x, y)`.
    pub(crate) fn corners(&self) -> &[[f64; 2]; 4] {
        &self.pts
    }

    /// The closed interval of offsets `s` at which `P − s·x̂` meets `q`, or `None`.
    pub(crate) fn contact_offsets(&self, q: &Section) -> Option<(f64, f64)> {
        let q = q.points();
        let mut lo = f64::NEG_INFINITY;
        let mut hi = f64::INFINITY;
        for i in 0..4 {
            let [qmin, qmax] = project(q, self.normals[i]);
            clamp_axis(self.normals[i][0], self.spans[i], [qmin, qmax], &mut lo, &mut hi)?;
        }
        let k = q.len();
        if k >= 2 {
            let edges = if k == 2 { 1 } else { k };
            for i in 0..edges {
                let (a, b) = (q[i], q[(i + 1) % k]);
                let n = [b[1] - a[1], a[0] - b[0]];
                let qs = project(q, n);
                let ps = project(&self.pts, n);
                clamp_axis(n[0], ps, qs, &mut lo, &mut hi)?;
            }
        }
        (lo <= hi).then_some((lo, hi))
    }
}

/// Narrows `[lo, hi]` to the offsets not separated along one axis with x-component `nx`,
/// where the unshifted profile spans `p` and the section spans `q`. `None` when empty.
#[inline]
fn clamp_axis(nx: f64, p: [f64; 2], q: [f64; 2], lo: &mut f64, hi: &mut f64) -> Option<()> {
    // Contact along the axis: p[0] − s·nx ≤ q[1]  and  q[0] ≤ p[1] − s·nx.
    let (a, b) = (p[0] - q[1], p[1] - q[0]); // a ≤ s·nx ≤ b
    if nx > 0.0 {
        *lo = lo.max(a / nx);
        *hi = hi.min(b / nx);
    } else if nx < 0.0 {
        *lo = lo.max(b / nx);
        *hi = hi.min(a / nx);
    } else if a > 0.0 || b < 0.0 {
        return None;
    }
    (*lo <= *hi).then_some(())
}

#[inline]
fn project(pts: &[[f64; 2]], n: [f64; 2]) -> [f64; 2] {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for p in pts {
        let d = p[0] * n[0] + p[1] * n[1];
        lo = lo.min(d);
        hi = hi.max(d);
    }
    [lo, hi]
}

/// Corner capacity of a clipped section: 5 for a triangle cut by two planes, with room for
/// the repeated corners a vertex lying exactly on a plane produces.
const CAP: usize = 8;

/// The projection onto `(x, y)` of a triangle clipped to the slab `|z| ≤ h` (at most 5
/// distinct corners, in order around the polygon; possibly degenerate).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Section {
    pts: [[f64; 2]; CAP],
    len: usize,
}

impl Section {
    /// Clips the grasp-frame triangle `tri` to `|z| ≤ h`; `None` when nothing is left.
    pub(crate) fn clip(tri: &[[f64; 3]; 3], h: f64) -> Option<Section> {
        let zs = [tri[0][2], tri[1][2], tri[2][2]];
        let zmin = zs[0].min(zs[1]).min(zs[2]);
        let zmax = zs[0].max(zs[1]).max(zs[2]);
        if zmin > h || zmax < -h {
            return None;
        }
        let mut out = Section { pts: [[0.0; 2]; CAP], len: 0 };
        if zmin >= -h && zmax <= h {
            for (i, p) in tri.iter().enumerate() {
                out.pts[i] = [p[0], p[1]];
            }
            out.len = 3;
            return Some(out);
        }
        // Sutherland-Hodgman against z ≤ h, then z ≥ −h.
        let mut a = [[0.0; 3]; CAP];
        let na = clip_plane(tri, &mut a, |p| h - p[2]);
        let mut b = [[0.0; 3]; CAP];
        let nb = clip_plane(&a[..na], &mut b, |p| p[2] + h);
        if nb == 0 {
            return None;
        }
        for (o, p) in out.pts.iter_mut().zip(&b[..nb]) {
            *o = [p[0], p[1]];
        }
        out.len = nb;
        Some(out)
    }

    pub(crate) fn points(&self) -> &[[f64; 2]] {
        &self.pts[..self.len]
    }

    /// `[xmin, xmax, ymin, ymax]`.
    pub(crate) fn bounds(&self) -> [f64; 4] {
        let mut b = [f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY];
        for p in self.points() {
            b[0] = b[0].min(p[0]);
            b[1] = b[1].max(p[0]);
            b[2] = b[2].min(p[1]);
            b[3] = b[3].max(p[1]);
        }
        b
    }
}

/// Keeps the part of the polygon `src` where `inside(p) >= 0`; writes it to `dst` and returns
/// its corner count (a convex polygon clipped by a plane gains at most one corner, plus
/// repeats where a corner lies on the plane).
fn clip_plane(
    src: &[[f64; 3]],
    dst: &mut [[f64; 3]; CAP],
    inside: impl Fn(&[f64; 3]) -> f64,
) -> usize {
    let mut n = 0;
    let k = src.len();
    for i in 0..k {
        let (p, q) = (src[i], src[(i + 1) % k]);
        let (dp, dq) = (inside(&p), inside(&q));
        if dp >= 0.0 && n < CAP {
            dst[n] = p;
            n += 1;
        }
        if (dp >= 0.0) != (dq >= 0.0) && n < CAP {
            let t = dp / (dp - dq);
            dst[n] = [p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]), p[2] + t * (q[2] - p[2])];
            n += 1;
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gripper::{GripperModel, GripperParams};
    use proptest::prelude::*;

    fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    }

    fn in_ccw_polygon(poly: &[[f64; 2]], x: [f64; 2]) -> bool {
        (0..poly.len()).all(|i| cross(poly[i], poly[(i + 1) % poly.len()], x) >= 0.0)
    }

    fn segments_cross(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
        let (d1, d2) = (cross(a, b, c), cross(a, b, d));
        let (d3, d4) = (cross(c, d, a), cross(c, d, b));
        d1 * d2 <= 0.0 && d3 * d4 <= 0.0 && (d1 != 0.0 || d2 != 0.0 || d3 != 0.0 || d4 != 0.0)
    }

    /// Independent oracle: two convex polygons (p counter-clockwise) overlap iff a corner of
    /// one lies in the other or two edges cross.
    fn overlap(p: &[[f64; 2]], q: &[[f64; 2]]) -> bool {
        if q.iter().any(|&x| in_ccw_polygon(p, x)) {
            return true;
        }
        let area: f64 = (0..q.len()).map(|i| cross([0.0, 0.0], q[i], q[(i + 1) % q.len()])).sum();
        let q_ccw: Vec<[f64; 2]> =
            if area >= 0.0 { q.to_vec() } else { q.iter().rev().cloned().collect() };
        if q.len() >= 3 && area.abs() > 1e-18 && p.iter().any(|&x| in_ccw_polygon(&q_ccw, x)) {
            return true;
        }
        (0..p.len()).any(|i| {
            (0..q.len())
                .any(|j| segments_cross(p[i], p[(i + 1) % p.len()], q[j], q[(j + 1) % q.len()]))
        })
    }

    #[test]
    fn slab_clip_keeps_the_middle() {
        let tri = [[0.0, 0.0, -1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]];
        let q = Section::clip(&tri, 0.5).unwrap();
        assert_eq!(q.points().len(), 4);
        for p in q.points() {
            assert!(p[0] + p[1] >= 0.25 - 1e-12 && p[0] + p[1] <= 0.75 + 1e-12, "{p:?}");
        }
        assert!(Section::clip(&[[0.0, 0.0, 2.0], [1.0, 0.0, 3.0], [0.0, 1.0, 1.1]], 1.0).is_none());
        // Touching the slab face counts.
        let q = Section::clip(&[[0.0, 0.0, 1.0], [1.0, 0.0, 2.0], [0.0, 1.0, 2.0]], 1.0).unwrap();
        assert!(!q.points().is_empty() && q.points().iter().all(|p| *p == [0.0, 0.0]));
    }

    #[test]
    fn palm_offsets_of_a_wall() {
        // A wall at x = −0.1 spanning the palm's y and z: the palm (x ∈ [−0.065, −0.04])
        // touches it for s ∈ [0.035, 0.06].
        let g = GripperModel::new(&GripperParams::default());
        let p = Profile::new(&g.parts()[2]);
        let tri = [[-0.1, -1.0, -1.0], [-0.1, 1.0, -1.0], [-0.1, 0.0, 1.0]];
        let q = Section::clip(&tri, 0.005).unwrap();
        let (lo, hi) = p.contact_offsets(&q).unwrap();
        assert!((lo - 0.035).abs() < 1e-12 && (hi - 0.06).abs() < 1e-12, "{lo} {hi}");
        // The same wall beside the palm (y > 0.054) is never touched.
        let tri = [[-0.1, 0.06, -1.0], [-0.1, 1.0, -1.0], [-0.1, 1.0, 1.0]];
        let q = Section::clip(&tri, 0.005).unwrap();
        assert!(p.contact_offsets(&q).is_none());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// The exact offset interval agrees with an independent polygon-overlap oracle at
        /// 81 sampled offsets (away from the interval ends, where rounding decides).
        #[test]
        fn interval_matches_the_overlap_oracle(
            c in proptest::array::uniform9(-0.08f64..0.03),
            part in 0usize..3,
        ) {
            let g = GripperModel::new(&GripperParams::default());
            let p = Profile::new(&g.parts()[part]);
            let h = g.half_height();
            let tri = [
                [c[0], c[1], c[2] * 0.2],
                [c[3], c[4], c[5] * 0.2],
                [c[6], c[7], c[8] * 0.2],
            ];
            let section = Section::clip(&tri, h);
            let interval = section.and_then(|q| p.contact_offsets(&q));
            for k in 0..=80 {
                let s = -0.1 + k as f64 * 0.0025;
                let shifted: Vec<[f64; 2]> =
                    g.parts()[part].profile.iter().map(|v| [v[0] - s, v[1]]).collect();
                let oracle = section.is_some_and(|q| overlap(&shifted, q.points()));
                match interval {
                    Some((lo, hi)) if (s - lo).abs() < 1e-9 || (s - hi).abs() < 1e-9 => {}
                    Some((lo, hi)) => prop_assert_eq!(oracle, lo <= s && s <= hi, "s = {}", s),
                    None => prop_assert!(!oracle, "oracle contact at s = {} missed", s),
                }
            }
        }
    }
}
