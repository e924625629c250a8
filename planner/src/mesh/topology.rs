//! Edge and vertex topology of a triangle list: how many faces share each undirected edge
//! (boundary = 1, manifold = 2, non-manifold = more), the manifold face pairs with whether
//! they traverse their shared edge in the same direction (an orientation disagreement), and
//! connected components by shared vertices.

/// A manifold edge: the two faces sharing it, and whether both traverse it the same way
/// (which means their windings disagree).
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
    // (lo, hi, face, forward): forward means the face runs lo -> hi.
    let mut edges: Vec<(u32, u32, u32, bool)> = Vec::with_capacity(triangles.len() * 3);
    for (f, t) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            edges.push((a.min(b), a.max(b), f as u32, a < b)); // f < max_faces <= u32
        }
    }
    edges.sort_unstable();
    let mut stats =
        EdgeStats { touches_defect: vec![false; triangles.len()], ..Default::default() };
    for group in edges.chunk_by(|x, y| (x.0, x.1) == (y.0, y.1)) {
        match group {
            [(_, _, f, df), (_, _, g, dg)] if f != g => {
                stats.pairs.push(FacePair { f: *f, g: *g, same_direction: df == dg })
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
    stats.pairs.sort_unstable_by_key(|p| (p.f, p.g));
    stats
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

    #[test]
    fn components_by_shared_vertices() {
        // A bowtie (shared vertex 2) and a separate triangle.
        assert_eq!(vertex_components(8, &[[0, 1, 2], [2, 3, 4], [5, 6, 7]]), 2);
        assert_eq!(vertex_components(3, &[[0, 1, 2]]), 1);
    }
}
