//! Antipodal grasp sampling on the triangle mesh (reference §6.3, DNaaS's mesh sampler), in
//! one of two ways ([`ContactSearch`]):
//!
//! - `farthest-hit` (`default` profile): a round draws `surface_points` points uniformly by
//!   area. At each point a direction inside the friction cone about the inward normal is drawn
//!   (radially, as Dex-Net does, or uniformly in solid angle); the line from the point along
//!   that direction is intersected with the mesh and the farthest hit within the gripper
//!   opening is the second contact, exactly on the surface with its face's normal. A pair is
//!   kept when both contact normals lie inside the sampling friction cone about the grasp line.
//! - `snap-to-samples` (`dnaas` profile): the round's points are spread evenly (`even`) and
//!   the second contact is snapped to the nearest of them (`snap`), as DNaaS did.
//!
//! Chunking: a chunk is a range of surface-point indices of one round. Every point draws from
//! its own stream `(seed, stage, round, point)` (the even samples from one stream of the
//! round, the same wherever drawn, and drawn once per process: [`SampleRound`]), so results
//! do not depend on the chunking;
//! [`merge_round`] consumes candidates in point order; [`merge_chunk`] does the same for one
//! chunk and returns what it kept (the chunk's compact stored form in the coordinator).

mod even;
mod snap;

use std::ops::Range;
use std::sync::Arc;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::grasp::{Grasp, grasp_distance};
use crate::math::{Point3, Vec3, dexnet_perpendicular};
use crate::object::{Hit, ObjectModel};
use crate::params::{ConeSampling, ContactSearch, PlanParams, Settings};
use crate::sample::even::EvenSamples;
use crate::seed::{Stage, rng_for};

/// A sampled antipodal pair, tagged with where it came from (for ordering).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// Sampling round.
    pub round: u32,
    /// Surface point index within the round.
    pub point: u64,
    /// Direction index at that point.
    pub sub: u32,
    /// The grasp.
    pub grasp: Grasp,
}

/// Area-weighted face table for uniform surface sampling, with the even samples of the
/// last few rounds drawn on it (a memo: a worker's sample tasks of one round share them).
#[derive(Debug, Clone)]
pub struct SurfaceTable {
    cumulative: Vec<f64>,
    /// [`Guide`] into `cumulative`.
    guide: Guide,
    even: even::EvenCache,
}

/// Where to start looking in the cumulative areas: the total cut into equal spans, and for
/// each span edge the face the full search finds there. The search is monotone in the
/// area coordinate, so a coordinate between two edges has its face between theirs: a
/// search of that stretch finds exactly what the full search finds.
#[derive(Debug, Clone, Default)]
struct Guide {
    /// `edges[b] = b * total / spans`.
    edges: Vec<f64>,
    /// `first[b]`: the full search's answer at `edges[b]`.
    first: Vec<u32>,
}

/// Faces per guide span (on average).
const FACES_PER_SPAN: usize = 4;

impl Guide {
    fn new(cumulative: &[f64]) -> Guide {
        let total = cumulative.last().copied().unwrap_or(0.0);
        let spans = (cumulative.len() / FACES_PER_SPAN).max(1);
        if !(total > 0.0 && total.is_finite()) {
            return Guide::default();
        }
        let edges: Vec<f64> = (0..=spans).map(|b| b as f64 * (total / spans as f64)).collect();
        // The edges ascend and the cumulative areas never fall: one walk over both gives
        // every edge's answer (how many cumulative values are at most the edge).
        let mut at = 0;
        let first = edges
            .iter()
            .map(|&e| {
                while cumulative.get(at).is_some_and(|&c| c <= e) {
                    at += 1;
                }
                at as u32 // <= faces, a u32
            })
            .collect();
        Guide { edges, first }
    }

    /// `cumulative.partition_point(|c| c <= u)`, searching only between the guide's edges
    /// around `u`.
    #[inline]
    fn partition_point(&self, cumulative: &[f64], u: f64) -> usize {
        let spans = self.edges.len().saturating_sub(1);
        let total = self.edges.last().copied().unwrap_or(0.0);
        if spans == 0 || u.is_nan() || u < 0.0 || u >= total {
            return cumulative.partition_point(|&c| c <= u);
        }
        // The span holding `u` by arithmetic, then settled by the edges themselves (the
        // division may round across an edge).
        let mut b = ((u / total * spans as f64) as usize).min(spans - 1);
        while b > 0 && self.edges[b] > u {
            b -= 1;
        }
        while b + 1 < spans && self.edges[b + 1] <= u {
            b += 1;
        }
        let (lo, hi) = (self.first[b] as usize, self.first[b + 1] as usize);
        lo + cumulative[lo..hi].partition_point(|&c| c <= u)
    }
}

