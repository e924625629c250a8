//! Edge and vertex topology of a triangle list: how many faces share each undirected edge
//! (boundary = 1, manifold = 2, non-manifold = more), the manifold face pairs with whether
//! they traverse their shared edge in the same direction (an orientation disagreement), and
//! connected components by shared vertices.

use rayon::prelude::*;

/// A face's neighbours across manifold edges (edges with exactly two faces): at most three,
/// ascending by face index (a face met across two edges is listed twice, in edge order).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct Neighbours {
    faces: [u32; 3],
    /// Bit `k`: this face and `faces[k]` traverse their shared edge in the same direction
    /// (which means their windings disagree).
    same: u8,
    len: u8,
}

impl Neighbours {
    /// Adds `g` after every neighbour with an index up to its own.
    fn insert(&mut self, g: u32, same: bool) {
        let len = self.len as usize; // < 3: a face has three edges
        let at = self.faces[..len].iter().position(|&h| h > g).unwrap_or(len);
        self.faces.copy_within(at..len, at + 1);
        self.faces[at] = g;
        let below = self.same & ((1u8 << at) - 1);
        let above = (self.same >> at) << (at + 1);
        self.same = below | above | (u8::from(same) << at);
        self.len += 1;
    }

    /// `(neighbour, same_direction)`, ascending by neighbour.
    #[inline]
    pub(crate) fn iter(&self) -> impl Iterator<Item = (u32, bool)> + '_ {
        let len = self.len as usize;
        self.faces[..len].iter().enumerate().map(|(k, &g)| (g, self.same >> k & 1 == 1))
    }
}

/// Edge statistics of a triangle list.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub(crate) struct EdgeStats {
    /// Undirected edges used by exactly one face.
    pub(crate) boundary: usize,
    /// Undirected edges used by more than two faces.
    pub(crate) non_manifold: usize,
    /// Per face: its neighbours across manifold edges.
    pub(crate) neighbours: Vec<Neighbours>,
    /// Per face: one of its edges is a boundary or non-manifold edge.
    pub(crate) touches_defect: Vec<bool>,
}

impl EdgeStats {
    /// Every manifold edge as `(f, g, same_direction)` with `f < g`, sorted by `(f, g)`.
    #[cfg(test)]
    pub(crate) fn pairs(&self) -> impl Iterator<Item = (u32, u32, bool)> + '_ {
        self.neighbours.iter().enumerate().flat_map(|(f, n)| {
            let f = f as u32; // faces are indexed by u32
            n.iter().filter(move |&(g, _)| g > f).map(move |(g, same)| (f, g, same))
        })
    }
}

/// Groups the 3F directed edges by their undirected key.
pub(crate) fn edge_stats(triangles: &[[u32; 3]]) -> EdgeStats {
    edge_stats_in(triangles, packs(triangles.len()))
}

/// [`edge_stats`], with the face's direction in the edge's word or not ([`packs`]).
fn edge_stats_in(triangles: &[[u32; 3]], packed: bool) -> EdgeStats {
    let (start, edges) = sorted_edges(triangles, packed);
    let mut stats = EdgeStats {
        touches_defect: vec![false; triangles.len()],
        neighbours: vec![Neighbours::default(); triangles.len()],
        ..Default::default()
    };
    let face = |e: u64| if packed { (e as u32) >> 1 } else { e as u32 };
    for (lo, bounds) in start.windows(2).enumerate() {
        let lo = lo as u32; // vertex indices are u32
        for group in edges[bounds[0]..bounds[1]].chunk_by(|x, y| x >> 32 == y >> 32) {
            match *group {
                [x, y] if face(x) != face(y) => {
                    let (hi, f, g) = ((x >> 32) as u32, face(x), face(y));
                    let forward = |e: u64, f: u32| match packed {
                        true => e & 1 == 1,
                        false => runs_forward(triangles[f as usize], lo, hi),
                    };
                    let same = forward(x, f) == forward(y, g);
                    stats.neighbours[f as usize].insert(g, same);
                    stats.neighbours[g as usize].insert(f, same);
                }
                _ => {
                    if group.len() == 1 {
                        stats.boundary += 1;
                    } else {
                        stats.non_manifold += 1;
                    }
                    for &e in group {
                        stats.touches_defect[face(e) as usize] = true;
                    }
                }
            }
        }
    }
    stats
}

/// Whether face `t` runs from `lo` to `hi` (for an edge it has once).
#[inline]
fn runs_forward(t: [u32; 3], lo: u32, hi: u32) -> bool {
    (0..3).any(|k| t[k] == lo && t[(k + 1) % 3] == hi)
}

/// Whether an edge's word has room for its face's direction: `hi << 32 | face << 1 |
/// forward` (forward: the face runs `lo -> hi`) for fewer than 2^31 faces, `hi << 32 | face`
/// beyond (the direction is then looked up in the face).
fn packs(faces: usize) -> bool {
    faces < 1 << 31
}

