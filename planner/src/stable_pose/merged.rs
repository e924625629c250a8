//! Our default stable-pose profile: toppling on merged hull facets, then clustering of
//! nearby resting poses.
//!
//! 1. **Facets.** Hull triangles are grouped into planar facets by growing each facet from its
//!    largest unassigned triangle across shared edges. A neighbour joins when its normal is
//!    within [`COPLANAR_ANGLE`] (1e-6 rad) of the seed's and its plane offset within
//!    `1e-6·R` (R = largest COM–vertex distance), or when all its corners lie within
//!    `1e-9·R` of the seed plane (thin slivers, whose computed normal is unreliable). The
//!    seed plane is fixed, so slowly curving surfaces do not chain into one facet.
//! 2. **Toppling.** Prior of a facet = sum of its triangles' solid angles / 4π. The COM is
//!    projected on the facet plane; inside the facet polygon (within `1e-10·R`) the facet is
//!    a sink, otherwise the object topples across the boundary edge nearest to the
//!    projection; when several are equally near (within `1e-10·R`, i.e. the nearest point is a
//!    polygon corner) the one whose line the projection is farthest outside of wins (the
//!    bisector of the corner's normal cone). Toppling across an edge whose line separates
//!    the projection always lowers the COM, so chains end; if rounding ever closes a cycle,
//!    its lowest facet (COM nearest its plane) is made the sink instead of losing the mass
//!    as meshpy does.
//! 3. **Clustering.** Sinks, most probable first, each absorb every remaining sink whose up
//!    vector is within [`CLUSTER_ANGLE_DEG`] of theirs; the cluster keeps the seed's facet,
//!    rotation and translation and the summed probability. 9.5° keeps every member within
//!    the 10° crane-grasp tolerance of the seed, and avoids the exact 10°, 5°, 2°, 1° side
//!    spacings of common 36-, 72-, 180- and 360-segment tessellations (a neighbour exactly
//!    at the threshold would be merged or not by rounding). A sphere's facets are farther
//!    apart than that at coarse tessellations and hold < 0.2 % each at fine ones, so
//!    spheres still fall under the threshold: see step 4. A faceted cylinder's sides
//!    (1/N of ~93 % each) are merged in groups of up to 2·⌊9.5°/(360°/N)⌋ + 1.
//! 4. **Threshold.** Clusters with probability `> min_prob` are kept. If none is, the
//!    [`FALLBACK_POSES`] most probable are returned and `kept_below_threshold` is set, so a
//!    closed non-degenerate object always has poses.

use std::collections::BTreeMap;

use super::prior::triangle_prior;
use super::{Context, PoseSet, neighbours};
use crate::math::{Point3, Vec3};

/// Largest angle (radians) between the normals of triangles merged into one facet.
pub const COPLANAR_ANGLE: f64 = 1e-6;
/// Resting poses whose up vectors are within this angle (degrees) of a more probable pose
/// are merged into it.
pub const CLUSTER_ANGLE_DEG: f64 = 9.5;
/// Poses returned when every candidate is at or below the threshold.
pub const FALLBACK_POSES: usize = 6;

/// Relative distance tolerance of sliver merging (× R).
const SLIVER_DISTANCE: f64 = 1e-9;
/// Relative tolerance of the inside test and of nearest-edge ties (× R).
const EDGE_TOLERANCE: f64 = 1e-10;

/// A planar facet of the hull.
pub(crate) struct Facet {
    /// Hull triangle ids, ascending.
    pub(crate) triangles: Vec<u32>,
    /// Outward unit normal (zero for a degenerate facet).
    pub(crate) normal: Vec3,
    /// Plane offset `normal · x` of the facet.
    pub(crate) offset: f64,
    /// Sum of the triangle priors.
    pub(crate) prior: f64,
    /// Boundary edges, counter-clockwise seen from outside, with the facet across.
    pub(crate) boundary: Vec<(Point3, Point3, u32)>,
}

