//! Evenly spread surface samples and their nearest-sample lookup, for the `dnaas` profile's
//! sampler (reference §6.3): trimesh's `sample_surface_even(mesh, n)` as the version of
//! Dex-Net behind DNaaS called it. `3 n` points are drawn uniformly by area; in draw order a
//! point closer than `r = sqrt(area / (3 n))` to a point kept before it is dropped; the first
//! `n` kept are the samples. Each sample carries the normal of the face it was drawn on.
//!
//! Every chunk of a round rebuilds the same set from one random stream of the round, so the
//! set never depends on the chunking; [`EvenCache`] keeps the last few sets of a mesh so that
//! the chunks of one round in one process draw it once.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use std::sync::{Arc, Mutex};

use crate::math::{Point3, Vec3};
use crate::object::ObjectModel;
use crate::sample::SurfaceTable;
use crate::seed::{Stage, rng_for};

/// Draws per requested sample before thinning (trimesh's factor).
const OVERSAMPLE: usize = 3;

/// The stream index of a round's whole draw (per-point streams use `0..n`).
const ROUND_STREAM: u64 = u64::MAX;

/// Sets kept per mesh (a round's sample tasks arrive together; a job has a few rounds).
const CACHED_SETS: usize = 8;

/// What a set of even samples is drawn for: `(seed, round, count)`.
type SetKey = (u64, u32, usize);

/// The even samples drawn on one mesh, by [`SetKey`], most recent last. A set is a pure
/// function of its key and the mesh, so a hit never changes a result.
#[derive(Debug, Default)]
pub(crate) struct EvenCache {
    sets: Mutex<Vec<(SetKey, Arc<EvenSamples>)>>,
}

impl Clone for EvenCache {
    fn clone(&self) -> EvenCache {
        let sets = self.sets.lock().map(|s| s.clone()).unwrap_or_default();
        EvenCache { sets: Mutex::new(sets) }
    }
}

impl EvenCache {
    /// The samples of `round` for `seed` on `object` (whose table is `table`), drawn on the
    /// first request. Drawing happens outside the lock; two callers racing on one key both
    /// draw the same set and one copy is kept.
    pub(crate) fn get(
        &self,
        object: &ObjectModel,
        table: &SurfaceTable,
        seed: u64,
        round: u32,
        count: usize,
    ) -> Arc<EvenSamples> {
        let key = (seed, round, count);
        let find = |sets: &[(SetKey, Arc<EvenSamples>)]| {
            sets.iter().find(|(k, _)| *k == key).map(|(_, s)| Arc::clone(s))
        };
        if let Some(s) = self.sets.lock().ok().and_then(|sets| find(&sets)) {
            return s;
        }
        let drawn = Arc::new(EvenSamples::draw(object, table, seed, round, count));
        if let Ok(mut sets) = self.sets.lock() {
            if let Some(s) = find(&sets) {
                return s;
            }
            if sets.len() >= CACHED_SETS {
                sets.remove(0);
            }
            sets.push((key, Arc::clone(&drawn)));
        }
        drawn
    }
}

/// One round's evenly spread samples, indexed for nearest-sample queries.
#[derive(Debug, Clone)]
pub(crate) struct EvenSamples {
    /// Sample positions, in kept order.
    pub(crate) points: Vec<Point3>,
    /// Outward normal of each sample's face.
    pub(crate) normals: Vec<Vec3>,
    /// The thinning radius (also the grid's cell size).
    pub(crate) radius: f64,
    grid: HashMap<u64, Vec<u32>, BuildHasherDefault<KeyHasher>>,
}

/// The grid's key of a cell: its three indices mixed into one word. Two cells may share a
/// key; a lookup then also sees the other cell's samples, which the distance test discards.
fn cell_key([x, y, z]: [i64; 3]) -> u64 {
    (x as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
        ^ (y as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f)
        ^ (z as u64).wrapping_mul(0x1656_67b1_9e37_79f9)
}

/// The keys are mixed already ([`cell_key`]): hashing one is taking it.
#[derive(Default)]
struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ u64::from(b)).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        }
    }

    fn write_u64(&mut self, key: u64) {
        self.0 = key;
    }
}

impl EvenSamples {
    /// The samples of `round` for `seed`: at most `count` (fewer when thinning leaves fewer).
    pub(crate) fn draw(
        object: &ObjectModel,
        table: &SurfaceTable,
        seed: u64,
        round: u32,
        count: usize,
    ) -> EvenSamples {
        let area = table.total();
        let radius =
            if count > 0 && area > 0.0 { (area / (OVERSAMPLE * count) as f64).sqrt() } else { 0.0 };
        let mut out = EvenSamples {
            points: Vec::with_capacity(count),
            normals: Vec::with_capacity(count),
            radius,
            grid: HashMap::default(),
        };
        if radius <= 0.0 || !radius.is_finite() {
            return out;
        }
        let mut rng = rng_for(seed, Stage::SurfacePoint, round, ROUND_STREAM);
        for _ in 0..OVERSAMPLE * count {
            if out.points.len() >= count {
                break;
            }
            let (face, p) = table.draw(object, &mut rng);
            let n = object.normal(face);
            if n == Vec3::zeros() {
                continue;
            }
            if out.nearest_within(&p, radius).is_none() {
                out.insert(p, n);
            }
        }
        out
    }

