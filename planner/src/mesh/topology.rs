//! Edge and vertex topology of a triangle list: how many faces share each undirected edge
//! (boundary = 1, manifold = 2, non-manifold = more), the manifold face pairs with whether
//! they traverse their shared edge in the same direction (an orientation disagreement), and
//! connected components by shared vertices.

/// A manifold edge: the two faces sharing it, and whether both traverse it the same way
/// (which means their windings disagree).
use rayon::prelude::*;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct FacePair {
    /// The lower face index.
    pub(crate) f: u32,
    /// The higher face index.
    pub(crate) g: u32,
    /// Both faces traverse the edge in the same direction.
    pub(crate) same_direction: bool,
}

/// Edge statistics of a triangle list.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub(crate) struct EdgeStats {
    /// Undirected edges used by exactly one face.
    pub(crate) boundary: usize,
    /// Undirected edges used by more than two faces.
    pub(crate) non_manifold: usize,
    /// Every edge used by exactly two faces, sorted by `(f, g)`.
    pub(crate) pairs: Vec<FacePair>,
    /// Per face: one of its edges is a boundary or non-manifold edge.
    pub(crate) touches_defect: Vec<bool>,
}

/// Groups the 3F directed edges by their undirected key.
pub(crate) fn edge_stats(triangles: &[[u32; 3]]) -> EdgeStats {
    let edges = sorted_edges(triangles);
    let mut stats =
        EdgeStats { touches_defect: vec![false; triangles.len()], ..Default::default() };
    let mut pairs = Vec::with_capacity(edges.len() / 2);
    for group in edges.chunk_by(|x, y| (x.0, x.1) == (y.0, y.1)) {
        match group {
            [(_, _, f, df), (_, _, g, dg)] if f != g => {
                pairs.push(FacePair { f: *f, g: *g, same_direction: df == dg })
            }
            _ => {
                if group.len() == 1 {
                    stats.boundary += 1;
                } else {
                    stats.non_manifold += 1;
                }
                for e in group {
                    stats.touches_defect[e.2 as usize] = true;
                }
            }
        }
    }
    stats.pairs = sorted_pairs(pairs, triangles.len());
    stats
}

/// Every face's three edges as `(lo, hi, face, forward)` (forward: the face runs lo -> hi),
/// in ascending order: bucketed by `lo` (a counting sort, which keeps face order), then
/// each small bucket sorted, so the order is exactly that of sorting the whole list.
fn sorted_edges(triangles: &[[u32; 3]]) -> Vec<(u32, u32, u32, bool)> {
    let vertices = triangles.iter().flatten().max().map_or(0, |&m| m as usize + 1);
    let mut start = vec![0usize; vertices + 1];
    for t in triangles {
        for k in 0..3 {
            start[t[k].min(t[(k + 1) % 3]) as usize + 1] += 1;
        }
    }
    for v in 0..vertices {
        start[v + 1] += start[v];
    }
    let mut fill = start.clone();
    let mut edges = vec![(0u32, 0u32, 0u32, false); 3 * triangles.len()];
    for (f, t) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let slot = &mut fill[a.min(b) as usize];
            edges[*slot] = (a.min(b), a.max(b), f as u32, a < b); // f < max_faces <= u32
            *slot += 1;
        }
    }
    // The buckets, each sorted on its own (they are small), in parallel runs of whole
    // buckets.
    let mut runs: Vec<(&mut [Edge], std::ops::Range<usize>)> = Vec::new();
    let mut rest: &mut [Edge] = &mut edges;
    let mut v = 0;
    while v < vertices {
        let from = start[v];
        let mut to = v + 1;
        while to < vertices && start[to + 1] - from < SORT_RUN {
            to += 1;
        }
        let (run, tail) = std::mem::take(&mut rest).split_at_mut(start[to] - from);
        runs.push((run, v..to));
        rest = tail;
        v = to;
    }
    runs.into_par_iter().for_each(|(run, buckets)| {
        let base = start[buckets.start];
        for b in buckets {
            run[start[b] - base..start[b + 1] - base].sort_unstable();
        }
    });
    edges
}

