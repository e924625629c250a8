//! Evenly spread surface samples and their nearest-sample lookup, for the `dnaas` profile's
//! sampler (reference §6.3): trimesh's `sample_surface_even(mesh, n)` as the version of
//! Dex-Net behind DNaaS called it. `3 n` points are drawn uniformly by area; in draw order a
//! point closer than `r = sqrt(area / (3 n))` to a point kept before it is dropped; the first
//! `n` kept are the samples. Each sample carries the normal of the face it was drawn on.
//!
//! Every chunk of a round rebuilds the same set from one random stream of the round, so the
//! set never depends on the chunking; [`EvenCache`] keeps the last few sets of a mesh so that
//! the chunks of one round in one process draw it once.

use std::sync::{Arc, Mutex};

use rayon::prelude::*;

use crate::math::{Point3, Vec3};
use crate::object::ObjectModel;
use crate::sample::SurfaceTable;
use crate::seed::{Stage, rng_for};

/// Draws per requested sample before thinning (trimesh's factor).
const OVERSAMPLE: usize = 3;

/// The stream index of a round's whole draw (per-point streams use `0..n`).
const ROUND_STREAM: u64 = u64::MAX;

/// Draws per parallel block.
const DRAW_BLOCK: usize = 2048;

/// Draws per stretch of the thinning's parallel pre-test.
const THIN_STRETCH: usize = 512;

/// Stream words one draw takes ([`SurfaceTable::draw`]: three f64s, two words each).
const WORDS_PER_DRAW: u128 = 6;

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
    /// The thinning radius.
    pub(crate) radius: f64,
    /// The samples by cell, for nearest-sample queries.
    lookup: Cells,
}

/// Cells per thinning radius of the lookup grid's cells: a surface point's nearest sample
/// is mostly within two radii (samples are one to two radii apart), so most queries end
/// in the 27 cells around the point's own.
const LOOKUP_CELL: f64 = 2.0;

/// The grid's key of a cell: its three indices mixed into one word. Two cells may share a
/// key; a lookup then also sees the other cell's samples, which the distance test discards.
fn cell_key([x, y, z]: [i64; 3]) -> u64 {
    crate::math::mix3([x as u64, y as u64, z as u64])
}

/// The samples by cell: an open-addressing table from cell key to the cell's latest
/// sample, and a chain from each sample to the previous one in its cell. No allocation
/// per cell, one probe per lookup.
#[derive(Debug, Clone, Default)]
struct CellGrid {
    /// `(key, latest sample + 1)`; 0 marks a free slot.
    slots: Vec<(u64, u32)>,
    /// Per sample: the previous sample of its cell, plus one (0: none).
    prev: Vec<u32>,
}

impl CellGrid {
    /// A grid for up to `count` samples.
    fn with_capacity(count: usize) -> CellGrid {
        let size = (2 * count.max(32)).next_power_of_two();
        CellGrid { slots: vec![(0, 0); size], prev: Vec::with_capacity(count) }
    }

    /// The slot of `key`: its own, or the free one where it would go.
    #[inline]
    fn slot(&self, key: u64) -> usize {
        let mask = self.slots.len() - 1;
        let mut i = (key.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 32) as usize & mask;
        while self.slots[i].1 != 0 && self.slots[i].0 != key {
            i = (i + 1) & mask;
        }
        i
    }

    /// Adds sample `i` (the next index) to the cell `key`.
    fn insert(&mut self, key: u64, i: u32) {
        if 2 * (self.prev.len() + 1) > self.slots.len() {
            self.grow();
        }
        let s = self.slot(key);
        self.prev.push(self.slots[s].1);
        self.slots[s] = (key, i + 1);
    }

    fn grow(&mut self) {
        let size = 2 * self.slots.len();
        let old = std::mem::replace(&mut self.slots, vec![(0, 0); size]);
        for (key, head) in old {
            if head != 0 {
                let s = self.slot(key);
                self.slots[s] = (key, head);
            }
        }
    }

    /// Calls `f` on each sample of cell `key` until it returns `true`; whether it did.
    #[inline]
    fn any_in(&self, key: u64, mut f: impl FnMut(u32) -> bool) -> bool {
        let mut next = self.slots[self.slot(key)].1;
        while next != 0 {
            let i = next - 1;
            if f(i) {
                return true;
            }
            next = self.prev[i as usize];
        }
        false
    }
}

