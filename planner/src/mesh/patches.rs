//! Faces grouped into patches (connected through manifold edges), each face with its winding
//! parity: whether it must be reversed to agree with its patch's seed, the patch's lowest
//! face. Patches are numbered in the order of their seeds.
//!
//! In parallel: the faces are cut into contiguous pieces, one walk per piece follows only
//! the edges inside it (giving sub-patches, each with parities relative to its own lowest
//! face), and a union-find over the sub-patches joins them across the edges between pieces,
//! always linking the higher sub-patch under the lower, so a patch's root is the sub-patch
//! holding its lowest face. On an orientable patch every path between two faces gives the
//! same parity, so the result is the one a single breadth-first walk from the seed gives,
//! on any number of pieces. A patch where some edge disagrees (a non-orientable surface,
//! where the parities depend on the walk) is walked again alone, breadth-first from its seed
//! as a single walk would, and its disagreeing edges are counted on that walk.

use rayon::prelude::*;

use super::topology::EdgeStats;

/// Fewest faces per piece of the parallel walk.
const MIN_PIECE_FACES: usize = 16 * 1024;

/// What [`patches`] found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Patches {
    /// Per face: its patch.
    pub(crate) patch_of: Vec<u32>,
    /// Per face: reverse it to agree with its patch's seed.
    pub(crate) parity: Vec<bool>,
    /// Per patch: its lowest face, ascending.
    pub(crate) seeds: Vec<u32>,
    /// Manifold edges whose two faces still disagree (on non-orientable patches).
    pub(crate) conflicts: usize,
    /// Per patch: some edge of it disagrees.
    pub(crate) conflicted: Vec<bool>,
}

/// Groups the faces into patches (see the module doc).
pub(crate) fn patches(stats: &EdgeStats) -> Patches {
    let n = stats.neighbours.len();
    let pieces = (n / MIN_PIECE_FACES).clamp(1, 4 * rayon::current_num_threads());
    patches_in(stats, pieces)
}

/// [`patches`] with the faces cut into `pieces` pieces.
fn patches_in(stats: &EdgeStats, pieces: usize) -> Patches {
    let n = stats.neighbours.len();
    let bounds: Vec<usize> = (0..=pieces).map(|k| k * n / pieces).collect();
    // Per face: its sub-patch (first within its piece, then numbered across pieces), then
    // (in place) its patch.
    let mut patch_of = vec![0u32; n];
    let mut parity = vec![false; n];
    let jobs = cut(&mut patch_of, &bounds).into_iter().zip(cut(&mut parity, &bounds));
    let walks: Vec<PieceWalk> = jobs
        .enumerate()
        .collect::<Vec<_>>()
        .into_par_iter()
        .map(|(k, (sub, par))| walk_piece(stats, bounds[k], sub, par))
        .collect();
    // Sub-patches numbered piece by piece, each piece's in the order of their seeds.
    let mut first_sub = vec![0u32; pieces];
    let mut sub_seeds = Vec::new();
    for (k, w) in walks.iter().enumerate() {
        first_sub[k] = sub_seeds.len() as u32; // <= faces
        sub_seeds.extend_from_slice(&w.seeds);
    }
    cut(&mut patch_of, &bounds).into_par_iter().enumerate().for_each(|(k, sub)| {
        sub.iter_mut().for_each(|s| *s += first_sub[k]);
    });
    let subs = sub_seeds.len();
    let mut forest = ParityForest::new(subs);
    let mut bad = vec![false; subs];
    for (k, w) in walks.iter().enumerate() {
        for &s in &w.conflicted {
            bad[(first_sub[k] + s) as usize] = true;
        }
        for &(f, g, same) in &w.cross {
            let (sf, sg) = (patch_of[f as usize] as usize, patch_of[g as usize] as usize);
            let relation = same ^ parity[f as usize] ^ parity[g as usize];
            if !forest.union(sf, sg, relation) {
                bad[sf] = true;
            }
        }
    }
    // Each sub-patch's patch (roots numbered in order) and parity to the patch's seed.
    let mut seeds = Vec::new();
    let mut patch_of_sub = vec![0u32; subs];
    let mut parity_of_sub = vec![false; subs];
    for s in 0..subs {
        let (root, p) = forest.find(s);
        if root == s {
            seeds.push(sub_seeds[s]);
            patch_of_sub[s] = (seeds.len() - 1) as u32; // < subs <= faces
        } else {
            patch_of_sub[s] = patch_of_sub[root]; // root < s: numbered already
        }
        parity_of_sub[s] = p;
    }
    let mut conflicted = vec![false; seeds.len()];
    for (s, &b) in bad.iter().enumerate() {
        if b {
            conflicted[patch_of_sub[s] as usize] = true;
        }
    }
    // Every face: from its sub-patch to its patch.
    patch_of.par_iter_mut().zip(parity.par_iter_mut()).with_min_len(MIN_PIECE_FACES).for_each(
        |(s, p)| {
            let g = *s as usize;
            *s = patch_of_sub[g];
            *p ^= parity_of_sub[g];
        },
    );
    let mut out = Patches { patch_of, parity, seeds, conflicts: 0, conflicted };
    if out.conflicted.iter().any(|&c| c) {
        walk_conflicted(stats, &mut out);
    }
    out
}