impl SurfaceTable {
    /// Builds the cumulative area table of `object`.
    pub fn new(object: &ObjectModel) -> SurfaceTable {
        let mut acc = 0.0;
        let cumulative: Vec<f64> = object
            .areas()
            .iter()
            .map(|a| {
                acc += a;
                acc
            })
            .collect();
        let guide = Guide::new(&cumulative);
        SurfaceTable { cumulative, guide, even: even::EvenCache::default() }
    }

    /// Total surface area.
    pub fn total(&self) -> f64 {
        self.cumulative.last().copied().unwrap_or(0.0)
    }

    /// Face containing the area coordinate `u` in `[0, total)`.
    fn face(&self, u: f64) -> u32 {
        let i = self.guide.partition_point(&self.cumulative, u);
        i.min(self.cumulative.len().saturating_sub(1)) as u32
    }

    /// Draws the even samples round `round` will use (when its sampler uses them), so that
    /// the draw can overlap other work; the round then finds them drawn. Changes no result.
    pub fn prepare_round(
        &self,
        object: &ObjectModel,
        params: &PlanParams,
        settings: &Settings,
        round: u32,
    ) {
        self.round_samples(object, params, settings, round);
    }

    /// The even samples of `round`, drawn or from the memo, when its sampler uses them.
    fn round_samples(
        &self,
        object: &ObjectModel,
        params: &PlanParams,
        settings: &Settings,
        round: u32,
    ) -> Option<Arc<EvenSamples>> {
        (settings.contact_search == ContactSearch::SnapToSamples && self.total() > 0.0)
            .then(|| self.even.get(object, self, params.seed, round, settings.surface_points))
    }

    /// A point drawn uniformly by area (three draws of `rng`) and its face.
    pub(crate) fn draw(&self, object: &ObjectModel, rng: &mut impl Rng) -> (u32, Point3) {
        let face = self.face(rng.random::<f64>() * self.total());
        let (mut u, mut v) = (rng.random::<f64>(), rng.random::<f64>());
        if u + v > 1.0 {
            (u, v) = (1.0 - u, 1.0 - v);
        }
        (face, object.surface_point(face, u, v))
    }
}

/// Sampling friction coefficient of `round` (grows when a round finds too few grasps).
pub fn sampling_friction(settings: &Settings, round: u32) -> f64 {
    settings.sampling_friction + settings.sampling_friction_increment * round as f64
}

/// Samples the surface points `range` of `round`; returns the candidates in point order.
/// (Builds the round's shared state first: callers with several chunks of one round build a
/// [`SampleRound`] once instead.)
pub fn sample_chunk(
    object: &ObjectModel,
    table: &SurfaceTable,
    params: &PlanParams,
    settings: &Settings,
    round: u32,
    range: Range<u64>,
) -> Vec<Candidate> {
    SampleRound::new(object, table, params, settings, round).chunk(range)
}

/// What every chunk of one sampling round shares: the round's sampling friction and, for the
/// snapping sampler, the round's even samples (drawn once from the round's stream).
pub struct SampleRound<'a> {
    object: &'a ObjectModel,
    table: &'a SurfaceTable,
    params: &'a PlanParams,
    settings: &'a Settings,
    round: u32,
    mu: f64,
    even: Option<Arc<EvenSamples>>,
}

