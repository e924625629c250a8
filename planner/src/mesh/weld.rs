//! Canonicalising the vertex set: welding bit-identical positions, dropping degenerate faces
//! (fewer than 3 distinct vertices, or zero area relative to the bounding box), and
//! renumbering vertices in order of first use by the faces (which also drops unreferenced
//! vertices). Renumbering by first use makes the canonical mesh, and so its hash, independent
//! of the order and multiplicity of vertex records in the file: an OBJ and an STL of the same
//! triangles give the same mesh.

use rayon::prelude::*;

use crate::math::Point3;

/// A face is degenerate when its area is below this fraction of the squared bounding-box
/// diagonal.
pub(crate) const RELATIVE_AREA_EPS: f64 = 1e-12;

/// Merges vertices whose coordinates are bit-identical, keeping the first occurrence's
/// position in the vertex order. Returns the unique positions and the remapped triangles.
///
/// By bucketing, not by a hash table: the records are counting-sorted into a bucket per
/// one or two records by the high bits of a 64-bit mix of their bit pattern
/// ([`mix3`](crate::math::mix3)), each bucket holding more than one record is sorted by
/// (bit pattern, record), and each run of equal patterns points at its first record; one
/// pass in record order then numbers the first records. Equal patterns share a bucket; a
/// file made so that many patterns share one costs a sort of that bucket, so no input can
/// make it slower than a sort.
pub(crate) fn weld(positions: &[Point3], triangles: Vec<[u32; 3]>) -> (Vec<Point3>, Vec<[u32; 3]>) {
    weld_by(positions, triangles, crate::math::mix3)
}

/// The bit pattern of a position.
#[inline]
fn bits(p: &Point3) -> [u64; 3] {
    [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]
}

/// [`weld`] with the mix as a parameter (a test puts every record in one bucket).
fn weld_by(
    positions: &[Point3],
    mut triangles: Vec<[u32; 3]>,
    mix: fn([u64; 3]) -> u64,
) -> (Vec<Point3>, Vec<[u32; 3]>) {
    let n = positions.len();
    // One bucket per one or two records (at least 2, at most 2^24), by the mix's high bits.
    let bucket_bits = n.next_power_of_two().trailing_zeros().saturating_sub(1).clamp(1, 24);
    let bucket = |m: u64| (m >> (64 - bucket_bits)) as usize;
    let mixes: Vec<u64> = positions.par_iter().map(|p| mix(bits(p))).collect();
    let mut start = vec![0u32; (1 << bucket_bits) + 1];
    for &m in &mixes {
        start[bucket(m) + 1] += 1;
    }
    for b in 0..1 << bucket_bits {
        start[b + 1] += start[b];
    }
    let mut fill = start.clone();
    // Records by bucket, each bucket in record order (i < u32::MAX: the builder's limit).
    let mut order = vec![0u32; n];
    for (i, &m) in mixes.iter().enumerate() {
        let at = &mut fill[bucket(m)];
        order[*at as usize] = i as u32;
        *at += 1;
    }
    drop(mixes);
    // A record alone in its bucket is the first of its pattern.
    let mut first: Vec<u32> = (0..n as u32).collect();
    let same = |i: &u32, j: &u32| bits(&positions[*i as usize]) == bits(&positions[*j as usize]);
    for w in start.windows(2) {
        let (lo, hi) = (w[0] as usize, w[1] as usize);
        if hi - lo < 2 {
            continue;
        }
        // By pattern, then record: each run of equal patterns is led by its first record.
        let records = &mut order[lo..hi];
        records.sort_unstable_by_key(|&i| (bits(&positions[i as usize]), i));
        for run in records.chunk_by(same) {
            for &i in &run[1..] {
                first[i as usize] = run[0];
            }
        }
    }
    let mut remap = vec![0u32; n];
    let mut unique = Vec::with_capacity(n);
    for (i, &f) in first.iter().enumerate() {
        remap[i] = if f as usize == i {
            unique.push(positions[i]);
            (unique.len() - 1) as u32
        } else {
            remap[f as usize] // f < i: numbered already
        };
    }
    triangles.par_iter_mut().for_each(|t| *t = t.map(|i| remap[i as usize]));
    (unique, triangles)
}

