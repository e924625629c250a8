//! Canonicalising the vertex set: welding bit-identical positions, dropping degenerate faces
//! (fewer than 3 distinct vertices, or zero area relative to the bounding box), and
//! renumbering vertices in order of first use by the faces (which also drops unreferenced
//! vertices). Renumbering by first use makes the canonical mesh, and so its hash, independent
//! of the order and multiplicity of vertex records in the file: an OBJ and an STL of the same
//! triangles give the same mesh.

use std::collections::HashMap;

use crate::math::Point3;

/// A face is degenerate when its area is below this fraction of the squared bounding-box
/// diagonal.
pub(crate) const RELATIVE_AREA_EPS: f64 = 1e-12;

/// Merges vertices whose coordinates are bit-identical, keeping the first occurrence's
/// position in the vertex order. Returns the unique positions and the remapped triangles.
pub(crate) fn weld(positions: &[Point3], triangles: &[[u32; 3]]) -> (Vec<Point3>, Vec<[u32; 3]>) {
    // Lookups only; the output order is the record order, not the map's.
    let mut first: HashMap<[u64; 3], u32> = HashMap::with_capacity(positions.len());
    let mut unique = Vec::with_capacity(positions.len());
    let remap: Vec<u32> = positions
        .iter()
        .map(|p| {
            let key = [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
            *first.entry(key).or_insert_with(|| {
                unique.push(*p);
                (unique.len() - 1) as u32 // < positions.len() <= u32 range (builder limits)
            })
        })
        .collect();
    let tris = triangles
        .iter()
        .map(|t| [remap[t[0] as usize], remap[t[1] as usize], remap[t[2] as usize]])
        .collect();
    (unique, tris)
}

/// Keeps the faces with three distinct vertices and an area of at least
/// [`RELATIVE_AREA_EPS`] times the squared diagonal of the referenced vertices' bounding box.
/// Returns the kept faces and the number dropped.
pub(crate) fn drop_degenerate(
    positions: &[Point3],
    triangles: &[[u32; 3]],
) -> (Vec<[u32; 3]>, usize) {
    let distinct: Vec<[u32; 3]> =
        triangles.iter().copied().filter(|&[a, b, c]| a != b && b != c && a != c).collect();
    let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut hi = -lo;
    for t in &distinct {
        for &i in t {
            let p = &positions[i as usize];
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
    }
    let diag2 = if distinct.is_empty() { 0.0 } else { (hi - lo).norm_squared() };
    let min_area = RELATIVE_AREA_EPS * diag2;
    let kept: Vec<[u32; 3]> = distinct
        .into_iter()
        .filter(|&[a, b, c]| {
            let (pa, pb, pc) =
                (positions[a as usize], positions[b as usize], positions[c as usize]);
            let area = 0.5 * (pb - pa).cross(&(pc - pa)).norm();
            area > 0.0 && area >= min_area
        })
        .collect();
    let dropped = triangles.len() - kept.len();
    (kept, dropped)
}

/// Renumbers vertices in order of first use by `triangles` (face order, then corner order)
/// and drops the unreferenced ones. Returns the new positions and triangles.
pub(crate) fn renumber_by_first_use(
    positions: &[Point3],
    triangles: &[[u32; 3]],
) -> (Vec<Point3>, Vec<[u32; 3]>) {
    const UNSEEN: u32 = u32::MAX;
    let mut remap = vec![UNSEEN; positions.len()];
    let mut out = Vec::new();
    let tris = triangles
        .iter()
        .map(|t| {
            t.map(|i| {
                let r = &mut remap[i as usize];
                if *r == UNSEEN {
                    *r = out.len() as u32; // < positions.len()
                    out.push(positions[i as usize]);
                }
                *r
            })
        })
        .collect();
    (out, tris)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64, z: f64) -> Point3 {
        Point3::new(x, y, z)
    }

    #[test]
    fn weld_keeps_first_occurrence_order() {
        let pos = [p(1.0, 0.0, 0.0), p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0), p(0.0, 1.0, 0.0)];
        let (u, t) = weld(&pos, &[[0, 1, 3], [2, 3, 1]]);
        assert_eq!(u, vec![pos[0], pos[1], pos[3]]);
        assert_eq!(t, vec![[0, 1, 2], [0, 2, 1]]);
    }

    #[test]
    fn degenerate_faces_are_dropped() {
        let pos = [p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0), p(2.0, 0.0, 0.0), p(0.0, 1.0, 0.0)];
        let (kept, dropped) = drop_degenerate(&pos, &[[0, 1, 3], [0, 1, 2], [1, 1, 3]]);
        assert_eq!((kept, dropped), (vec![[0, 1, 3]], 2));
        // A sliver of area 1e-14 in a unit box: below 1e-12 * diag^2 = 3e-12.
        let sliver = [p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0), p(0.5, 2e-14, 0.0), p(1.0, 1.0, 1.0)];
        let (kept, dropped) = drop_degenerate(&sliver, &[[0, 1, 2], [0, 1, 3]]);
        assert_eq!((kept, dropped), (vec![[0, 1, 3]], 1));
    }

    #[test]
    fn renumbering_follows_first_use_and_drops_unreferenced() {
        let pos = [p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0), p(9.0, 9.0, 9.0), p(0.0, 1.0, 0.0)];
        let (u, t) = renumber_by_first_use(&pos, &[[3, 1, 0]]);
        assert_eq!(u, vec![pos[3], pos[1], pos[0]]);
        assert_eq!(t, vec![[0, 1, 2]]);
    }
}
