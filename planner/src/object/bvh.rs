//! A bounding-volume hierarchy over the object's triangles: the nearest ray hit, and the
//! search for a triangle that meets a region (the collision broad phase).
//!
//! Its geometry is `f32`: the corners are the f64 mesh's rounded to `f32`, as parry3d's
//! `TriMesh` held them, and each ray-triangle test is parry3d's own
//! (`local_ray_intersection_with_triangle`), so a hit's distance is the one parry's mesh
//! gave. Of equally near hits the lowest face index wins, so the answer never depends on
//! the tree's shape.
//!
//! Built from Morton order (a linear BVH): the triangles are sorted by the Morton code of
//! their box centres (21 bits per axis) and each range of codes splits where its highest
//! differing bit turns on, down to leaves of at most [`LEAF`] triangles; bounds are
//! gathered on the way back up. One sort and linear work: a binned surface-area-heuristic
//! tree (tried first) took 29 ms to build on the 72,704-face endstop and made the sampler's
//! casts no faster. Large ranges build their halves in parallel, and the parallel levels
//! are flattened once at the end, so no node is copied twice: the whole object model
//! (tree, normals, areas) of the endstop now takes about 6 ms on two threads. Leaves of
//! four triangles build faster than leaves of two, for casts as fast. The tree is a
//! function of the triangles alone, never of the thread count.
//! Nodes are stored depth first: an inner node's first child follows it, and it records
//! where its second child starts.

use parry3d::query::Ray;
use parry3d::query::details::local_ray_intersection_with_triangle;
use rayon::prelude::*;

use crate::math::PPoint;

/// Most triangles in a leaf.
const LEAF: usize = 4;
/// Ranges of more triangles than this build their halves in parallel.
const PARALLEL: usize = 4096;

/// A node: bounds, and either a leaf's range of `order` or an inner node's second child.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Node {
    lo: [f32; 3],
    hi: [f32; 3],
    /// Leaf: first position in `order`. Inner: offset of the second child from this node.
    index: u32,
    /// Leaf: number of triangles (> 0). Inner: 0.
    count: u32,
}

/// The hierarchy (see the module doc).
#[derive(Debug, Clone)]
pub(crate) struct FaceBvh {
    nodes: Vec<Node>,
    /// Face indices in leaf order.
    order: Vec<u32>,
    /// Corners of `order`'s faces, in the same order.
    corners: Vec<[PPoint; 3]>,
    /// Exact bounds of every triangle.
    bounds: Option<([f32; 3], [f32; 3])>,
}

impl FaceBvh {
    /// The hierarchy of `faces` over `vertices`.
    pub(crate) fn new(vertices: &[PPoint], faces: &[[u32; 3]]) -> FaceBvh {
        let corners_of = |f: u32| faces[f as usize].map(|i| vertices[i as usize]);
        let centroids: Vec<[f32; 3]> =
            (0..faces.len() as u32).into_par_iter().map(|f| box_centre(&corners_of(f))).collect();
        let (mut clo, mut chi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for c in &centroids {
            for k in 0..3 {
                lower(&mut clo[k], c[k]);
                raise(&mut chi[k], c[k]);
            }
        }
        let mut keyed: Vec<(u64, u32)> = centroids
            .par_iter()
            .enumerate()
            .map(|(f, c)| (morton(c, &clo, &chi), f as u32)) // f < max_faces <= u32
            .collect();
        // Keys are distinct (the face breaks ties): the order is the same on any pool.
        keyed.par_sort_unstable();
        let codes: Vec<u64> = keyed.iter().map(|k| k.0).collect();
        let order: Vec<u32> = keyed.iter().map(|k| k.1).collect();
        let corners: Vec<[PPoint; 3]> = order.par_iter().map(|&f| corners_of(f)).collect();
        let mut nodes = Vec::new();
        if !order.is_empty() {
            let tree = build(&codes, &corners, 0);
            nodes.reserve_exact(tree.size());
            tree.flatten_into(&mut nodes);
        }
        let bounds = nodes.first().map(|n| (n.lo, n.hi));
        pad(&mut nodes);
        FaceBvh { nodes, order, corners, bounds }
    }

    /// Bounds of every triangle: `(lo, hi)`, or `None` without triangles.
    pub(crate) fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        self.bounds
    }