/// Samples by cube cell of one size.
#[derive(Debug, Clone, Default)]
struct Cells {
    size: f64,
    table: CellGrid,
}

impl Cells {
    /// Cells of edge `size` for up to `count` samples.
    fn new(size: f64, count: usize) -> Cells {
        Cells { size, table: CellGrid::with_capacity(count) }
    }

    fn cell(&self, p: &Point3) -> [i64; 3] {
        [p.x, p.y, p.z].map(|c| (c / self.size).floor() as i64)
    }

    /// Adds sample `i` (the next index) at `p`.
    fn insert(&mut self, p: &Point3, i: u32) {
        self.table.insert(cell_key(self.cell(p)), i);
    }

    /// Forgets every sample (the cells keep their size and their room).
    fn clear(&mut self) {
        self.table.slots.fill((0, 0));
        self.table.prev.clear();
    }

    /// Calls `visit(sample, bound)` for the samples of the cells within `ceil(max / size)`
    /// of `p`'s whose box lies nearer than `bound` (starting at `max`; `visit` may lower
    /// it), own cell first; stops, returning `true`, when `visit` returns `true`.
    fn visit(&self, p: &Point3, max: f64, mut visit: impl FnMut(u32, &mut f64) -> bool) -> bool {
        let reach = (max / self.size).ceil().max(1.0) as i64;
        let c = self.cell(p);
        let mut bound = max;
        if self.table.any_in(cell_key(c), |i| visit(i, &mut bound)) {
            return true;
        }
        // Where `p` sits in its cell, per axis, kept inside [0, size].
        let r = self.size;
        let f: [f64; 3] = std::array::from_fn(|k| (p[k] - c[k] as f64 * r).clamp(0.0, r));
        let margin = 1e-6 * r;
        let gap = |k: usize, d: i64| -> f64 {
            let g = match d {
                0 => 0.0,
                d if d > 0 => d as f64 * r - f[k],
                d => f[k] + (-d - 1) as f64 * r,
            };
            (g - margin).max(0.0)
        };
        for dx in -reach..=reach {
            let gx = gap(0, dx);
            for dy in -reach..=reach {
                let gxy = gx * gx + gap(1, dy).powi(2);
                for dz in -reach..=reach {
                    if dx == 0 && dy == 0 && dz == 0 {
                        continue;
                    }
                    if gxy + gap(2, dz).powi(2) >= bound * bound {
                        continue;
                    }
                    let key = cell_key([c[0] + dx, c[1] + dy, c[2] + dz]);
                    if self.table.any_in(key, |i| visit(i, &mut bound)) {
                        return true;
                    }
                }
            }
        }
        false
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
            lookup: Cells::default(),
        };
        if radius <= 0.0 || !radius.is_finite() {
            return out;
        }
        // The draws, in parallel blocks: draw `k` takes words `6k..6k + 6` of the round's
        // stream (three f64s of two words each), wherever it is computed.
        let rng = rng_for(seed, Stage::SurfacePoint, round, ROUND_STREAM);
        let total = OVERSAMPLE * count;
        let blocks: Vec<Vec<(u32, Point3)>> = (0..total.div_ceil(DRAW_BLOCK))
            .into_par_iter()
            .map(|b| {
                let mut rng = rng.clone();
                rng.set_word_pos(WORDS_PER_DRAW * (b * DRAW_BLOCK) as u128);
                let n = DRAW_BLOCK.min(total - b * DRAW_BLOCK);
                (0..n).map(|_| table.draw(object, &mut rng)).collect()
            })
            .collect();
        // The thinning, in draw order, on cells of the radius: a draw is kept when no
        // sample kept before it lies within the radius. Each stretch of draws is first
        // tested in parallel against the samples kept before the stretch (their cells are
        // only read then); a draw that passes is then tested, in order, against the
        // samples kept from the stretch so far (cells of their own, small), so every draw
        // meets exactly the test of one pass in order.
        let draws: Vec<(u32, Point3)> = blocks.into_iter().flatten().collect();
        let mut thin = Cells::new(radius, count);
        let mut recent = Cells::new(radius, THIN_STRETCH);
        'stretches: for stretch in draws.chunks(THIN_STRETCH) {
            let points = &out.points;
            let open: Vec<bool> = stretch
                .par_iter()
                .map(|(face, p)| {
                    object.normal(*face) != Vec3::zeros()
                        && !thin.visit(p, radius, |i, _| (points[i as usize] - p).norm() < radius)
                })
                .collect();
            let before = out.points.len();
            recent.clear();
            for (&(face, p), open) in stretch.iter().zip(open) {
                if out.points.len() >= count {
                    break 'stretches;
                }
                let kept = &out.points[before..];
                if open && !recent.visit(&p, radius, |i, _| (kept[i as usize] - p).norm() < radius)
                {
                    recent.insert(&p, kept.len() as u32); // < THIN_STRETCH
                    out.points.push(p);
                    out.normals.push(object.normal(face));
                }
            }
            for (i, p) in out.points.iter().enumerate().skip(before) {
                thin.insert(p, i as u32); // < count
            }
        }
        out.lookup = Cells::new(LOOKUP_CELL * radius, out.points.len());
        for (i, p) in out.points.iter().enumerate() {
            out.lookup.insert(p, i as u32);
        }
        out
    }

    /// The nearest sample to `p` within `max` (lookup cells within `ceil(max / size)`), ties to
    /// the lower index. `p`'s own cell is searched first; a cell is skipped when its box
    /// is no nearer than the best found so far, which cannot change the answer (the box
    /// distance is taken a little short, so rounding never skips a cell that holds it).
    fn nearest_within(&self, p: &Point3, max: f64) -> Option<(u32, f64)> {
        let mut best: Option<(u32, f64)> = None;
        self.lookup.visit(p, max, |i, bound| {
            let d = (self.points[i as usize] - p).norm();
            let better = match best {
                None => true,
                Some((bi, bd)) => d < bd || (d == bd && i < bi),
            };
            if d < max && better {
                best = Some((i, d));
                *bound = d;
            }
            false
        });
        best
    }

    /// The sample nearest to `p` (searching ever wider shells of cells), or `None` when there
    /// are no samples.
    pub(crate) fn nearest(&self, p: &Point3) -> Option<u32> {
        if self.points.is_empty() {
            return None;
        }
        let mut reach = self.lookup.size;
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
        // Next to the samples, where the first cell searched usually holds the answer and
        // the others are skipped; and halfway between neighbours, where ties are likeliest.
        for (k, a) in s.points.iter().enumerate().take(200) {
            let b = s.points[(k * 7 + 3) % s.points.len()];
            for p in [a + Vec3::new(1e-5, -2e-5, 3e-6), nalgebra::center(a, &b)] {
                assert_eq!(s.nearest(&p), s.brute_nearest(&p), "at {p:?}");
            }
        }
    }

    /// The cell table keeps every sample of every cell through growth and probing, and
    /// sees nothing in a cell it never filled.
    #[test]
    fn the_cell_table_holds_every_sample_through_growth() {
        let mut g = CellGrid::with_capacity(1);
        let key = |i: u32| cell_key([i as i64 % 37, i as i64 / 37, -(i as i64 % 5)]);
        for i in 0..3000u32 {
            g.insert(key(i), i);
        }
        for i in 0..3000u32 {
            let mut seen = Vec::new();
            g.any_in(key(i), |j| {
                seen.push(j);
                false
            });
            let want: Vec<u32> = (0..3000).rev().filter(|&j| key(j) == key(i)).collect();
            assert_eq!(seen, want);
        }
        assert!(!g.any_in(cell_key([1000, 1000, 1000]), |_| true));
    }

    /// The grid's thinning keeps exactly the draws a brute-force pass over every kept point
    /// keeps.
    #[test]
    fn thinning_keeps_what_a_brute_force_pass_keeps() {
        let object = ObjectModel::new(&crate::shapes::icosphere(0.03, 3)).unwrap();
        let table = SurfaceTable::new(&object);
        let count = 700;
        let s = EvenSamples::draw(&object, &table, 11, 2, count);
        let mut rng = rng_for(11, Stage::SurfacePoint, 2, ROUND_STREAM);
        let mut kept: Vec<Point3> = Vec::new();
        for _ in 0..OVERSAMPLE * count {
            if kept.len() >= count {
                break;
            }
            let (_, p) = table.draw(&object, &mut rng);
            if kept.iter().all(|q| (q - p).norm() >= s.radius) {
                kept.push(p);
            }
        }
        assert_eq!(s.points, kept);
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
