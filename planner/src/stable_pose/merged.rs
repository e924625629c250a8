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

/// A planar facet of the hull; its triangles and boundary edges are ranges into
/// [`Facets`].
pub(crate) struct Facet {
    /// Range of its hull triangle ids (ascending) in [`Facets::triangles`].
    pub(crate) triangles: (u32, u32),
    /// Outward unit normal (zero for a degenerate facet).
    pub(crate) normal: Vec3,
    /// Plane offset `normal · x` of the facet.
    pub(crate) offset: f64,
    /// Sum of the triangle priors.
    pub(crate) prior: f64,
    /// Range of its boundary edges in [`Facets::boundary`].
    pub(crate) boundary: (u32, u32),
}

/// The hull's planar facets, with flat storage for their triangles and boundaries.
pub(crate) struct Facets {
    /// Facets, in order of their largest triangle (largest first).
    pub(crate) list: Vec<Facet>,
    /// Hull triangle ids, facet by facet.
    pub(crate) triangles: Vec<u32>,
    /// Boundary edges `(a, b, facet across)`, counter-clockwise seen from outside.
    pub(crate) boundary: Vec<(Point3, Point3, u32)>,
}

impl Facets {
    /// Hull triangle ids of facet `f`.
    pub(crate) fn triangles_of(&self, f: usize) -> &[u32] {
        let (a, b) = self.list[f].triangles;
        &self.triangles[a as usize..b as usize]
    }

    /// Boundary edges of facet `f`.
    pub(crate) fn boundary_of(&self, f: usize) -> &[(Point3, Point3, u32)] {
        let (a, b) = self.list[f].boundary;
        &self.boundary[a as usize..b as usize]
    }
}