    /// The nearest hit of `ray` with `time_of_impact < max`: `(face, time_of_impact)`, of
    /// equally near hits the lowest face.
    pub(crate) fn cast(&self, ray: &Ray, max: f32) -> Option<(u32, f32)> {
        let root = self.nodes.first()?;
        let inv = [1.0 / ray.dir.x, 1.0 / ray.dir.y, 1.0 / ray.dir.z];
        let o = [ray.origin.x, ray.origin.y, ray.origin.z];
        let mut best: Option<(u32, f32)> = None;
        let mut limit = max;
        entry(root, &o, &inv, limit)?;
        let mut stack = Stack::new();
        stack.push((0, 0.0));
        while let Some((i, near)) = stack.pop() {
            if near > limit {
                continue;
            }
            let node = &self.nodes[i as usize];
            if node.count > 0 {
                self.leaf_hits(node, ray, |face, toi| {
                    let better = match best {
                        None => toi < max,
                        Some((bf, bt)) => toi < bt || (toi == bt && face < bf),
                    };
                    if better {
                        best = Some((face, toi));
                        limit = toi;
                    }
                });
                continue;
            }
            let (a, b) = (i + 1, i + node.index);
            let ea = entry(&self.nodes[a as usize], &o, &inv, limit);
            let eb = entry(&self.nodes[b as usize], &o, &inv, limit);
            // The nearer child is searched first (pushed last).
            match (ea, eb) {
                (Some(ta), Some(tb)) if ta <= tb => {
                    stack.push((b, tb));
                    stack.push((a, ta));
                }
                (Some(ta), Some(tb)) => {
                    stack.push((a, ta));
                    stack.push((b, tb));
                }
                (Some(ta), None) => stack.push((a, ta)),
                (None, Some(tb)) => stack.push((b, tb)),
                (None, None) => {}
            }
        }
        best
    }

    /// Every hit of `ray` with `min <= time_of_impact < max`, appended to `out` as
    /// `(face, time_of_impact)` in no particular order: one traversal, where a walk of
    /// nearest hits would descend from the root once per hit.
    pub(crate) fn cast_all(&self, ray: &Ray, min: f32, max: f32, out: &mut Vec<(u32, f32)>) {
        let Some(root) = self.nodes.first() else { return };
        let inv = [1.0 / ray.dir.x, 1.0 / ray.dir.y, 1.0 / ray.dir.z];
        let o = [ray.origin.x, ray.origin.y, ray.origin.z];
        if !crosses(root, &o, &inv, min, max) {
            return;
        }
        let mut stack = Stack::new();
        stack.push((0, 0.0));
        while let Some((i, _)) = stack.pop() {
            let node = &self.nodes[i as usize];
            if node.count > 0 {
                self.leaf_hits(node, ray, |face, toi| {
                    if toi >= min && toi < max {
                        out.push((face, toi));
                    }
                });
                continue;
            }
            for child in [i + 1, i + node.index] {
                if crosses(&self.nodes[child as usize], &o, &inv, min, max) {
                    stack.push((child, 0.0));
                }
            }
        }
    }

    /// Calls `each(face, time_of_impact)` for every triangle of the leaf `node` the ray meets.
    #[inline]
    fn leaf_hits(&self, node: &Node, ray: &Ray, mut each: impl FnMut(u32, f32)) {
        let range = node.index as usize..(node.index + node.count) as usize;
        for (k, t) in self.corners[range.clone()].iter().enumerate() {
            if let Some((hit, _)) = local_ray_intersection_with_triangle(&t[0], &t[1], &t[2], ray) {
                each(self.order[range.start + k], hit.time_of_impact);
            }
        }
    }

    /// The first face (depth first) whose own bounds pass `keep` and for which `hits` holds;
    /// a subtree is skipped when its node's bounds fail `keep` (`keep` must hold for any box
    /// that contains a box it holds for).
    pub(crate) fn find(
        &self,
        mut keep: impl FnMut(&[f32; 3], &[f32; 3]) -> bool,
        mut hits: impl FnMut(u32, &[PPoint; 3]) -> bool,
    ) -> Option<u32> {
        // The cast's stack (no allocation per search: the collision check runs many).
        let mut stack = Stack::new();
        if !self.nodes.is_empty() {
            stack.push((0, 0.0));
        }
        while let Some((i, _)) = stack.pop() {
            let node = &self.nodes[i as usize];
            if !keep(&node.lo, &node.hi) {
                continue;
            }
            if node.count == 0 {
                stack.push((i + node.index, 0.0));
                stack.push((i + 1, 0.0));
                continue;
            }
            let start = node.index as usize;
            for (k, t) in self.corners[start..start + node.count as usize].iter().enumerate() {
                let lo = [0, 1, 2].map(|j| t[0][j].min(t[1][j]).min(t[2][j]));
                let hi = [0, 1, 2].map(|j| t[0][j].max(t[1][j]).max(t[2][j]));
                let face = self.order[start + k];
                if keep(&lo, &hi) && hits(face, t) {
                    return Some(face);
                }
            }
        }
        None
    }
}