/// Keeps the faces with three distinct vertices and an area of at least
/// [`RELATIVE_AREA_EPS`] times the squared diagonal of the referenced vertices' bounding box.
/// Returns the kept faces and the number dropped.
pub(crate) fn drop_degenerate(
    positions: &[Point3],
    mut triangles: Vec<[u32; 3]>,
) -> (Vec<[u32; 3]>, usize) {
    let is_distinct = |&[a, b, c]: &[u32; 3]| a != b && b != c && a != c;
    let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut hi = -lo;
    let mut any = false;
    for t in triangles.iter().filter(|t| is_distinct(t)) {
        any = true;
        for &i in t {
            let p = &positions[i as usize];
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
    }
    let diag2 = if any { (hi - lo).norm_squared() } else { 0.0 };
    let min_area = RELATIVE_AREA_EPS * diag2;
    let before = triangles.len();
    triangles.retain(|t| {
        let [pa, pb, pc] = t.map(|i| positions[i as usize]);
        let area = is_distinct(t).then(|| 0.5 * (pb - pa).cross(&(pc - pa)).norm());
        area.is_some_and(|area| area > 0.0 && area >= min_area)
    });
    let dropped = before - triangles.len();
    (triangles, dropped)
}

/// Renumbers vertices in order of first use by `triangles` (face order, then corner order)
/// and drops the unreferenced ones. Returns the new positions and triangles.
pub(crate) fn renumber_by_first_use(
    positions: &[Point3],
    mut triangles: Vec<[u32; 3]>,
) -> (Vec<Point3>, Vec<[u32; 3]>) {
    const UNSEEN: u32 = u32::MAX;
    let mut remap = vec![UNSEEN; positions.len()];
    let mut out = Vec::with_capacity(positions.len());
    for t in &mut triangles {
        for i in t {
            let r = &mut remap[*i as usize];
            if *r == UNSEEN {
                *r = out.len() as u32; // < positions.len()
                out.push(positions[*i as usize]);
            }
            *i = *r;
        }
    }
    (out, triangles)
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
        let (u, t) = weld(&pos, vec![[0, 1, 3], [2, 3, 1]]);
        assert_eq!(u, vec![pos[0], pos[1], pos[3]]);
        assert_eq!(t, vec![[0, 1, 2], [0, 2, 1]]);
    }

    /// Welding equals the first-occurrence map a hash table gives, on records with many
    /// repeats (an STL-like soup) and `-0.0` kept apart from `0.0` (the builder merges them
    /// before welding).
    #[test]
    fn weld_equals_a_first_occurrence_map() {
        use std::collections::HashMap;
        let mut pos = Vec::new();
        for i in 0..3000u32 {
            let k = (i * 7919) % 500;
            pos.push(p(k as f64 * 0.25, (k % 7) as f64, if k % 11 == 0 { -0.0 } else { 1.0 }));
        }
        let tris: Vec<[u32; 3]> = (0..1000).map(|t| [3 * t, 3 * t + 1, 3 * t + 2]).collect();
        let mut seen: HashMap<[u64; 3], u32> = HashMap::new();
        let mut unique = Vec::new();
        let remap: Vec<u32> = pos
            .iter()
            .map(|q| {
                *seen.entry([q.x.to_bits(), q.y.to_bits(), q.z.to_bits()]).or_insert_with(|| {
                    unique.push(*q);
                    unique.len() as u32 - 1
                })
            })
            .collect();
        let want: Vec<[u32; 3]> = tris.iter().map(|t| t.map(|i| remap[i as usize])).collect();
        let want = (unique, want);
        assert_eq!(weld(&pos, tris.clone()), want);
        // Whatever the mix: every record in one bucket, or the 500 patterns in a few
        // buckets (sorted by pattern within them).
        assert_eq!(weld_by(&pos, tris.clone(), |_| 7), want, "one bucket");
        assert_eq!(
            weld_by(&pos, tris.clone(), |b| crate::math::mix3(b) | (u64::MAX >> 3)),
            want,
            "eight"
        );
    }

    #[test]
    fn degenerate_faces_are_dropped() {
        let pos = [p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0), p(2.0, 0.0, 0.0), p(0.0, 1.0, 0.0)];
        let (kept, dropped) = drop_degenerate(&pos, vec![[0, 1, 3], [0, 1, 2], [1, 1, 3]]);
        assert_eq!((kept, dropped), (vec![[0, 1, 3]], 2));
        // A sliver of area 1e-14 in a unit box: below 1e-12 * diag^2 = 3e-12.
        let sliver = [p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0), p(0.5, 2e-14, 0.0), p(1.0, 1.0, 1.0)];
        let (kept, dropped) = drop_degenerate(&sliver, vec![[0, 1, 2], [0, 1, 3]]);
        assert_eq!((kept, dropped), (vec![[0, 1, 3]], 1));
    }

    #[test]
    fn renumbering_follows_first_use_and_drops_unreferenced() {
        let pos = [p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0), p(9.0, 9.0, 9.0), p(0.0, 1.0, 0.0)];
        let (u, t) = renumber_by_first_use(&pos, vec![[3, 1, 0]]);
        assert_eq!(u, vec![pos[3], pos[1], pos[0]]);
        assert_eq!(t, vec![[0, 1, 2]]);
    }
}