impl<'a> SampleRound<'a> {
    /// The shared state of `round`.
    pub fn new(
        object: &'a ObjectModel,
        table: &'a SurfaceTable,
        params: &'a PlanParams,
        settings: &'a Settings,
        round: u32,
    ) -> SampleRound<'a> {
        let even = table.round_samples(object, params, settings, round);
        let mu = sampling_friction(settings, round);
        SampleRound { object, table, params, settings, round, mu, even }
    }

    /// Samples the surface points `range` of the round; the candidates in point order.
    pub fn chunk(&self, range: Range<u64>) -> Vec<Candidate> {
        let (object, params, settings, round, mu) =
            (self.object, self.params, self.settings, self.round, self.mu);
        let width = params.gripper.width;
        let mut out = Vec::new();
        if self.table.total() <= 0.0 {
            return out;
        }
        if let Some(samples) = &self.even {
            let end = range.end.min(samples.points.len() as u64);
            for point in range.start.min(end)..end {
                let mut rng = rng_for(params.seed, Stage::Antipodal, round, point);
                for sub in 0..settings.samples_per_point as u32 {
                    let i = point as u32;
                    snap::pairs_at(object, samples, i, round, sub, &mut rng, mu, width, &mut out);
                }
            }
            return out;
        }
        let cos_limit = mu.atan().cos();
        for point in range {
            let mut rng = rng_for(params.seed, Stage::SurfacePoint, round, point);
            let (face, p) = self.table.draw(object, &mut rng);
            let n = object.normal(face);
            if n == Vec3::zeros() {
                continue;
            }
            let d = -n;
            let t1 = dexnet_perpendicular(&d);
            let t2 = d.cross(&t1);
            for sub in 0..settings.samples_per_point as u32 {
                let phi = rng.random::<f64>() * std::f64::consts::TAU;
                let dir = match settings.cone_sampling {
                    ConeSampling::Radial => radial(&d, &t1, &t2, phi, rng.random::<f64>() * mu),
                    ConeSampling::SolidAngle => {
                        let c = cos_limit + (1.0 - cos_limit) * rng.random::<f64>();
                        let s = (1.0 - c * c).max(0.0).sqrt();
                        d * c + (t1 * phi.cos() + t2 * phi.sin()) * s
                    }
                };
                if let Some(g) = pair_along(object, &p, &n, &dir, width, cos_limit) {
                    out.push(Candidate { round, point, sub, grasp: g });
                }
            }
        }
        out
    }
}

/// Dex-Net's cone direction: `d` tilted by `r` towards `cos φ t1 + sin φ t2`, unit length.
pub(crate) fn radial(d: &Vec3, t1: &Vec3, t2: &Vec3, phi: f64, r: f64) -> Vec3 {
    (d + (t1 * phi.cos() + t2 * phi.sin()) * r).normalize()
}

/// The second contact along `p + t·dir`: the farthest surface hit with `t < width`; the pair
/// is returned when both normals lie within the sampling cone about the grasp line.
fn pair_along(
    object: &ObjectModel,
    p: &Point3,
    n_p: &Vec3,
    dir: &Vec3,
    width: f64,
    cos_limit: f64,
) -> Option<Grasp> {
    let (dist, hit) = farthest_hit(object, p, dir, width)?;
    if dist <= 10.0 * hit_skip(width) {
        return None;
    }
    let q = hit.point;
    let axis = (q - p) / dist;
    // Inward normal at p is -n_p, jaw travels along +axis; at q, inward -n_q, jaw along -axis.
    if (-n_p).dot(&axis) < cos_limit || hit.normal.dot(&axis) < cos_limit {
        return None;
    }
    Some(Grasp {
        center: nalgebra::center(p, &q),
        axis,
        width,
        contacts: [*p, q],
        normals: [*n_p, hit.normal],
    })
}

/// How far from both ends of a line a hit must be (off the face a sample lies on).
pub(crate) fn hit_skip(reach: f64) -> f64 {
    1e-6 * reach.max(1e-3)
}

/// The farthest surface hit along `p + t·dir`, `skip <= t <= reach - skip`, and its `t`:
/// one ray cast back from the far end (the first boundary it meets, from inside or outside
/// the object, is the farthest one from `p`), so its cost does not grow with the number of
/// walls crossed; `skip` keeps off the face `p` lies on and the far end itself.
pub(crate) fn farthest_hit(
    object: &ObjectModel,
    p: &Point3,
    dir: &Vec3,
    reach: f64,
) -> Option<(f64, Hit)> {
    let skip = hit_skip(reach);
    if reach <= 2.0 * skip {
        return None;
    }
    let far = reach - skip;
    let hit = object.cast(&(p + dir * far), &-dir, far - skip)?;
    Some((far - hit.distance, hit))
}

/// Greedy coverage pruning: appends to `kept` each candidate at grasp distance at least
/// `grasp_dist_thresh` from every grasp already kept, in the given order, until `kept`
/// holds `target` grasps. Returns how many were added.
pub fn merge_round(
    kept: &mut Vec<Grasp>,
    candidates: impl IntoIterator<Item = Candidate>,
    settings: &Settings,
    target: usize,
) -> usize {
    let before = kept.len();
    prune(kept, candidates, settings, target, |_| {});
    kept.len() - before
}

/// [`merge_round`] of one chunk: the same decisions, and returns the candidates it kept, in
/// order. The merge is a sequential greedy loop, so merging the chunks of a round one after
/// another in chunk order equals one [`merge_round`] over all of them; and merging only the
/// returned candidates into the same pool keeps every one of them again (a rejected
/// candidate never changed the pool), so they stand in for the whole chunk.
pub fn merge_chunk(
    kept: &mut Vec<Grasp>,
    candidates: impl IntoIterator<Item = Candidate>,
    settings: &Settings,
    target: usize,
) -> Vec<Candidate> {
    let mut taken = Vec::new();
    prune(kept, candidates, settings, target, |c| taken.push(c));
    taken
}

