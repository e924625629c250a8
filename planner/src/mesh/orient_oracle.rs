//! The previous orientation, one breadth-first walk over all faces with each patch's sums
//! in walk order: kept as the oracle the parallel [`super::orient`] is tested against.

use rayon::prelude::*;

use super::containment::winding_number;
use super::orient::{
    FLAT_VOLUME, MAX_NESTING_PAIRS, MAX_WINDING_TRIANGLES, ON_SURFACE, Orientation,
};
use super::topology::EdgeStats;
use crate::math::Point3;

/// Per-patch facts gathered during the walk.
#[derive(Debug, Clone)]
struct Patch {
    /// Lowest face (the walk's seed).
    seed: u32,
    /// Faces in walk order: `order[start..end]`.
    start: usize,
    end: usize,
    closed: bool,
    lo: Point3,
    hi: Point3,
    volume: f64,
    /// Its volume is zero up to rounding (flat, or a face and its duplicate): it has no
    /// inside, so it keeps its seed face's winding and contains nothing.
    flat: bool,
}

/// One breadth-first walk over every face, seeds in face order.
pub(crate) struct OneWalk {
    /// Per face: its patch.
    pub(crate) patch_of: Vec<u32>,
    /// Per face: reverse it to agree with its patch's seed.
    pub(crate) parity: Vec<bool>,
    /// The faces in walk order.
    pub(crate) order: Vec<u32>,
    /// Per patch: its seed and its faces' range in `order`.
    pub(crate) seeds: Vec<(u32, usize, usize)>,
}

/// The walk of the previous orientation.
pub(crate) fn one_walk(stats: &EdgeStats) -> OneWalk {
    let n = stats.neighbours.len();
    // Breadth-first walk: parity[f] = f must be reversed to agree with its patch's seed.
    const NONE: u32 = u32::MAX;
    let mut patch_of = vec![NONE; n];
    let mut parity = vec![false; n];
    let mut order: Vec<u32> = Vec::with_capacity(n);
    let mut seeds = Vec::new();
    for seed in 0..n {
        if patch_of[seed] != NONE {
            continue;
        }
        let id = seeds.len() as u32; // <= n
        let start = order.len();
        patch_of[seed] = id;
        order.push(seed as u32);
        let mut head = start;
        while head < order.len() {
            let f = order[head] as usize;
            head += 1;
            for (g, same) in stats.neighbours[f].iter() {
                if patch_of[g as usize] == NONE {
                    patch_of[g as usize] = id;
                    parity[g as usize] = parity[f] ^ same;
                    order.push(g);
                }
            }
        }
        seeds.push((seed as u32, start, order.len()));
    }
    OneWalk { patch_of, parity, order, seeds }
}

/// Chooses a winding for every face (see the module doc).
pub(crate) fn orient_by_one_walk(
    positions: &[Point3],
    triangles: &[[u32; 3]],
    stats: &EdgeStats,
) -> Orientation {
    let n = triangles.len();
    let OneWalk { patch_of, parity, order, seeds } = one_walk(stats);
    let mut patches: Vec<Patch> = seeds
        .iter()
        .map(|&(seed, start, end)| {
            let lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
            Patch { seed, start, end, closed: true, lo, hi: -lo, volume: 0.0, flat: false }
        })
        .collect();

    let mut out = Orientation { patches: patches.len(), ..Default::default() };
    let mut conflicted = vec![false; patches.len()];
    for (f, g, same) in stats.pairs() {
        if same ^ parity[f as usize] ^ parity[g as usize] {
            out.conflicts += 1;
            conflicted[patch_of[f as usize] as usize] = true;
        }
    }
    // Each patch's bounds (in face order: the walk's order is not needed for them), then
    // every face's volume term about its patch's centre (in parallel), then each patch's
    // sums in walk order, so the sums round exactly as one walk over the faces would.
    for (f, t) in triangles.iter().enumerate() {
        let patch = &mut patches[patch_of[f] as usize];
        for &v in t {
            patch.lo = patch.lo.inf(&positions[v as usize]);
            patch.hi = patch.hi.sup(&positions[v as usize]);
        }
    }
    let terms: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|f| {
            let patch = &patches[patch_of[f] as usize];
            let r = nalgebra::center(&patch.lo, &patch.hi);
            let [a, b, c] = triangles[f].map(|i| positions[i as usize] - r);
            a.dot(&b.cross(&c))
        })
        .collect();
    for (k, patch) in patches.iter_mut().enumerate() {
        let faces = &order[patch.start..patch.end];
        patch.closed = !conflicted[k] && faces.iter().all(|&f| !stats.touches_defect[f as usize]);
        let (mut volume, mut scale) = (0.0, 0.0);
        for &f in faces {
            let v = terms[f as usize];
            volume += if parity[f as usize] { -v } else { v };
            scale += v.abs();
        }
        patch.volume = volume / 6.0;
        patch.flat = volume.abs() <= FLAT_VOLUME * scale;
    }

    let depth = nesting_depths(positions, triangles, &patches, &order, &parity, &mut out);
    out.flip = vec![false; n];
    for (k, patch) in patches.iter().enumerate() {
        let want_positive = depth[k] & 1 == 0;
        if !want_positive && patch.closed {
            out.cavities += 1;
        }
        // A flat patch's volume sign is rounding noise, which changes with the corner order.
        let turn = if patch.flat {
            false
        } else if want_positive {
            patch.volume < 0.0
        } else {
            patch.volume > 0.0
        };
        let faces = &order[patch.start..patch.end];
        let mut changed = 0usize;
        for &f in faces {
            let flip = parity[f as usize] ^ turn;
            out.flip[f as usize] = flip;
            changed += flip as usize;
        }
        if 2 * changed > faces.len() {
            out.inside_out_patches += 1;
            out.reoriented += faces.len() - changed;
        } else {
            out.reoriented += changed;
        }
    }
    out
}

/// For each patch, how many closed patches contain it (by the winding number at the first
/// vertex of its seed face).
fn nesting_depths(
    positions: &[Point3],
    triangles: &[[u32; 3]],
    patches: &[Patch],
    order: &[u32],
    parity: &[bool],
    out: &mut Orientation,
) -> Vec<usize> {
    let mut depth = vec![0usize; patches.len()];
    // A flat closed patch has no inside: the winding number about it is rounding noise.
    let closed: Vec<usize> =
        (0..patches.len()).filter(|&k| patches[k].closed && !patches[k].flat).collect();
    if closed.is_empty() || patches.len() < 2 {
        return depth;
    }
    if patches.len().saturating_mul(closed.len()) > MAX_NESTING_PAIRS {
        out.nesting_skipped = true;
        return depth;
    }
    let mut budget = MAX_WINDING_TRIANGLES;
    for (k, p) in patches.iter().enumerate() {
        let point = positions[triangles[p.seed as usize][0] as usize];
        for &q in &closed {
            let qp = &patches[q];
            let inside_box = (0..3).all(|i| qp.lo[i] <= point[i] && point[i] <= qp.hi[i]);
            if q == k || !inside_box {
                continue;
            }
            let faces = &order[qp.start..qp.end];
            if faces.len() > budget {
                out.nesting_skipped = true;
                return depth;
            }
            budget -= faces.len();
            let w = winding_number(&point, positions, triangles, faces, |f| parity[f as usize]);
            // A point on the closed patch's surface has |w| = 1/2 up to rounding: that is
            // not inside, whatever the rounding says.
            if w.abs() > 0.5 + ON_SURFACE {
                depth[k] += 1;
            }
        }
    }
    depth
}