/// Where the ray `o + t·d` (`inv` = 1/d per axis) enters the node's (padded) box,
/// `t >= 0`, if it does so no later than `limit`; the test errs towards entering.
#[inline]
fn entry(n: &Node, o: &[f32; 3], inv: &[f32; 3], limit: f32) -> Option<f32> {
    let (near, far) = span(n, o, inv, 0.0);
    (near <= far * (1.0 + 1e-6) && near <= limit).then_some(near)
}

/// The ray's parameters `[near, far]` inside the node's box, `near` at least `from`. A NaN
/// (the ray parallel to a slab, starting on its plane) leaves that axis open.
#[inline]
fn span(n: &Node, o: &[f32; 3], inv: &[f32; 3], from: f32) -> (f32, f32) {
    let (mut near, mut far) = (from, f32::INFINITY);
    for k in 0..3 {
        let t1 = (n.lo[k] - o[k]) * inv[k];
        let t2 = (n.hi[k] - o[k]) * inv[k];
        let (a, b) = if t1 <= t2 { (t1, t2) } else { (t2, t1) };
        if a > near {
            near = a;
        }
        if b < far {
            far = b;
        }
    }
    (near, far)
}

/// Whether the ray meets the node's box for some `t` in `[min, max]` (within the slack
/// [`entry`] allows).
#[inline]
fn crosses(n: &Node, o: &[f32; 3], inv: &[f32; 3], min: f32, max: f32) -> bool {
    let (near, far) = span(n, o, inv, min);
    near <= far * (1.0 + 1e-6) && near <= max
}

/// The traversal stack: inline up to a depth no tree here reaches (63 code bits plus the
/// halvings of equal codes), spilling to the heap beyond it all the same.
struct Stack {
    inline: [(u32, f32); 128],
    len: usize,
    spill: Vec<(u32, f32)>,
}

impl Stack {
    fn new() -> Stack {
        Stack { inline: [(0, 0.0); 128], len: 0, spill: Vec::new() }
    }

    #[inline]
    fn push(&mut self, x: (u32, f32)) {
        if self.len < self.inline.len() {
            self.inline[self.len] = x;
            self.len += 1;
        } else {
            self.spill.push(x);
        }
    }

    #[inline]
    fn pop(&mut self) -> Option<(u32, f32)> {
        if let Some(x) = self.spill.pop() {
            return Some(x);
        }
        self.len = self.len.checked_sub(1)?;
        Some(self.inline[self.len])
    }
}

#[inline]
fn lower(v: &mut f32, x: f32) {
    *v = if x < *v { x } else { *v };
}

#[inline]
fn raise(v: &mut f32, x: f32) {
    *v = if x > *v { x } else { *v };
}

/// Centre of a triangle's bounding box.
fn box_centre(t: &[PPoint; 3]) -> [f32; 3] {
    [0, 1, 2].map(|k| {
        let lo = t[0][k].min(t[1][k]).min(t[2][k]);
        let hi = t[0][k].max(t[1][k]).max(t[2][k]);
        0.5 * lo + 0.5 * hi
    })
}

/// The 63-bit Morton code of `c` in the box `[lo, hi]` (21 bits per axis, interleaved).
fn morton(c: &[f32; 3], lo: &[f32; 3], hi: &[f32; 3]) -> u64 {
    const MAX: f32 = ((1u32 << 21) - 1) as f32;
    let q = |k: usize| -> u64 {
        let ext = hi[k] - lo[k];
        let t = if ext > 0.0 { (c[k] - lo[k]) / ext } else { 0.0 };
        spread((t.clamp(0.0, 1.0) * MAX) as u64)
    };
    q(0) << 2 | q(1) << 1 | q(2)
}

/// The low 21 bits of `x`, two zero bits inserted after each.
fn spread(x: u64) -> u64 {
    let mut x = x & 0x1f_ffff;
    x = (x | x << 32) & 0x1f_0000_0000_ffff;
    x = (x | x << 16) & 0x1f_0000_ff00_00ff;
    x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
    x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
    x = (x | x << 2) & 0x1249_2492_4924_9249;
    x
}