/// `v` cut at `bounds` (ascending, from 0 to `v.len()`) into one slice per piece.
fn cut<'a, T>(mut v: &'a mut [T], bounds: &[usize]) -> Vec<&'a mut [T]> {
    bounds
        .windows(2)
        .map(|w| {
            let (piece, rest) = std::mem::take(&mut v).split_at_mut(w[1] - w[0]);
            v = rest;
            piece
        })
        .collect()
}

/// One piece's walk: faces `from..from + sub.len()`.
struct PieceWalk {
    /// Lowest face of each sub-patch, ascending.
    seeds: Vec<u32>,
    /// Edges from a face of this piece to a higher face beyond it: `(f, g, same)`.
    cross: Vec<(u32, u32, bool)>,
    /// Sub-patches with an edge inside the piece that disagrees.
    conflicted: Vec<u32>,
}

/// Walks breadth-first inside a piece, writing each face's sub-patch and parity.
fn walk_piece(stats: &EdgeStats, from: usize, sub: &mut [u32], parity: &mut [bool]) -> PieceWalk {
    const NONE: u32 = u32::MAX;
    let to = from + sub.len();
    sub.fill(NONE);
    let mut w = PieceWalk { seeds: Vec::new(), cross: Vec::new(), conflicted: Vec::new() };
    let mut queue: Vec<u32> = Vec::new();
    for seed in from..to {
        if sub[seed - from] != NONE {
            continue;
        }
        let id = w.seeds.len() as u32; // < faces
        w.seeds.push(seed as u32);
        sub[seed - from] = id;
        parity[seed - from] = false;
        queue.clear();
        queue.push(seed as u32);
        let mut head = 0;
        let mut conflicted = false;
        while head < queue.len() {
            let f = queue[head] as usize;
            head += 1;
            for (g, same) in stats.neighbours[f].iter() {
                let gi = g as usize;
                if !(from..to).contains(&gi) {
                    if gi > f {
                        w.cross.push((f as u32, g, same));
                    }
                } else if sub[gi - from] == NONE {
                    sub[gi - from] = id;
                    parity[gi - from] = parity[f - from] ^ same;
                    queue.push(g);
                } else if gi > f && (same ^ parity[f - from] ^ parity[gi - from]) {
                    conflicted = true;
                }
            }
        }
        if conflicted {
            w.conflicted.push(id);
        }
    }
    w
}

/// Walks each conflicted patch alone, breadth-first from its seed (so its parities are a
/// single walk's), and counts the edges that disagree.
fn walk_conflicted(stats: &EdgeStats, out: &mut Patches) {
    let mut seen = vec![false; out.patch_of.len()];
    let mut queue: Vec<u32> = Vec::new();
    for (k, &seed) in out.seeds.iter().enumerate() {
        if !out.conflicted[k] {
            continue;
        }
        queue.clear();
        queue.push(seed);
        seen[seed as usize] = true;
        out.parity[seed as usize] = false;
        let mut head = 0;
        while head < queue.len() {
            let f = queue[head] as usize;
            head += 1;
            for (g, same) in stats.neighbours[f].iter() {
                if !seen[g as usize] {
                    seen[g as usize] = true;
                    out.parity[g as usize] = out.parity[f] ^ same;
                    queue.push(g);
                }
            }
        }
        for &f in &queue {
            for (g, same) in stats.neighbours[f as usize].iter() {
                if g > f && (same ^ out.parity[f as usize] ^ out.parity[g as usize]) {
                    out.conflicts += 1;
                }
            }
        }
    }
}