/// The decision code of both merges: `on_keep` sees each candidate appended to `kept`.
fn prune(
    kept: &mut Vec<Grasp>,
    candidates: impl IntoIterator<Item = Candidate>,
    settings: &Settings,
    target: usize,
    mut on_keep: impl FnMut(Candidate),
) {
    for c in candidates {
        if kept.len() >= target {
            break;
        }
        let g = c.grasp;
        let far = kept.iter().all(|k| {
            grasp_distance(&k.center, &k.axis, &g.center, &g.axis, settings.grasp_dist_alpha)
                >= settings.grasp_dist_thresh
        });
        if far {
            kept.push(g);
            on_keep(c);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Profile;
    use crate::shapes::cuboid;

    /// The guided search finds what the full search finds: at random coordinates, at the
    /// guide's own edges and next to them, at every cumulative value, with runs of equal
    /// values (zero-area faces) and at the ends.
    #[test]
    fn the_guided_face_search_is_the_full_search() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for n in [1usize, 2, 3, 7, 64, 1000] {
            let mut acc = 0.0;
            let cumulative: Vec<f64> = (0..n)
                .map(|_| {
                    acc += if rng.random_bool(0.2) { 0.0 } else { rng.random_range(0.0..1e-3) };
                    acc
                })
                .collect();
            let guide = Guide::new(&cumulative);
            let full = |u: f64| cumulative.partition_point(|&c| c <= u);
            let total = acc;
            let mut probes: Vec<f64> = (0..2000).map(|_| rng.random::<f64>() * total).collect();
            for &e in guide.edges.iter().chain(&cumulative) {
                // The neighbouring doubles (all values here are >= 0).
                let bits = e.to_bits();
                probes.extend([
                    e,
                    f64::from_bits(bits.saturating_sub(1)),
                    f64::from_bits(bits + 1),
                ]);
            }
            probes.extend([0.0, -0.0, total, -1.0, 2.0 * total, f64::NAN]);
            for u in probes {
                assert_eq!(guide.partition_point(&cumulative, u), full(u), "n {n}, u {u:e}");
            }
        }
    }

    fn setup(profile: Profile) -> (ObjectModel, SurfaceTable, PlanParams, Settings) {
        let object = ObjectModel::new(&cuboid(0.02, 0.04, 0.1)).unwrap();
        let table = SurfaceTable::new(&object);
        let params = PlanParams { profile, seed: 11, ..PlanParams::default() };
        let settings = params.settings();
        (object, table, params, settings)
    }

    #[test]
    fn box_candidates_are_antipodal_pairs_on_the_surface() {
        for profile in [Profile::Dnaas, Profile::Default] {
            let (object, table, params, settings) = setup(profile);
            let c = sample_chunk(&object, &table, &params, &settings, 0, 0..500);
            assert!(c.len() > 100, "{profile:?}: only {} candidates", c.len());
            let cos = sampling_friction(&settings, 0).atan().cos();
            for cand in &c {
                let g = cand.grasp;
                assert!((g.axis.norm() - 1.0).abs() < 1e-9);
                assert!(g.contact_width() < params.gripper.width);
                for (p, n) in g.contacts.iter().zip(g.normals) {
                    // On the box surface: one coordinate at its half-extent.
                    let h = [0.01, 0.02, 0.05];
                    let on = (0..3).any(|i| (p[i].abs() - h[i]).abs() < 1e-6);
                    assert!(on, "{p:?} is not on the box");
                    assert!((n.norm() - 1.0).abs() < 1e-9);
                }
                assert!((g.contacts[1] - g.contacts[0]).dot(&g.axis) > 0.0, "axis 0 → 1");
                if settings.contact_search == ContactSearch::FarthestHit {
                    assert!((-g.normals[0]).dot(&g.axis) >= cos - 1e-12);
                    assert!(g.normals[1].dot(&g.axis) >= cos - 1e-12);
                } else {
                    // DNaaS's test takes the normals unsigned.
                    assert!(g.normals[0].dot(&g.axis).abs() > cos);
                    assert!(g.normals[1].dot(&g.axis).abs() > cos);
                }
            }
        }
    }

    #[test]
    fn snapped_pairs_end_on_every_wall_across_a_slot() {
        use crate::mesh::Mesh;
        use crate::sample::even::EvenSamples;
        // Two 4 cm square plates 5 mm thick, one above the other with a 1 cm slot between:
        // from the slot's lower wall the line up meets the upper plate's near face at 1 cm
        // and its far face at 1.5 cm. Every hit is snapped, so both pairs appear: a gap pair
        // (outward normals facing each other across the slot) and one whose normals point
        // the same way. The farthest hit alone would only give the second.
        let plate = cuboid(0.04, 0.04, 0.005);
        let n = plate.vertices.len() as u32;
        let mut mesh = Mesh { vertices: plate.vertices.clone(), faces: plate.faces.clone() };
        mesh.vertices.extend(plate.vertices.iter().map(|v| v + Vec3::new(0.0, 0.0, 0.015)));
        mesh.faces.extend(plate.faces.iter().map(|f| f.map(|i| i + n)));
        let object = ObjectModel::new(&mesh).unwrap();
        let table = SurfaceTable::new(&object);
        let params = PlanParams { profile: Profile::Dnaas, seed: 9, ..PlanParams::default() };
        let settings = params.settings();
        let samples = EvenSamples::draw(&object, &table, 9, 0, settings.surface_points);
        let c =
            sample_chunk(&object, &table, &params, &settings, 0, 0..samples.points.len() as u64);
        let vertical: Vec<&Grasp> =
            c.iter().map(|k| &k.grasp).filter(|g| g.axis.z.abs() > 0.98).collect();
        let facing = |g: &Grasp| (g.normals[0].dot(&g.axis) > 0.0, g.normals[1].dot(&g.axis) > 0.0);
        let (mut gap, mut same) = (0, 0);
        for g in &vertical {
            let w = g.contact_width();
            match facing(g) {
                // Normals pointing at each other: across the 1 cm slot.
                (true, false) => {
                    assert!((w - 0.01).abs() < 0.003, "gap pair {w} m across");
                    gap += 1;
                }
                (true, true) | (false, false) => same += 1,
                (false, true) => {}
            }
        }
        assert!(gap > 20 && same > 20, "{gap} gap and {same} same-way pairs of {}", vertical.len());
    }

    #[test]
    fn snapped_pairs_join_even_samples_and_thin_out_across_thin_walls() {
        use crate::sample::even::EvenSamples;
        // 4 cm square plates: their area gives a sample spacing of about 0.47 mm.
        let params = PlanParams { profile: Profile::Dnaas, seed: 5, ..PlanParams::default() };
        let settings = params.settings();
        let across = |thickness: f64| {
            let object = ObjectModel::new(&cuboid(0.04, 0.04, thickness)).unwrap();
            let table = SurfaceTable::new(&object);
            let samples = EvenSamples::draw(&object, &table, 5, 0, settings.surface_points);
            let n = samples.points.len() as u64;
            let c = sample_chunk(&object, &table, &params, &settings, 0, 0..n);
            for cand in &c {
                for p in cand.grasp.contacts {
                    assert!(samples.points.contains(&p), "{p:?} is not an even sample");
                }
            }
            c.iter().filter(|k| k.grasp.axis.z.abs() > 0.9).count()
        };
        // Across a 0.1 mm wall the nearest sample to the far side's hit is mostly the near
        // side's own: few pairs survive. Across 1 cm every far-side hit has a sample close by.
        let (thin, thick) = (across(0.0001), across(0.01));
        assert!(thick > 1000, "{thick} pairs across the 1 cm plate");
        assert!(thin * 4 < thick, "{thin} pairs across 0.1 mm, {thick} across 1 cm");
    }

    #[test]
    fn chunking_does_not_change_candidates() {
        let (object, table, params, settings) = setup(Profile::Default);
        let whole = sample_chunk(&object, &table, &params, &settings, 0, 0..300);
        let mut parts = Vec::new();
        for r in [0..7, 7..150, 150..151, 151..300] {
            parts.extend(sample_chunk(&object, &table, &params, &settings, 0, r));
        }
        assert_eq!(whole, parts);
    }

    #[test]
    fn pruning_keeps_grasps_apart_and_stops_at_target() {
        let (object, table, params, settings) = setup(Profile::Dnaas);
        let c = sample_chunk(&object, &table, &params, &settings, 0, 0..2000);
        let mut kept = Vec::new();
        merge_round(&mut kept, c, &settings, 40);
        assert_eq!(kept.len(), 40);
        for (i, a) in kept.iter().enumerate() {
            for b in &kept[i + 1..] {
                let d = grasp_distance(&a.center, &a.axis, &b.center, &b.axis, 0.005);
                assert!(d >= settings.grasp_dist_thresh);
            }
        }
    }
}