/// Every face's three edges, bucketed by their lower vertex `lo` (bucket `lo` is
/// `edges[start[lo]..start[lo + 1]]`), each as one word ([`packs`]), ascending within its
/// bucket: a counting sort by `lo`, then each small bucket sorted on its own, so the order
/// is exactly that of sorting all `(lo, hi, face)`.
fn sorted_edges(triangles: &[[u32; 3]], packed: bool) -> (Vec<usize>, Vec<u64>) {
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
    let mut edges = vec![0u64; 3 * triangles.len()];
    for (f, t) in triangles.iter().enumerate() {
        let f = f as u64; // f < max_faces <= u32
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let slot = &mut fill[a.min(b) as usize];
            let low = if packed { f << 1 | (a < b) as u64 } else { f };
            edges[*slot] = (a.max(b) as u64) << 32 | low;
            *slot += 1;
        }
    }
    // The buckets, each sorted on its own (they are small), in parallel runs of whole
    // buckets.
    let mut runs: Vec<(&mut [u64], std::ops::Range<usize>)> = Vec::new();
    let mut rest: &mut [u64] = &mut edges;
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
    (start, edges)
}

/// Edges per parallel sorting run (whole buckets; a bucket's own order is all that counts).
const SORT_RUN: usize = 16 * 1024;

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

    fn pairs(s: &EdgeStats) -> Vec<(u32, u32, bool)> {
        s.pairs().collect()
    }

    #[test]
    fn counts_boundary_manifold_and_non_manifold_edges() {
        // Two triangles sharing edge 1-2, wound consistently.
        let s = edge_stats(&[[0, 1, 2], [2, 1, 3]]);
        assert_eq!((s.boundary, s.non_manifold), (4, 0));
        assert_eq!(pairs(&s), vec![(0, 1, false)]);
        assert_eq!(s.neighbours[1].iter().collect::<Vec<_>>(), vec![(0, false)]);
        // Same, second one flipped.
        let s = edge_stats(&[[0, 1, 2], [1, 2, 3]]);
        assert_eq!(pairs(&s), vec![(0, 1, true)]);
        // Three fins on edge 0-1.
        let s = edge_stats(&[[0, 1, 2], [1, 0, 3], [0, 1, 4]]);
        assert_eq!((s.boundary, s.non_manifold, pairs(&s).len()), (6, 1, 0));
        assert_eq!(s.touches_defect, vec![true; 3]);
    }

    /// The neighbour lists the earlier code built: every edge as `(lo, hi, face,
    /// forward)`, one full sort, the face pairs of two-face edges sorted by `(f, g)`
    /// (stably: a pair met twice keeps edge order), then each pair listed at both faces in
    /// that order.
    fn neighbours_by_full_sort(tris: &[[u32; 3]]) -> Vec<Vec<(u32, bool)>> {
        let mut full: Vec<(u32, u32, u32, bool)> = Vec::new();
        for (f, t) in tris.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                full.push((a.min(b), a.max(b), f as u32, a < b));
            }
        }
        full.sort_unstable();
        let mut pairs = Vec::new();
        for group in full.chunk_by(|x, y| (x.0, x.1) == (y.0, y.1)) {
            match *group {
                [(_, _, f, df), (_, _, g, dg)] if f != g => pairs.push((f, g, df == dg)),
                _ => {}
            }
        }
        pairs.sort_by_key(|&(f, g, _)| (f, g));
        let mut adj = vec![Vec::new(); tris.len()];
        for (f, g, same) in pairs {
            adj[f as usize].push((g, same));
            adj[g as usize].push((f, same));
        }
        adj
    }

    /// The bucketed sort and the neighbour lists give exactly what one full sort gives, on
    /// a large closed mesh and on random soups with fins, duplicates and faces that share
    /// two edges.
    #[test]
    fn neighbours_are_in_full_sort_order() {
        use rand::{Rng, SeedableRng};
        let mesh = crate::shapes::icosphere(1.0, 5); // 61,440 edges: several sorting runs
        let mut tris = mesh.faces.clone();
        tris.reverse();
        tris[3].swap(0, 1);
        let mut cases = vec![tris];
        for seed in 0..200 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let n = rng.random_range(1..8u32);
            let tris: Vec<[u32; 3]> = (0..rng.random_range(1..30))
                .map(|_| {
                    let a = rng.random_range(0..n + 2);
                    let b = (a + rng.random_range(1..n + 2)) % (n + 3);
                    let c = loop {
                        let c = rng.random_range(0..n + 3);
                        if c != a && c != b {
                            break c;
                        }
                    };
                    [a, b, c]
                })
                .collect();
            cases.push(tris);
        }
        // A face that uses one edge twice (both ways) is not its own neighbour.
        cases.push(vec![[0, 1, 0], [0, 1, 2], [2, 1, 3]]);
        for tris in &cases {
            let s = edge_stats(tris);
            let got: Vec<Vec<(u32, bool)>> =
                s.neighbours.iter().map(|n| n.iter().collect()).collect();
            assert_eq!(got, neighbours_by_full_sort(tris), "{tris:?}");
            let p = pairs(&s);
            assert!(p.windows(2).all(|w| (w[0].0, w[0].1) <= (w[1].0, w[1].1)));
            // The words of meshes too large to pack the direction give the same.
            assert_eq!(edge_stats_in(tris, false), s);
        }
        let s = edge_stats(&cases[0]);
        assert_eq!(pairs(&s).len(), 3 * cases[0].len() / 2);
    }

    #[test]
    fn components_by_shared_vertices() {
        // A bowtie (shared vertex 2) and a separate triangle.
        assert_eq!(vertex_components(8, &[[0, 1, 2], [2, 3, 4], [5, 6, 7]]), 2);
        assert_eq!(vertex_components(3, &[[0, 1, 2]]), 1);
    }
}