/// An edge of a face: `(lo, hi, face, forward)`.
type Edge = (u32, u32, u32, bool);

/// Edges per parallel sorting run (whole buckets; a bucket's own order is all that counts).
const SORT_RUN: usize = 16 * 1024;

/// `pairs` (each with `f < g`) sorted by `(f, g)`: a counting sort by `f`, then each
/// face's few pairs by `g`.
fn sorted_pairs(pairs: Vec<FacePair>, faces: usize) -> Vec<FacePair> {
    let mut start = vec![0usize; faces + 1];
    for p in &pairs {
        start[p.f as usize + 1] += 1;
    }
    for f in 0..faces {
        start[f + 1] += start[f];
    }
    let mut fill = start.clone();
    let mut out = vec![FacePair { f: 0, g: 0, same_direction: false }; pairs.len()];
    for p in pairs {
        let slot = &mut fill[p.f as usize];
        out[*slot] = p;
        *slot += 1;
    }
    for f in 0..faces {
        out[start[f]..start[f + 1]].sort_unstable_by_key(|p| p.g);
    }
    out
}

/// Number of connected components of the faces, connected through shared vertices.
pub(crate) fn vertex_components(vertex_count: usize, triangles: &[[u32; 3]]) -> usize {
    let mut parent: Vec<u32> = (0..vertex_count as u32).collect();
    fn find(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            let up = parent[parent[x as usize] as usize];
            parent[x as usize] = up; // path halving
            x = up;
        }
        x
    }
    let mut used = vec![false; vertex_count];
    for t in triangles {
        for &v in t {
            used[v as usize] = true;
        }
        for &v in &t[1..] {
            let (ra, rb) = (find(&mut parent, t[0]), find(&mut parent, v));
            if ra != rb {
                parent[ra.max(rb) as usize] = ra.min(rb);
            }
        }
    }
    (0..vertex_count as u32).filter(|&v| used[v as usize] && find(&mut parent, v) == v).count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_boundary_manifold_and_non_manifold_edges() {
        // Two triangles sharing edge 1-2, wound consistently.
        let s = edge_stats(&[[0, 1, 2], [2, 1, 3]]);
        assert_eq!((s.boundary, s.non_manifold), (4, 0));
        assert_eq!(s.pairs, vec![FacePair { f: 0, g: 1, same_direction: false }]);
        // Same, second one flipped.
        let s = edge_stats(&[[0, 1, 2], [1, 2, 3]]);
        assert!(s.pairs[0].same_direction);
        // Three fins on edge 0-1.
        let s = edge_stats(&[[0, 1, 2], [1, 0, 3], [0, 1, 4]]);
        assert_eq!((s.boundary, s.non_manifold, s.pairs.len()), (6, 1, 0));
        assert_eq!(s.touches_defect, vec![true; 3]);
    }

    /// The bucketed sorts give exactly the order of one sort of the whole list.
    #[test]
    fn bucketed_edges_and_pairs_are_in_full_sort_order() {
        let mesh = crate::shapes::icosphere(1.0, 5); // 61,440 edges: several sorting runs
        let mut tris = mesh.faces.clone();
        tris.reverse();
        tris[3].swap(0, 1);
        let mut full: Vec<(u32, u32, u32, bool)> = Vec::new();
        for (f, t) in tris.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                full.push((a.min(b), a.max(b), f as u32, a < b));
            }
        }
        full.sort_unstable();
        assert_eq!(sorted_edges(&tris), full);
        let s = edge_stats(&tris);
        assert!(s.pairs.windows(2).all(|w| (w[0].f, w[0].g) < (w[1].f, w[1].g)));
        assert_eq!(s.pairs.len(), 3 * tris.len() / 2);
    }

    #[test]
    fn components_by_shared_vertices() {
        // A bowtie (shared vertex 2) and a separate triangle.
        assert_eq!(vertex_components(8, &[[0, 1, 2], [2, 3, 4], [5, 6, 7]]), 2);
        assert_eq!(vertex_components(3, &[[0, 1, 2]]), 1);
    }
}
