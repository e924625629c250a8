//! meshpy's stable-pose algorithm as DNaaS ran it (reference §3.2), one candidate per hull
//! triangle:
//!
//! 1. prior of each triangle = solid angle at the COM / 4π;
//! 2. a triangle whose plane projection of the COM is outside it (barycentric test,
//!    inclusive) topples to the triangle across its nearest edge: point–segment distances
//!    (foot clamped by an axis-aligned box test), every edge within 1e-6 of the minimum is a
//!    candidate, and two candidates are split by the mid-vector rule;
//! 3. each triangle's prior flows down the child links to a sink (a chain that revisits a
//!    triangle is lost, as in meshpy, whose cycle members end with probability 0);
//! 4. sinks with probability `> min_prob` are kept, not renormalised.
//!
//! The arithmetic follows meshpy's expression order. Differences from DNaaS come only from
//! the hull: our triangulation of coplanar faces and our solid-angle formula (see
//! [`super::prior`]).

use super::prior::triangle_prior;
use super::{Context, PoseSet, neighbours};
use crate::math::{Point3, Vec3};

/// meshpy's absolute tie tolerance on edge distances (metres).
const TIE: f64 = 1e-6;

/// meshpy `_proj_point_to_plane`.
fn project(t: &[Point3; 3], p: &Point3) -> Point3 {
    let n = (t[2] - t[0]).cross(&(t[1] - t[0]));
    let n = n / n.norm();
    let dist = n.dot(&(p - t[0]));
    p - n * dist
}

/// meshpy `_point_in_tri` (barycentric, inclusive).
fn in_triangle(t: &[Point3; 3], p: &Point3) -> bool {
    let v0 = t[2] - t[0];
    let v1 = t[1] - t[0];
    let v2 = p - t[0];
    let dot00 = v0.dot(&v0);
    let dot01 = v0.dot(&v1);
    let dot02 = v0.dot(&v2);
    let dot11 = v1.dot(&v1);
    let dot12 = v1.dot(&v2);
    let inv = 1.0 / (dot00 * dot11 - dot01 * dot01);
    let u = (dot11 * dot02 - dot01 * dot12) * inv;
    let v = (dot00 * dot12 - dot01 * dot02) * inv;
    u >= 0.0 && v >= 0.0 && u + v <= 1.0
}

/// meshpy `_Segment.dist_to_point`: foot of the perpendicular if inside the segment's
/// axis-aligned box, else the nearer endpoint.
fn segment_distance(p1: &Point3, p2: &Point3, p: &Point3) -> f64 {
    let ap = p - p1;
    let ab = p2 - p1;
    let foot = p1 + ab * (ap.dot(&ab) / ab.dot(&ab));
    let inside = (0..3).all(|k| foot[k] >= p1[k].min(p2[k]) && foot[k] <= p1[k].max(p2[k]));
    if inside { (p - foot).norm() } else { (p - p1).norm().min((p - p2).norm()) }
}

/// numpy `allclose(a, b)` (rtol 1e-5, atol 1e-8).
fn allclose(a: &Point3, b: &Point3) -> bool {
    (0..3).all(|k| (a[k] - b[k]).abs() <= 1e-8 + 1e-5 * b[k].abs())
}

/// meshpy `_closer_segment`: which of two segments sharing an endpoint is on the query's
/// side of their mid-vector. Segments are `(p1, p2)`; returns `true` for the first.
fn first_is_closer(x: &Point3, s1: (&Point3, &Point3), s2: (&Point3, &Point3)) -> bool {
    let (p, l1, l2): (Point3, Vec3, Vec3) = if allclose(s1.0, s2.0) {
        (*s1.0, s1.1 - s1.0, s2.1 - s1.0)
    } else if allclose(s1.1, s2.0) {
        (*s1.1, s1.0 - s1.1, s2.1 - s1.1)
    } else if allclose(s1.0, s2.1) {
        (*s1.0, s1.1 - s1.0, s2.0 - s1.0)
    } else {
        (*s1.1, s1.0 - s1.1, s2.0 - s1.1)
    };
    let v = x - p;
    let mid = (l1 + l2) * 0.5;
    let mm = mid.dot(&mid);
    if mm == 0.0 {
        // meshpy raises "Illegal triangle"; keep the first.
        return true;
    }
    let r = v - mid * (mid.dot(&v) / mm);
    r.dot(&l1) > r.dot(&l2)
}