/// Union-find over sub-patches with each one's parity to its parent; a union links the
/// higher root under the lower, so a set's root is its lowest member.
struct ParityForest {
    parent: Vec<u32>,
    parity: Vec<bool>,
}

impl ParityForest {
    fn new(n: usize) -> ParityForest {
        ParityForest { parent: (0..n as u32).collect(), parity: vec![false; n] }
    }

    /// The root of `x` and `x`'s parity to it (compressing the path).
    fn find(&mut self, x: usize) -> (usize, bool) {
        let mut path = x;
        let mut p = false;
        while self.parent[path] as usize != path {
            p ^= self.parity[path];
            path = self.parent[path] as usize;
        }
        let root = path;
        // Point every node of the path at the root, with its own parity to it.
        let (mut y, mut py) = (x, p);
        while self.parent[y] as usize != root && y != root {
            let (next, step) = (self.parent[y] as usize, self.parity[y]);
            self.parent[y] = root as u32;
            self.parity[y] = py;
            py ^= step;
            y = next;
        }
        (root, p)
    }

    /// Joins `a` and `b` so that their parities differ by `relation`; `false` when they
    /// are joined already with the other relation.
    fn union(&mut self, a: usize, b: usize, relation: bool) -> bool {
        let ((ra, pa), (rb, pb)) = (self.find(a), self.find(b));
        if ra == rb {
            return pa ^ pb == relation;
        }
        let (hi, lo) = if ra > rb { (ra, rb) } else { (rb, ra) };
        self.parent[hi] = lo as u32;
        self.parity[hi] = pa ^ pb ^ relation;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::test_soup::{mobius, random_soup};
    use crate::mesh::topology::edge_stats;

    /// One breadth-first walk over every face in index order (the previous orientation's):
    /// the definition.
    fn by_one_walk(stats: &EdgeStats) -> Patches {
        let w = crate::mesh::orient_oracle::one_walk(stats);
        let mut conflicts = 0;
        let mut conflicted = vec![false; w.seeds.len()];
        for (f, g, same) in stats.pairs() {
            if same ^ w.parity[f as usize] ^ w.parity[g as usize] {
                conflicts += 1;
                conflicted[w.patch_of[f as usize] as usize] = true;
            }
        }
        let seeds = w.seeds.iter().map(|s| s.0).collect();
        Patches { patch_of: w.patch_of, parity: w.parity, seeds, conflicts, conflicted }
    }

    /// Piecewise walks and the merge give one walk's patches and parities on closed
    /// spheres (in order and shuffled, so that most edges cross pieces), random soups with
    /// fins and many patches, and non-orientable strips among orientable pieces, for every
    /// number of pieces.
    #[test]
    fn pieces_give_one_walks_patches() {
        use rand::seq::SliceRandom;
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let sphere = crate::shapes::icosphere(1.0, 4).faces;
        let mut shuffled = sphere.clone();
        shuffled.shuffle(&mut rng);
        for t in shuffled.iter_mut().step_by(3) {
            t.swap(1, 2);
        }
        let mut mixed = mobius(7);
        let off = 2 * 7;
        mixed.extend(sphere.iter().map(|t| t.map(|v| v + off)));
        mixed.extend(mobius(5).iter().map(|t| t.map(|v| v + off + 1000)));
        mixed.shuffle(&mut rng);
        let mut cases = vec![sphere, shuffled, mixed, mobius(3)];
        for _ in 0..50 {
            let (n, faces) = (rng.random_range(3..40u32), rng.random_range(1..200));
            cases.push(random_soup(&mut rng, n, faces));
        }
        for tris in &cases {
            let stats = edge_stats(tris);
            let want = by_one_walk(&stats);
            for pieces in [1, 2, 3, 7, 64] {
                let pieces = pieces.min(tris.len());
                assert_eq!(
                    patches_in(&stats, pieces),
                    want,
                    "{} faces, {pieces} pieces",
                    tris.len()
                );
            }
        }
        assert!(by_one_walk(&edge_stats(&cases[2])).conflicts > 0, "the strips disagree");
    }
}