    fn cell(&self, p: &Point3) -> [i64; 3] {
        [p.x, p.y, p.z].map(|c| (c / self.radius).floor() as i64)
    }

    fn insert(&mut self, p: Point3, n: Vec3) {
        let i = self.points.len() as u32;
        let c = self.cell(&p);
        self.points.push(p);
        self.normals.push(n);
        self.grid.entry(cell_key(c)).or_default().push(i);
    }

    /// The nearest sample to `p` within `max` (cells within `ceil(max / radius)`), ties to
    /// the lower index.
    fn nearest_within(&self, p: &Point3, max: f64) -> Option<(u32, f64)> {
        let reach = (max / self.radius).ceil().max(1.0) as i64;
        let c = self.cell(p);
        let mut best: Option<(u32, f64)> = None;
        for dx in -reach..=reach {
            for dy in -reach..=reach {
                for dz in -reach..=reach {
                    let key = cell_key([c[0] + dx, c[1] + dy, c[2] + dz]);
                    let Some(list) = self.grid.get(&key) else {
                        continue;
                    };
                    for &i in list {
                        let d = (self.points[i as usize] - p).norm();
                        let better = match best {
                            None => true,
                            Some((bi, bd)) => d < bd || (d == bd && i < bi),
                        };
                        if d < max && better {
                            best = Some((i, d));
                        }
                    }
                }
            }
        }
        best
    }

    /// The sample nearest to `p` (searching ever wider shells of cells), or `None` when there
    /// are no samples.
    pub(crate) fn nearest(&self, p: &Point3) -> Option<u32> {
        if self.points.is_empty() {
            return None;
        }
        let mut reach = self.radius;
        loop {
            if let Some((i, _)) = self.nearest_within(p, reach) {
                return Some(i);
            }
            // Every sample is within the grid's extent: doubling ends after a few rounds.
            reach *= 2.0;
            if reach > 1e6 * self.radius {
                return self.brute_nearest(p);
            }
        }
    }

    fn brute_nearest(&self, p: &Point3) -> Option<u32> {
        (0..self.points.len() as u32).min_by(|&a, &b| {
            let da = (self.points[a as usize] - p).norm();
            let db = (self.points[b as usize] - p).norm();
            da.total_cmp(&db).then(a.cmp(&b))
        })
    }
}

#[cfg(test)]
mod tests {
    use rand::Rng;

    use super::*;
    use crate::shapes::cuboid;

    fn samples(count: usize) -> (ObjectModel, EvenSamples) {
        let object = ObjectModel::new(&cuboid(0.02, 0.04, 0.1)).unwrap();
        let table = SurfaceTable::new(&object);
        let s = EvenSamples::draw(&object, &table, 7, 0, count);
        (object, s)
    }

    #[test]
    fn samples_are_on_the_surface_and_no_two_closer_than_the_radius() {
        let (_, s) = samples(2000);
        // A 0.0136 m² box: r = sqrt(A / 6000) = 1.5 mm; thinning keeps about 2000 of 6000.
        assert!(s.points.len() > 1500, "{}", s.points.len());
        assert!((s.radius - (0.0136f64 / 6000.0).sqrt()).abs() < 1e-12);
        let h = [0.01, 0.02, 0.05];
        for (p, n) in s.points.iter().zip(&s.normals) {
            assert!((0..3).any(|i| (p[i].abs() - h[i]).abs() < 1e-6), "{p:?} off the box");
            assert!((n.norm() - 1.0).abs() < 1e-9);
        }
        for (i, a) in s.points.iter().enumerate() {
            for b in &s.points[i + 1..] {
                assert!((a - b).norm() >= s.radius, "two samples {} apart", (a - b).norm());
            }
        }
    }

    #[test]
    fn nearest_is_the_brute_force_nearest() {
        let (_, s) = samples(500);
        let mut rng = rng_for(3, Stage::Antipodal, 0, 0);
        for _ in 0..300 {
            let p = Point3::new(
                rng.random_range(-0.03..0.03),
                rng.random_range(-0.05..0.05),
                rng.random_range(-0.1..0.1),
            );
            assert_eq!(s.nearest(&p), s.brute_nearest(&p), "at {p:?}");
        }
    }

    #[test]
    fn the_cache_hands_out_one_set_per_key_and_forgets_the_oldest() {
        let (object, _) = samples(10);
        let table = SurfaceTable::new(&object);
        let cache = EvenCache::default();
        let a = cache.get(&object, &table, 7, 0, 300);
        assert!(Arc::ptr_eq(&a, &cache.get(&object, &table, 7, 0, 300)));
        assert_eq!(a.points, EvenSamples::draw(&object, &table, 7, 0, 300).points);
        for round in 1..=CACHED_SETS as u32 {
            cache.get(&object, &table, 7, round, 300);
        }
        let again = cache.get(&object, &table, 7, 0, 300);
        assert!(!Arc::ptr_eq(&a, &again), "round 0 was the oldest of {CACHED_SETS} + 1");
        assert_eq!(a.points, again.points);
    }

    #[test]
    fn the_same_round_gives_the_same_samples_and_another_round_others() {
        let (object, a) = samples(300);
        let table = SurfaceTable::new(&object);
        let b = EvenSamples::draw(&object, &table, 7, 0, 300);
        assert_eq!(a.points, b.points);
        let c = EvenSamples::draw(&object, &table, 7, 1, 300);
        assert_ne!(a.points, c.points);
    }
}