/// Groups the hull triangles into planar facets (step 1).
pub(crate) fn facets(ctx: &Context) -> Vec<Facet> {
    let n = ctx.hull.triangles.len();
    let nbr = neighbours(ctx.hull);
    let r = ctx.radius.max(f64::MIN_POSITIVE);
    let cross: Vec<Vec3> = (0..n)
        .map(|t| {
            let [a, b, c] = ctx.corners(t);
            (b - a).cross(&(c - a))
        })
        .collect();
    let unit: Vec<Vec3> =
        cross.iter().map(|c| if c.norm() > 0.0 { c.normalize() } else { Vec3::zeros() }).collect();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| cross[b].norm().total_cmp(&cross[a].norm()).then(a.cmp(&b)));
    const FREE: u32 = u32::MAX;
    let mut facet_of = vec![FREE; n];
    let mut groups: Vec<Vec<u32>> = Vec::new();
    let mut queue = Vec::new();
    for &seed in &order {
        if facet_of[seed] != FREE {
            continue;
        }
        let f = groups.len() as u32;
        let ns = unit[seed];
        let ds = ns.dot(&ctx.corners(seed)[0].coords);
        facet_of[seed] = f;
        let mut members = vec![seed as u32];
        queue.push(seed);
        while let Some(u) = queue.pop() {
            for &v in &nbr[u] {
                let v = v as usize;
                if v >= n || facet_of[v] != FREE {
                    continue;
                }
                let nv = unit[v];
                let corners = ctx.corners(v);
                let aligned = nv.dot(&ns) > 0.0
                    && nv.cross(&ns).norm() <= COPLANAR_ANGLE
                    && (nv.dot(&corners[0].coords) - ds).abs() <= COPLANAR_ANGLE * r;
                let sliver = nv.dot(&ns) >= 0.0
                    && ns != Vec3::zeros()
                    && corners
                        .iter()
                        .all(|p| (ns.dot(&p.coords) - ds).abs() <= SLIVER_DISTANCE * r);
                if aligned || sliver {
                    facet_of[v] = f;
                    members.push(v as u32);
                    queue.push(v);
                }
            }
        }
        members.sort_unstable();
        groups.push(members);
    }
    groups
        .into_iter()
        .enumerate()
        .map(|(f, triangles)| {
            let mut area_vec = Vec3::zeros();
            let mut prior = 0.0;
            let mut boundary = Vec::new();
            for &t in &triangles {
                let t = t as usize;
                let c = ctx.corners(t);
                area_vec += cross[t];
                prior += triangle_prior(&ctx.com, &c[0], &c[1], &c[2]);
                for k in 0..3 {
                    let v = nbr[t][k] as usize;
                    if v < n && facet_of[v] != f as u32 {
                        boundary.push((c[k], c[(k + 1) % 3], facet_of[v]));
                    }
                }
            }
            let normal = if area_vec.norm() > 0.0 { area_vec.normalize() } else { Vec3::zeros() };
            let weight: f64 = triangles.iter().map(|&t| cross[t as usize].norm()).sum();
            let offset = if weight > 0.0 {
                triangles
                    .iter()
                    .map(|&t| {
                        let c = ctx.corners(t as usize);
                        cross[t as usize].norm()
                            * normal.dot(&((c[0].coords + c[1].coords + c[2].coords) / 3.0))
                    })
                    .sum::<f64>()
                    / weight
            } else {
                normal.dot(&ctx.corners(triangles[0] as usize)[0].coords)
            };
            Facet { triangles, normal, offset, prior, boundary }
        })
        .collect()
}

/// The facet `f` topples onto, or `None` if it is a sink (step 2).
fn child(ctx: &Context, f: &Facet) -> Option<u32> {
    if f.normal == Vec3::zeros() {
        return f.boundary.first().map(|e| e.2);
    }
    let eps = EDGE_TOLERANCE * ctx.radius;
    let n = f.normal;
    let x = ctx.com - n * (n.dot(&ctx.com.coords) - f.offset);
    // Signed distance inside each boundary edge's line, and distance to the segment.
    let mut best: Option<(f64, f64, u32)> = None; // (segment distance, outside distance, facet)
    let mut inside = true;
    let mut nearest = f64::INFINITY;
    let measures: Vec<(f64, f64, u32)> = f
        .boundary
        .iter()
        .map(|&(a, b, across)| {
            let ab = b - a;
            let len = ab.norm();
            let inner = if len > 0.0 { ab.cross(&(x - a)).dot(&n) / len } else { 0.0 };
            let t = if len > 0.0 { ((x - a).dot(&ab) / (len * len)).clamp(0.0, 1.0) } else { 0.0 };
            let seg = (x - (a + ab * t)).norm();
            (seg, -inner, across)
        })
        .collect();
    for &(seg, outside, _) in &measures {
        if outside > eps {
            inside = false;
        }
        nearest = nearest.min(seg);
    }
    if inside {
        return None;
    }
    for &(seg, outside, across) in &measures {
        if seg <= nearest + eps && best.is_none_or(|b| outside > b.1) {
            best = Some((seg, outside, across));
        }
    }
    best.map(|b| b.2)
}