/// The child of triangle `t` (the triangle it topples onto), or `None` for a sink.
fn child(ctx: &Context, t: usize, nbr: &[[u32; 3]]) -> Option<u32> {
    let c = ctx.corners(t);
    let x = project(&c, &ctx.com);
    if in_triangle(&c, &x) {
        return None;
    }
    // meshpy's segment order: (v0, v1), (v0, v2), (v1, v2); edge slot k is corner k -> k+1.
    let segs: [(usize, usize, usize); 3] = [(0, 1, 0), (0, 2, 2), (1, 2, 1)];
    let d = segs.map(|(a, b, _)| segment_distance(&c[a], &c[b], &x));
    let min = d.iter().copied().fold(f64::INFINITY, f64::min);
    let cands: Vec<usize> = (0..3).filter(|&i| min + TIE >= d[i]).collect();
    let pick = match cands.as_slice() {
        [only] => *only,
        [i, j, ..] => {
            let (a, b) = ((segs[*i].0, segs[*i].1), (segs[*j].0, segs[*j].1));
            if first_is_closer(&x, (&c[a.0], &c[a.1]), (&c[b.0], &c[b.1])) { *i } else { *j }
        }
        [] => return None, // ok: unreachable for finite distances (the minimum is a candidate)
    };
    let n = nbr[t][segs[pick].2];
    (n != u32::MAX).then_some(n)
}

/// Per hull triangle: its prior, and its resting probability if it is a sink (`None` if it
/// topples).
pub(crate) fn sink_probabilities(ctx: &Context) -> (Vec<f64>, Vec<Option<f64>>) {
    let n = ctx.hull.triangles.len();
    let nbr = neighbours(ctx.hull);
    let prior: Vec<f64> = (0..n)
        .map(|t| {
            let [a, b, c] = ctx.corners(t);
            triangle_prior(&ctx.com, &a, &b, &c)
        })
        .collect();
    let children: Vec<Option<u32>> = (0..n).map(|t| child(ctx, t, &nbr)).collect();
    // terminal[t]: the sink t's chain ends in, or LOST for chains that cycle.
    const UNKNOWN: u32 = u32::MAX;
    const LOST: u32 = u32::MAX - 1;
    let mut terminal = vec![UNKNOWN; n];
    let mut on_path = vec![false; n];
    let mut path = Vec::new();
    for start in 0..n {
        let mut c = start;
        let end = loop {
            if terminal[c] != UNKNOWN {
                break terminal[c];
            }
            if on_path[c] {
                break LOST;
            }
            match children[c] {
                None => break c as u32,
                Some(next) => {
                    on_path[c] = true;
                    path.push(c);
                    c = next as usize;
                }
            }
        };
        if children[c].is_none() && terminal[c] == UNKNOWN {
            terminal[c] = c as u32;
        }
        for &p in &path {
            terminal[p] = end;
            on_path[p] = false;
        }
        path.clear();
    }
    let mut prob: Vec<Option<f64>> =
        children.iter().map(|c| if c.is_none() { Some(0.0) } else { None }).collect();
    for t in 0..n {
        let s = terminal[t];
        if s != LOST
            && s != UNKNOWN
            && let Some(p) = prob[s as usize].as_mut()
        {
            *p += prior[t];
        }
    }
    (prior, prob)
}

/// Per-triangle poses with probability `> min_prob`.
pub(crate) fn poses(ctx: &Context, min_prob: f64) -> PoseSet {
    let (_, prob) = sink_probabilities(ctx);
    let mut set = PoseSet {
        poses: Vec::new(),
        candidates: 0,
        dropped_probability: 0.0,
        kept_below_threshold: false,
    };
    for (t, p) in prob.iter().enumerate() {
        let Some(p) = *p else { continue };
        set.candidates += 1;
        if p > min_prob {
            let [a, b, c] = ctx.corners(t);
            let up = -(b - a).cross(&(c - a)).normalize();
            set.poses.push(ctx.pose(p, up, vec![t as u32]));
        } else {
            set.dropped_probability += p;
        }
    }
    set
}
