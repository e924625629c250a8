//! Triangle lists for the topology and winding tests: random soups (triangles of three
//! distinct corners drawn from a few vertices, so that edges are shared by one, two or many
//! faces) and a Möbius strip (non-orientable).

use rand::Rng;

/// `faces` triangles over vertices `0..vertices` (at least 3), each with distinct corners.
pub(crate) fn random_soup(rng: &mut impl Rng, vertices: u32, faces: usize) -> Vec<[u32; 3]> {
    (0..faces)
        .map(|_| {
            loop {
                let t = [0; 3].map(|_| rng.random_range(0..vertices));
                if t[0] != t[1] && t[1] != t[2] && t[0] != t[2] {
                    break t;
                }
            }
        })
        .collect()
}

/// The faces of a Möbius strip of `n` quads on vertices `0..2n` (vertex `2i + s` at step `i`
/// on side `s`; the last quad joins the first with its sides swapped): non-orientable, one
/// edge disagrees on any walk.
pub(crate) fn mobius(n: u32) -> Vec<[u32; 3]> {
    let mut tris = Vec::new();
    for i in 0..n {
        let (a, b) = (2 * i, 2 * i + 1);
        let (c, d) = if i + 1 == n { (1, 0) } else { (2 * i + 2, 2 * i + 3) };
        tris.push([a, b, c]);
        tris.push([b, d, c]);
    }
    tris
}
