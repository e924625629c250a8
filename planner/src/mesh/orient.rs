//! Consistent winding. Faces are grouped into patches connected through manifold edges
//! (edges with exactly two faces; winding is never propagated across a boundary or a
//! non-manifold edge). Each patch is walked breadth-first from its lowest face index, every
//! face taking the winding that agrees with the face it was reached from. Then each patch as
//! a whole is turned so that it bounds its solid from outside: its signed volume (about its
//! own bounding-box centre, so an open patch's sign does not depend on where the origin is)
//! must be positive, or negative for the wall of a cavity, i.e. a patch lying inside an odd
//! number of other closed patches (winding-number test).
//!
//! A patch whose volume is zero up to rounding (flat, or a face and its duplicate) has no
//! inside: it keeps the winding of its seed face and contains no other patch. A patch whose
//! test point lies on a closed patch's surface is not inside it.
//!
//! The result is idempotent: running it on its own output flips nothing, because the walk
//! depends only on the undirected adjacency and face indices, and a patch is turned only when
//! its volume's sign is not rounding noise.

use rayon::prelude::*;

use super::containment::winding_number;
use super::topology::EdgeStats;
use crate::math::Point3;

/// A patch whose signed volume is below this fraction of the sum of its faces' volume terms
/// counts as flat: it keeps the winding of its seed face.
const FLAT_VOLUME: f64 = 1e-9;
/// A winding number within this of 1/2 means the point lies on the surface (not inside).
const ON_SURFACE: f64 = 1e-6;
/// More (patch, closed patch) pairs than this and cavities are not looked for.
const MAX_NESTING_PAIRS: usize = 4_000_000;
/// More triangle solid angles than this in total and cavities are not looked for further.
const MAX_WINDING_TRIANGLES: usize = 20_000_000;

/// What [`orient`] decided.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Orientation {
    /// Per face: reverse its winding.
    pub(crate) flip: Vec<bool>,
    /// Faces that disagreed with the majority winding of their patch.
    pub(crate) reoriented: usize,
    /// Patches whose majority winding was inward and which were turned inside out.
    pub(crate) inside_out_patches: usize,
    /// Manifold edges whose two faces still disagree (non-orientable surface).
    pub(crate) conflicts: usize,
    /// Patches (faces connected through manifold edges).
    pub(crate) patches: usize,
    /// Closed patches wound inward on purpose because they lie inside another (cavities).
    pub(crate) cavities: usize,
    /// Too many pieces to look for cavities: every patch was wound outward.
    pub(crate) nesting_skipped: bool,
}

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

/// Chooses a winding for every face (see the module doc).
pub(crate) fn orient(
    positions: &[Point3],
    triangles: &[[u32; 3]],
    stats: &EdgeStats,
) -> Orientation {
    let n = triangles.len();
    // Breadth-first walk: parity[f] = f must be reversed to agree with its patch's seed.
    const NONE: u32 = u32::MAX;
    let mut patch_of = vec![NONE; n];
    let mut parity = vec![false; n];
    let mut order: Vec<u32> = Vec::with_capacity(n);
    let mut patches: Vec<Patch> = Vec::new();
    for seed in 0..n {
        if patch_of[seed] != NONE {
            continue;
        }
        let id = patches.len() as u32; // <= n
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
        let lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let p = Patch {
            seed: seed as u32,
            start,
            end: order.len(),
            closed: true,
            lo,
            hi: -lo,
            volume: 0.0,
            flat: false,
        };
        patches.push(p);
    }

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::topology::edge_stats;
    use crate::shapes::cuboid;

    fn run(m: &crate::mesh::Mesh) -> Orientation {
        orient(&m.vertices, &m.faces, &edge_stats(&m.faces))
    }

    #[test]
    fn an_outward_box_is_left_alone() {
        let o = run(&cuboid(1.0, 2.0, 3.0));
        assert_eq!(o.flip, vec![false; 12]);
        assert_eq!((o.reoriented, o.inside_out_patches, o.conflicts, o.patches), (0, 0, 0, 1));
    }

    #[test]
    fn one_flipped_face_and_an_inward_box_are_fixed() {
        let mut m = cuboid(1.0, 2.0, 3.0);
        m.faces[5].swap(1, 2);
        let o = run(&m);
        assert_eq!(o.flip.iter().filter(|&&f| f).count(), 1);
        assert!(o.flip[5]);
        assert_eq!((o.reoriented, o.inside_out_patches), (1, 0));
        for f in &mut m.faces {
            f.swap(1, 2);
        }
        let o = run(&m);
        assert_eq!(o.flip.iter().filter(|&&f| f).count(), 11);
        assert_eq!((o.reoriented, o.inside_out_patches), (1, 1));
    }

    #[test]
    fn a_cavity_keeps_its_inward_winding() {
        let outer = cuboid(4.0, 4.0, 4.0);
        let inner = cuboid(1.0, 1.0, 1.0);
        let mut vertices = outer.vertices.clone();
        vertices.extend(&inner.vertices);
        let mut faces = outer.faces.clone();
        // Inner box wound inward (a cavity wall) and outer wound inward too.
        faces.iter_mut().for_each(|f| f.swap(1, 2));
        faces.extend(inner.faces.iter().map(|f| [f[0] + 8, f[1] + 8, f[2] + 8]));
        faces[12..].iter_mut().for_each(|f| f.swap(1, 2));
        let o = run(&crate::mesh::Mesh { vertices, faces });
        assert_eq!(o.patches, 2);
        assert_eq!(o.cavities, 1);
        // The outer box is turned outward; the cavity wall keeps pointing into the cavity.
        assert!(o.flip[..12].iter().all(|&f| f));
        assert!(o.flip[12..].iter().all(|&f| !f));
    }
}
