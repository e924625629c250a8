//! Consistent winding. Faces are grouped into patches connected through manifold edges
//! (edges with exactly two faces; winding is never propagated across a boundary or a
//! non-manifold edge), every face taking the winding of its patch's lowest face
//! ([`super::patches`]: a parallel walk with the result of one breadth-first walk). Then each
//! patch as a whole is turned so that it bounds its solid from outside: its signed volume
//! (about its own bounding-box centre, so an open patch's sign does not depend on where the
//! origin is) must be positive, or negative for the wall of a cavity, i.e. a patch lying
//! inside an odd number of other closed patches (winding-number test).
//!
//! A patch whose volume is zero up to rounding (flat, or a face and its duplicate) has no
//! inside: it keeps the winding of its seed face and contains no other patch. A patch whose
//! test point lies on a closed patch's surface is not inside it.
//!
//! Sums over a patch's faces run in face order, so they round the same on any number of
//! threads: a winding number in one pass, a volume in one pass when there are many patches
//! and otherwise in blocks of [`BLOCK`] faces, the blocks' sums added in order. The result
//! is idempotent: running it on its own output flips nothing, because the parities
//! depend only on the undirected adjacency and face indices, and a patch is turned only when
//! its volume's sign is not rounding noise.

use rayon::prelude::*;

use super::containment::winding_number;
use super::patches::{Patches, patches};
use super::topology::EdgeStats;
use crate::math::Point3;

/// A patch whose signed volume is below this fraction of the sum of its faces' volume terms
/// counts as flat: it keeps the winding of its seed face.
pub(super) const FLAT_VOLUME: f64 = 1e-9;
/// A winding number within this of 1/2 means the point lies on the surface (not inside).
pub(super) const ON_SURFACE: f64 = 1e-6;
/// More (patch, closed patch) pairs than this and cavities are not looked for.
pub(super) const MAX_NESTING_PAIRS: usize = 4_000_000;
/// More triangle solid angles than this in total and cavities are not looked for further.
pub(super) const MAX_WINDING_TRIANGLES: usize = 20_000_000;
/// Faces per block of a parallel pass (sums are added block by block, in order).
const BLOCK: usize = 16 * 1024;
/// Up to this many patches, per-patch sums are gathered per block in parallel; beyond, in
/// one pass in face order.
const FEW_PATCHES: usize = 64;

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

/// Per-patch facts.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Patch {
    faces: usize,
    /// Faces with odd parity (reversed relative to the seed).
    odd: usize,
    /// A face of it touches a boundary or non-manifold edge.
    defect: bool,
    lo: Point3,
    hi: Point3,
}

impl Patch {
    const EMPTY: Patch = Patch {
        faces: 0,
        odd: 0,
        defect: false,
        lo: Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY),
        hi: Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY),
    };

    fn merge(&mut self, o: &Patch) {
        self.faces += o.faces;
        self.odd += o.odd;
        self.defect |= o.defect;
        self.lo = self.lo.inf(&o.lo);
        self.hi = self.hi.sup(&o.hi);
    }
}

/// Chooses a winding for every face (see the module doc).
pub(crate) fn orient(
    positions: &[Point3],
    triangles: &[[u32; 3]],
    stats: &EdgeStats,
) -> Orientation {
    let walk = patches(stats);
    let count = walk.seeds.len();
    let facts: Vec<Patch> =
        per_patch(&walk.patch_of, count, Patch::EMPTY, Patch::merge, |acc, f| {
            acc.faces += 1;
            acc.odd += walk.parity[f] as usize;
            acc.defect |= stats.touches_defect[f];
            for &v in &triangles[f] {
                acc.lo = acc.lo.inf(&positions[v as usize]);
                acc.hi = acc.hi.sup(&positions[v as usize]);
            }
        });
    let centres: Vec<Point3> = facts.iter().map(|p| nalgebra::center(&p.lo, &p.hi)).collect();
    // Signed volume (six times) and the sum of the terms' magnitudes, about each centre.
    let sums: Vec<(f64, f64)> = per_patch(
        &walk.patch_of,
        count,
        (0.0, 0.0),
        |a, b| *a = (a.0 + b.0, a.1 + b.1),
        |acc, f| {
            let r = centres[walk.patch_of[f] as usize];
            let [a, b, c] = triangles[f].map(|i| positions[i as usize] - r);
            let v = a.dot(&b.cross(&c));
            acc.0 += if walk.parity[f] { -v } else { v };
            acc.1 += v.abs();
        },
    );
    let closed: Vec<bool> = (0..count).map(|k| !walk.conflicted[k] && !facts[k].defect).collect();
    let flat: Vec<bool> =
        sums.iter().map(|&(volume, scale)| volume.abs() <= FLAT_VOLUME * scale).collect();

    let mut out = Orientation { patches: count, conflicts: walk.conflicts, ..Default::default() };
    let depth = nesting_depths(positions, triangles, &walk, &facts, &closed, &flat, &mut out);
    let mut turn = vec![false; count];
    for k in 0..count {
        let want_positive = depth[k] & 1 == 0;
        if !want_positive && closed[k] {
            out.cavities += 1;
        }
        // A flat patch's volume sign is rounding noise, which changes with the corner order.
        let volume = sums[k].0;
        turn[k] = if flat[k] {
            false
        } else if want_positive {
            volume < 0.0
        } else {
            volume > 0.0
        };
        let (faces, odd) = (facts[k].faces, facts[k].odd);
        let changed = if turn[k] { faces - odd } else { odd };
        if 2 * changed > faces {
            out.inside_out_patches += 1;
            out.reoriented += faces - changed;
        } else {
            out.reoriented += changed;
        }
    }
    out.flip = (0..triangles.len())
        .into_par_iter()
        .with_min_len(BLOCK)
        .map(|f| walk.parity[f] ^ turn[walk.patch_of[f] as usize])
        .collect();
    out
}