/// For each facet, the sink its chain ends in (cycles broken at their lowest facet).
fn sinks(ctx: &Context, facets: &[Facet]) -> Vec<u32> {
    let n = facets.len();
    let mut children: Vec<Option<u32>> = facets.iter().map(|f| child(ctx, f)).collect();
    const UNKNOWN: u32 = u32::MAX;
    let mut terminal = vec![UNKNOWN; n];
    let mut on_path = vec![false; n];
    let mut path: Vec<usize> = Vec::new();
    for start in 0..n {
        // Each retry removes one cycle edge, so this ends.
        loop {
            let mut c = start;
            let mut cycle_at = None;
            let end = loop {
                if terminal[c] != UNKNOWN {
                    break terminal[c];
                }
                if on_path[c] {
                    cycle_at = Some(c);
                    break UNKNOWN;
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
            for &p in &path {
                on_path[p] = false;
            }
            if let Some(c0) = cycle_at {
                let first = path.iter().position(|&p| p == c0).unwrap_or(0);
                let height = |f: usize| facets[f].offset - facets[f].normal.dot(&ctx.com.coords);
                let low = path[first..]
                    .iter()
                    .copied()
                    .min_by(|&a, &b| height(a).total_cmp(&height(b)).then(a.cmp(&b)))
                    .unwrap_or(c0);
                children[low] = None;
                path.clear();
                continue;
            }
            if children[c].is_none() && terminal[c] == UNKNOWN {
                terminal[c] = c as u32;
            }
            for &p in &path {
                terminal[p] = end;
            }
            path.clear();
            break;
        }
    }
    terminal
}

/// Merged-facet poses (steps 1-4).
pub(crate) fn poses(ctx: &Context, min_prob: f64) -> PoseSet {
    let facets = facets(ctx);
    let terminal = sinks(ctx, &facets);
    let mut prob: BTreeMap<u32, f64> = BTreeMap::new();
    for (f, facet) in facets.iter().enumerate() {
        *prob.entry(terminal[f]).or_insert(0.0) += facet.prior;
    }
    // Candidates, most probable first.
    let mut cands: Vec<(u32, f64, Vec3)> =
        prob.into_iter().map(|(f, p)| (f, p, -facets[f as usize].normal)).collect();
    cands.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let clusters = cluster(&cands);
    let mut set = PoseSet {
        poses: Vec::new(),
        candidates: clusters.len(),
        dropped_probability: 0.0,
        kept_below_threshold: false,
    };
    let mut keep: Vec<bool> = clusters.iter().map(|c| c.1 > min_prob).collect();
    if !keep.iter().any(|&k| k) && !clusters.is_empty() {
        let mut order: Vec<usize> = (0..clusters.len()).collect();
        order.sort_by(|&a, &b| clusters[b].1.total_cmp(&clusters[a].1).then(a.cmp(&b)));
        for &i in order.iter().take(FALLBACK_POSES) {
            keep[i] = true;
        }
        set.kept_below_threshold = true;
    }
    for (i, &(seed, p)) in clusters.iter().enumerate() {
        if keep[i] {
            let facet = &facets[cands[seed].0 as usize];
            set.poses.push(ctx.pose(p, cands[seed].2, facet.triangles.clone()));
        } else {
            set.dropped_probability += p;
        }
    }
    set
}

/// Leader clustering of candidates (sorted most probable first) by up-vector angle:
/// returns `(seed candidate index, summed probability)` per cluster.
fn cluster(cands: &[(u32, f64, Vec3)]) -> Vec<(usize, f64)> {
    let theta = CLUSTER_ANGLE_DEG.to_radians();
    let cos = theta.cos();
    let cell = 2.0 * (theta / 2.0).sin();
    let key = |u: &Vec3| {
        let k = |c: f64| (c / cell).floor() as i64;
        (k(u.x), k(u.y), k(u.z))
    };
    let mut grid: BTreeMap<(i64, i64, i64), Vec<usize>> = BTreeMap::new();
    for (i, c) in cands.iter().enumerate() {
        grid.entry(key(&c.2)).or_default().push(i);
    }
    let mut taken = vec![false; cands.len()];
    let mut out = Vec::new();
    let mut members = Vec::new();
    for seed in 0..cands.len() {
        if taken[seed] {
            continue;
        }
        let up = cands[seed].2;
        let (kx, ky, kz) = key(&up);
        members.clear();
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(cell) = grid.get(&(kx + dx, ky + dy, kz + dz)) {
                        members.extend(
                            cell.iter()
                                .copied()
                                .filter(|&i| !taken[i] && cands[i].2.dot(&up) >= cos),
                        );
                    }
                }
            }
        }
        if !members.contains(&seed) {
            members.push(seed);
        }
        members.sort_unstable();
        let mut p = 0.0;
        for &i in &members {
            taken[i] = true;
            p += cands[i].1;
        }
        out.push((seed, p));
    }
    out
}