/// Widens every box by a millionth of its size, so that rounding in the ray's box test
/// never loses a hit on a triangle inside (`find` only needs boxes that hold their
/// triangles).
fn pad(nodes: &mut [Node]) {
    for n in nodes {
        for k in 0..3 {
            let pad = 1e-6 * (n.hi[k] - n.lo[k]) + 1e-30;
            n.lo[k] -= pad;
            n.hi[k] += pad;
        }
    }
}

/// A subtree under construction: the parallel upper levels as nodes of their own, the
/// small ranges below them as finished runs of nodes (so each node is copied once, into
/// the final array, whatever the depth of the parallel levels).
enum Part {
    Inner { lo: [f32; 3], hi: [f32; 3], size: usize, children: Box<(Part, Part)> },
    Small { nodes: Vec<Node>, lo: [f32; 3], hi: [f32; 3] },
}

impl Part {
    fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        match self {
            Part::Inner { lo, hi, .. } | Part::Small { lo, hi, .. } => (*lo, *hi),
        }
    }

    /// Nodes in the subtree.
    fn size(&self) -> usize {
        match self {
            Part::Inner { size, .. } => *size,
            Part::Small { nodes, .. } => nodes.len(),
        }
    }

    /// Appends the subtree's nodes, depth first. A node's second-child offset and a leaf's
    /// range do not depend on where the subtree lands, so a small run is copied as it is.
    fn flatten_into(self, out: &mut Vec<Node>) {
        match self {
            Part::Small { nodes, .. } => out.extend(nodes),
            Part::Inner { lo, hi, children, .. } => {
                let (left, right) = *children;
                out.push(Node { lo, hi, index: 1 + left.size() as u32, count: 0 });
                left.flatten_into(out);
                right.flatten_into(out);
            }
        }
    }
}

/// Builds the subtree of the sorted `codes` (their triangles' corners alongside, the
/// range starting at position `base` of the leaf order). A range splits where its codes'
/// highest differing bit turns on (in half when all its codes are equal); large ranges
/// build their halves in parallel.
fn build(codes: &[u64], corners: &[[PPoint; 3]], base: usize) -> Part {
    let n = codes.len();
    if n <= PARALLEL {
        let mut nodes = Vec::with_capacity(n);
        let (lo, hi) = build_into(codes, corners, base, &mut nodes);
        return Part::Small { nodes, lo, hi };
    }
    let mid = split_at(codes);
    let (left, right) = rayon::join(
        || build(&codes[..mid], &corners[..mid], base),
        || build(&codes[mid..], &corners[mid..], base + mid),
    );
    let ((llo, lhi), (rlo, rhi)) = (left.bounds(), right.bounds());
    let (lo, hi) = union(&llo, &lhi, &rlo, &rhi);
    let size = 1 + left.size() + right.size();
    Part::Inner { lo, hi, size, children: Box::new((left, right)) }
}

/// [`build`] of a small range, appending to `nodes`; returns its bounds.
fn build_into(
    codes: &[u64],
    corners: &[[PPoint; 3]],
    base: usize,
    nodes: &mut Vec<Node>,
) -> ([f32; 3], [f32; 3]) {
    let n = codes.len();
    if n <= LEAF {
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for t in corners {
            for p in t {
                for k in 0..3 {
                    lower(&mut lo[k], p[k]);
                    raise(&mut hi[k], p[k]);
                }
            }
        }
        nodes.push(Node { lo, hi, index: base as u32, count: n as u32 });
        return (lo, hi);
    }
    let mid = split_at(codes);
    let at = nodes.len();
    nodes.push(Node { lo: [0.0; 3], hi: [0.0; 3], index: 0, count: 0 });
    let (llo, lhi) = build_into(&codes[..mid], &corners[..mid], base, nodes);
    nodes[at].index = (nodes.len() - at) as u32;
    let (rlo, rhi) = build_into(&codes[mid..], &corners[mid..], base + mid, nodes);
    let (lo, hi) = union(&llo, &lhi, &rlo, &rhi);
    (nodes[at].lo, nodes[at].hi) = (lo, hi);
    (lo, hi)
}