/// Folds every face into its patch's accumulator: in parallel blocks of [`BLOCK`] faces
/// merged in block order for up to [`FEW_PATCHES`] patches, in one pass in face order
/// beyond. Either way the result does not depend on the number of threads.
fn per_patch<A, M, F>(patch_of: &[u32], count: usize, empty: A, merge: M, add: F) -> Vec<A>
where
    A: Clone + Send + Sync,
    M: Fn(&mut A, &A) + Sync,
    F: Fn(&mut A, usize) + Sync,
{
    if count > FEW_PATCHES {
        let mut acc = vec![empty; count];
        for (f, &k) in patch_of.iter().enumerate() {
            add(&mut acc[k as usize], f);
        }
        return acc;
    }
    let blocks: Vec<Vec<A>> = patch_of
        .par_chunks(BLOCK)
        .enumerate()
        .map(|(b, ks)| {
            let mut acc = vec![empty.clone(); count];
            for (i, &k) in ks.iter().enumerate() {
                add(&mut acc[k as usize], b * BLOCK + i);
            }
            acc
        })
        .collect();
    let mut acc = vec![empty; count];
    for block in &blocks {
        for (a, b) in acc.iter_mut().zip(block) {
            merge(a, b);
        }
    }
    acc
}

/// For each patch, how many closed patches contain it (by the winding number at the first
/// vertex of its seed face).
fn nesting_depths(
    positions: &[Point3],
    triangles: &[[u32; 3]],
    walk: &Patches,
    facts: &[Patch],
    closed: &[bool],
    flat: &[bool],
    out: &mut Orientation,
) -> Vec<usize> {
    let count = facts.len();
    let mut depth = vec![0usize; count];
    // A flat closed patch has no inside: the winding number about it is rounding noise.
    let containers: Vec<usize> = (0..count).filter(|&k| closed[k] && !flat[k]).collect();
    if containers.is_empty() || count < 2 {
        return depth;
    }
    if count.saturating_mul(containers.len()) > MAX_NESTING_PAIRS {
        out.nesting_skipped = true;
        return depth;
    }
    // Each patch's faces, in face order (a counting sort by patch).
    let mut start = vec![0usize; count + 1];
    for &k in &walk.patch_of {
        start[k as usize + 1] += 1;
    }
    for k in 0..count {
        start[k + 1] += start[k];
    }
    let mut fill = start.clone();
    let mut faces = vec![0u32; walk.patch_of.len()];
    for (f, &k) in walk.patch_of.iter().enumerate() {
        faces[fill[k as usize]] = f as u32; // f < faces <= u32
        fill[k as usize] += 1;
    }
    let mut budget = MAX_WINDING_TRIANGLES;
    for (k, &seed) in walk.seeds.iter().enumerate() {
        let point = positions[triangles[seed as usize][0] as usize];
        for &q in &containers {
            let (lo, hi) = (facts[q].lo, facts[q].hi);
            let inside_box = (0..3).all(|i| lo[i] <= point[i] && point[i] <= hi[i]);
            if q == k || !inside_box {
                continue;
            }
            let of_q = &faces[start[q]..start[q + 1]];
            if of_q.len() > budget {
                out.nesting_skipped = true;
                return depth;
            }
            budget -= of_q.len();
            let w = winding_number(&point, positions, triangles, of_q, |f| walk.parity[f as usize]);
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

    /// The parallel orientation decides what the one-walk oracle decides (every field), on
    /// single shells in order and shuffled, boxes with cavities and inward pieces, open and
    /// flat patches, soups of many small patches and non-orientable strips, on pools of one
    /// and three threads.
    #[test]
    fn orientation_equals_the_one_walk_oracle() {
        use crate::mesh::Mesh;
        use crate::mesh::orient_oracle::orient_by_one_walk;
        use crate::mesh::test_soup::{mobius, random_soup};
        use rand::seq::SliceRandom;
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let join = |parts: &[Mesh]| {
            let mut m = Mesh { vertices: Vec::new(), faces: Vec::new() };
            for p in parts {
                let off = m.vertices.len() as u32;
                m.vertices.extend(&p.vertices);
                m.faces.extend(p.faces.iter().map(|t| t.map(|v| v + off)));
            }
            m
        };
        let moved = |m: &Mesh, d: f64| Mesh {
            vertices: m.vertices.iter().map(|p| p + crate::math::Vec3::new(d, 0.0, 0.0)).collect(),
            faces: m.faces.clone(),
        };
        // 20,480 faces: two blocks of the per-patch sums.
        let sphere = crate::shapes::icosphere(1.0, 5);
        let mut cases = vec![sphere.clone()];
        let mut shuffled = sphere.clone();
        shuffled.faces.shuffle(&mut rng);
        shuffled.faces.iter_mut().step_by(2).for_each(|t| t.swap(1, 2));
        cases.push(shuffled);
        // Nested shells (a cavity), all inward, beside a separate box and an open cap.
        let mut nested = join(&[cuboid(4.0, 4.0, 4.0), cuboid(1.0, 1.0, 1.0), moved(&sphere, 9.0)]);
        nested.faces.iter_mut().for_each(|t| t.swap(1, 2));
        let mut cap = crate::shapes::icosphere(0.5, 2);
        cap.faces.truncate(cap.faces.len() / 2);
        nested = join(&[nested, moved(&cap, -6.0)]);
        nested.faces.shuffle(&mut rng);
        cases.push(nested);
        // A face and its reverse (flat, closed), and a Möbius strip among boxes.
        let flat = Mesh {
            vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
                .into_iter()
                .map(|[x, y, z]| crate::math::Point3::new(x, y, z))
                .collect(),
            faces: vec![[0, 1, 2], [0, 2, 1]],
        };
        let strip = {
            let n = 9u32;
            let mut vertices = Vec::new();
            for i in 0..n {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                let h = 0.5 * a;
                for s in [-0.2, 0.2] {
                    let r = 1.0 + s * h.cos();
                    vertices.push(crate::math::Point3::new(r * a.cos(), r * a.sin(), s * h.sin()));
                }
            }
            let faces = mobius(n);
            Mesh { vertices, faces }
        };
        let mut mixed = join(&[flat, strip, moved(&cuboid(1.0, 1.0, 1.0), 5.0), sphere.clone()]);
        mixed.faces.shuffle(&mut rng);
        cases.push(mixed);
        // Soups: random triangles over a few points (fins, many patches).
        for _ in 0..30 {
            let points: Vec<_> = (0..rng.random_range(4..30))
                .map(|_| crate::math::Point3::new(rng.random(), rng.random(), rng.random()))
                .collect();
            let n = points.len() as u32;
            let count = rng.random_range(1..300);
            let faces = random_soup(&mut rng, n, count);
            cases.push(Mesh { vertices: points, faces });
        }
        for m in &cases {
            let stats = edge_stats(&m.faces);
            let want = orient_by_one_walk(&m.vertices, &m.faces, &stats);
            for threads in [1, 3] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let got = pool.install(|| orient(&m.vertices, &m.faces, &stats));
                assert_eq!(got, want, "{} faces, {threads} threads", m.faces.len());
            }
        }
        let strips =
            orient_by_one_walk(&cases[3].vertices, &cases[3].faces, &edge_stats(&cases[3].faces));
        assert!(strips.conflicts > 0 && strips.patches > 3, "{strips:?}");
        let nested =
            orient_by_one_walk(&cases[2].vertices, &cases[2].faces, &edge_stats(&cases[2].faces));
        assert_eq!(nested.cavities, 1, "{nested:?}");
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