/// Groups the hull triangles into planar facets (step 1).
pub(crate) fn facets(ctx: &Context) -> Facets {
    let n = ctx.hull.triangles.len();
    let nbr = neighbours(ctx.hull);
    let r = ctx.radius.max(f64::MIN_POSITIVE);
    let corners: Vec<[Point3; 3]> = (0..n).map(|t| ctx.corners(t)).collect();
    let cross: Vec<Vec3> = corners.iter().map(|[a, b, c]| (b - a).cross(&(c - a))).collect();
    let area2: Vec<f64> = cross.iter().map(|c| c.norm()).collect();
    let unit: Vec<Vec3> = cross
        .iter()
        .zip(&area2)
        .map(|(c, &l)| if l > 0.0 { c / l } else { Vec3::zeros() })
        .collect();
    let mut order: Vec<u32> = (0..n as u32).collect();
    order
        .sort_unstable_by(|&a, &b| area2[b as usize].total_cmp(&area2[a as usize]).then(a.cmp(&b)));
    const FREE: u32 = u32::MAX;
    let mut facet_of = vec![FREE; n];
    let mut triangles: Vec<u32> = Vec::with_capacity(n);
    let mut ranges: Vec<(u32, u32)> = Vec::new();
    for &seed in &order {
        let seed = seed as usize;
        if facet_of[seed] != FREE {
            continue;
        }
        let f = ranges.len() as u32;
        let ns = unit[seed];
        let ds = ns.dot(&corners[seed][0].coords);
        facet_of[seed] = f;
        let start = triangles.len();
        triangles.push(seed as u32);
        // Breadth-first over the growing member list itself.
        let mut next = start;
        while next < triangles.len() {
            let u = triangles[next] as usize;
            next += 1;
            for &v in &nbr[u] {
                let v = v as usize;
                if v >= n || facet_of[v] != FREE {
                    continue;
                }
                let nv = unit[v];
                let aligned = nv.dot(&ns) > 0.0
                    && nv.cross(&ns).norm() <= COPLANAR_ANGLE
                    && (nv.dot(&corners[v][0].coords) - ds).abs() <= COPLANAR_ANGLE * r;
                let sliver = !aligned
                    && nv.dot(&ns) >= 0.0
                    && ns != Vec3::zeros()
                    && corners[v]
                        .iter()
                        .all(|p| (ns.dot(&p.coords) - ds).abs() <= SLIVER_DISTANCE * r);
                if aligned || sliver {
                    facet_of[v] = f;
                    triangles.push(v as u32);
                }
            }
        }
        triangles[start..].sort_unstable();
        ranges.push((start as u32, triangles.len() as u32));
    }
    let mut boundary = Vec::new();
    let list = ranges
        .iter()
        .enumerate()
        .map(|(f, &(a, b))| {
            let members = &triangles[a as usize..b as usize];
            let mut area_vec = Vec3::zeros();
            let mut prior = 0.0;
            let edge_start = boundary.len() as u32;
            for &t in members {
                let t = t as usize;
                let c = &corners[t];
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
            let weight: f64 = members.iter().map(|&t| area2[t as usize]).sum();
            let offset = if weight > 0.0 {
                members
                    .iter()
                    .map(|&t| {
                        let c = &corners[t as usize];
                        area2[t as usize]
                            * normal.dot(&((c[0].coords + c[1].coords + c[2].coords) / 3.0))
                    })
                    .sum::<f64>()
                    / weight
            } else {
                normal.dot(&corners[members[0] as usize][0].coords)
            };
            Facet {
                triangles: (a, b),
                normal,
                offset,
                prior,
                boundary: (edge_start, boundary.len() as u32),
            }
        })
        .collect();
    Facets { list, triangles, boundary }
}

/// The facet `f` topples onto, or `None` if it is a sink (step 2).
fn child(ctx: &Context, facets: &Facets, i: usize) -> Option<u32> {
    let f = &facets.list[i];
    let boundary = facets.boundary_of(i);
    if f.normal == Vec3::zeros() {
        return boundary.first().map(|e| e.2);
    }
    let eps = EDGE_TOLERANCE * ctx.radius;
    let n = f.normal;
    let x = ctx.com - n * (n.dot(&ctx.com.coords) - f.offset);
    // Per boundary edge: distance to the segment, and how far outside its line x is.
    let measure = |&(a, b, across): &(Point3, Point3, u32)| {
        let ab = b - a;
        let len = ab.norm();
        let inner = if len > 0.0 { ab.cross(&(x - a)).dot(&n) / len } else { 0.0 };
        let t = if len > 0.0 { ((x - a).dot(&ab) / (len * len)).clamp(0.0, 1.0) } else { 0.0 };
        ((x - (a + ab * t)).norm(), -inner, across)
    };
    let mut inside = true;
    let mut nearest = f64::INFINITY;
    for (seg, outside, _) in boundary.iter().map(measure) {
        inside &= outside <= eps;
        nearest = nearest.min(seg);
    }
    if inside {
        return None;
    }
    let mut best: Option<(f64, u32)> = None; // (outside distance, facet across)
    for (seg, outside, across) in boundary.iter().map(measure) {
        if seg <= nearest + eps && best.is_none_or(|b| outside > b.0) {
            best = Some((outside, across));
        }
    }
    best.map(|b| b.1)
}

/// For each facet, the sink its chain ends in (cycles broken at their lowest facet).
fn sinks(ctx: &Context, facets: &Facets) -> Vec<u32> {
    let n = facets.list.len();
    let mut children: Vec<Option<u32>> = (0..n).map(|i| child(ctx, facets, i)).collect();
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
                let height =
                    |f: usize| facets.list[f].offset - facets.list[f].normal.dot(&ctx.com.coords);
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
    let mut prob = vec![0.0; facets.list.len()];
    for (f, facet) in facets.list.iter().enumerate() {
        prob[terminal[f] as usize] += facet.prior;
    }
    // Candidates (sinks), most probable first.
    let mut cands: Vec<(u32, f64, Vec3)> = (0..facets.list.len())
        .filter(|&f| terminal[f] == f as u32)
        .map(|f| (f as u32, prob[f], -facets.list[f].normal))
        .collect();
    cands.sort_unstable_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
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
            let tris = facets.triangles_of(cands[seed].0 as usize).to_vec();
            set.poses.push(ctx.pose(p, cands[seed].2, tris));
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