/// Where a sorted range of codes (more than one) splits: at the first code with the
/// range's highest differing bit set, or in the middle when all are equal.
fn split_at(codes: &[u64]) -> usize {
    let (first, last) = (codes[0], codes[codes.len() - 1]);
    if first == last {
        return codes.len() / 2;
    }
    let bit = 63 - (first ^ last).leading_zeros();
    codes.partition_point(|c| c >> bit & 1 == 0)
}

/// The union of two boxes.
fn union(alo: &[f32; 3], ahi: &[f32; 3], blo: &[f32; 3], bhi: &[f32; 3]) -> ([f32; 3], [f32; 3]) {
    let lo = [0, 1, 2].map(|k| if blo[k] < alo[k] { blo[k] } else { alo[k] });
    let hi = [0, 1, 2].map(|k| if bhi[k] > ahi[k] { bhi[k] } else { ahi[k] });
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use parry3d::query::RayCast;
    use parry3d::shape::{FeatureId, TriMesh};
    use rand::{Rng, SeedableRng};

    use super::*;
    use crate::math::{to_parry_point, to_parry_vec};
    use crate::mesh::Mesh;
    use crate::shapes::{cuboid, cylinder, icosphere, subdivide};

    /// A soup of random, overlapping triangles (duplicates, slivers, shared corners).
    fn soup(rng: &mut impl Rng, n: usize) -> Mesh {
        let mut vertices = Vec::new();
        for _ in 0..n / 2 {
            vertices.push(crate::math::Point3::new(
                rng.random_range(-0.05..0.05),
                rng.random_range(-0.05..0.05),
                rng.random_range(-0.05..0.05),
            ));
        }
        let faces = (0..n)
            .map(|_| {
                let k = vertices.len() as u32;
                [rng.random_range(0..k), rng.random_range(0..k), rng.random_range(0..k)]
            })
            .filter(|[a, b, c]| a != b && b != c && a != c)
            .collect();
        Mesh { vertices, faces }
    }

    /// The nearest hit is parry3d's `TriMesh` cast's: the same distance, bit for bit, and
    /// the same face unless another face is hit at exactly that distance.
    #[test]
    fn cast_all_finds_every_hit_a_pass_over_all_triangles_finds() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let meshes = [subdivide(&subdivide(&cuboid(0.03, 0.03, 0.03))), soup(&mut rng, 3000)];
        for (m, mesh) in meshes.iter().enumerate() {
            let verts: Vec<PPoint> = mesh.vertices.iter().map(to_parry_point).collect();
            let bvh = FaceBvh::new(&verts, &mesh.faces);
            let mut total = 0;
            for k in 0..500 {
                let o = crate::math::Point3::new(
                    rng.random_range(-0.05..0.05),
                    rng.random_range(-0.05..0.05),
                    rng.random_range(-0.05..0.05),
                );
                let v = mesh.vertices[rng.random_range(0..mesh.vertices.len())];
                let d = (v - o).normalize();
                let ray = Ray::new(to_parry_point(&o), to_parry_vec(&d));
                let (min, max) = (rng.random_range(0.0f32..0.02), rng.random_range(0.02f32..0.2));
                let mut got = Vec::new();
                bvh.cast_all(&ray, min, max, &mut got);
                got.sort_by_key(|h| h.0);
                let want: Vec<(u32, f32)> = (0..mesh.faces.len() as u32)
                    .filter_map(|f| {
                        let t = mesh.faces[f as usize].map(|i| verts[i as usize]);
                        let (hit, _) =
                            local_ray_intersection_with_triangle(&t[0], &t[1], &t[2], &ray)?;
                        let toi = hit.time_of_impact;
                        (toi >= min && toi < max).then_some((f, toi))
                    })
                    .collect();
                assert_eq!(got, want, "mesh {m} ray {k}");
                total += got.len();
            }
            assert!(total > 300, "mesh {m}: only {total} hits");
        }
    }

    #[test]
    fn casts_agree_with_parrys_trimesh() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let meshes = [
            cuboid(0.02, 0.04, 0.1),
            subdivide(&subdivide(&cuboid(0.03, 0.03, 0.03))),
            icosphere(0.03, 4),
            cylinder(0.02, 0.08, 40),
            soup(&mut rng, 3000),
        ];
        for (m, mesh) in meshes.iter().enumerate() {
            let verts: Vec<PPoint> = mesh.vertices.iter().map(to_parry_point).collect();
            let ours = FaceBvh::new(&verts, &mesh.faces);
            let parry = TriMesh::new(verts.clone(), mesh.faces.clone()).unwrap();
            let n = mesh.faces.len() as u32;
            let (mut hits, mut ties) = (0, 0);
            for k in 0..4000 {
                let o = crate::math::Point3::new(
                    rng.random_range(-0.08..0.08),
                    rng.random_range(-0.08..0.08),
                    rng.random_range(-0.08..0.08),
                );
                // Some rays along the axes (flat boxes, parallel slabs), most anywhere.
                let d = if k % 10 == 0 {
                    let mut d = crate::math::Vec3::zeros();
                    d[k / 10 % 3] = if k % 20 == 0 { 1.0 } else { -1.0 };
                    d
                } else {
                    // Towards a point near a random vertex: most rays meet the mesh.
                    let v = mesh.vertices[rng.random_range(0..mesh.vertices.len())];
                    let jitter = crate::math::Vec3::new(
                        rng.random_range(-0.01..0.01),
                        rng.random_range(-0.01..0.01),
                        rng.random_range(-0.01..0.01),
                    );
                    (v + jitter - o).normalize()
                };
                let ray = Ray::new(to_parry_point(&o), to_parry_vec(&d));
                let max = rng.random_range(0.02f32..0.3);
                let theirs = parry.cast_local_ray_and_get_normal(&ray, max, false).map(|h| {
                    let FeatureId::Face(f) = h.feature else { panic!("{h:?}") };
                    (f % n, h.time_of_impact)
                });
                let got = ours.cast(&ray, max);
                match (got, theirs) {
                    (Some((f, t)), Some((g, u))) => {
                        assert_eq!(t.to_bits(), u.to_bits(), "mesh {m} ray {k}");
                        if f != g {
                            ties += 1;
                            assert!(f < g, "mesh {m} ray {k}: a tie goes to the lowest face");
                        }
                        hits += 1;
                    }
                    (a, b) => assert_eq!(a, b, "mesh {m} ray {k}"),
                }
            }
            assert!(hits > 1000, "mesh {m}: only {hits} hits");
            assert!(ties <= hits / 100, "mesh {m}: {ties} ties in {hits} hits");
        }
    }

    /// `find` meets exactly the faces a brute-force pass over every face meets, and the
    /// tree covers every face once, whatever the thread count.
    #[test]
    fn find_is_exhaustive_and_the_tree_is_thread_independent() {
        let mesh = icosphere(0.03, 5);
        let verts: Vec<PPoint> = mesh.vertices.iter().map(to_parry_point).collect();
        let bvh = FaceBvh::new(&verts, &mesh.faces);
        let mut seen = bvh.order.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..mesh.faces.len() as u32).collect::<Vec<_>>());
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let serial = one.install(|| FaceBvh::new(&verts, &mesh.faces));
        assert_eq!(serial.order, bvh.order);
        assert_eq!(serial.nodes, bvh.nodes);
        // The parallel levels lay the nodes out exactly as one depth-first pass over the
        // whole range does (20,480 faces: several levels above PARALLEL).
        let codes: Vec<u64> = {
            let c: Vec<[f32; 3]> = bvh.corners.iter().map(box_centre).collect();
            let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
            for p in &c {
                for k in 0..3 {
                    lower(&mut lo[k], p[k]);
                    raise(&mut hi[k], p[k]);
                }
            }
            c.iter().map(|p| morton(p, &lo, &hi)).collect()
        };
        let mut one_pass = Vec::new();
        build_into(&codes, &bvh.corners, 0, &mut one_pass);
        pad(&mut one_pass);
        assert_eq!(bvh.nodes, one_pass);
        // Faces with a corner in the box [0, 0.03]^3.
        let inside = |p: &PPoint| (0..3).all(|k| (0.0..=0.03).contains(&p[k]));
        let keep = |lo: &[f32; 3], hi: &[f32; 3]| (0..3).all(|k| lo[k] <= 0.03 && hi[k] >= 0.0);
        let mut found = Vec::new();
        let none = bvh.find(keep, |f, t| {
            if t.iter().any(inside) {
                found.push(f);
            }
            false
        });
        assert_eq!(none, None);
        found.sort_unstable();
        let brute: Vec<u32> = (0..mesh.faces.len() as u32)
            .filter(|&f| mesh.faces[f as usize].iter().any(|&i| inside(&verts[i as usize])))
            .collect();
        assert!(!brute.is_empty());
        assert_eq!(found, brute);
        let first = bvh.find(keep, |_, t| t.iter().any(inside));
        assert!(first.is_some_and(|f| brute.contains(&f)));
    }
}
