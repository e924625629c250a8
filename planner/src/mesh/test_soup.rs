//! Random triangle soups for the topology and winding tests: triangles of three distinct
//! corners drawn from a few vertices, so that edges are shared by one, two or many faces.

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
