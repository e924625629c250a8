//! The `dnaas` profile's pairing (reference §6.3, the mesh sampler of the Dex-Net version
//! DNaaS ran): from each even sample `p` (normal `n`), a direction `d = -n`, reversed with
//! probability 1/2, is tilted inside the sampling cone (`d + r (cos φ t1 + sin φ t2)`,
//! `r ~ U(0, μ)`); the line through `p` along it is cast both ways, and every hit on each
//! half-line (trimesh's `intersects_location`, all hits) is snapped to its nearest sample
//! `q`. A pair is kept when `0 < |p - q| < w` and both normals, taken unsigned, lie within
//! `atan μ` of the axis `u = (q - p) / |q - p|`.
//!
//! Why every hit, as the Dex-Net copy does, and not the farthest hit within `w` that the
//! DNaaS paper names: the reference data choose it. Sorting DNaaS's 100 candidates by the
//! outward normals at their two ends (a pinch: they point apart; a gap: they point at each
//! other; or the same way), DNaaS has 11-22 % gap pairs on the eight objects with walls and
//! slots; every hit gives 16-27 %, the farthest hit 0-3 % (it never ends a pair on the near
//! wall of a slot). With every hit the share of the candidates that are collision-free is
//! within 0.09 of DNaaS's on every object (the farthest hit: up to 0.16 off, always above),
//! and the jaw-contact widths on turbine_housing match DNaaS's quantile for quantile.
//! Snapping still thins out pairs across walls thinner than the sample spacing: across such
//! a wall the sample nearest to the far side's hit is often `p` itself (no pair).

use rand::Rng;

use crate::grasp::Grasp;
use crate::math::dexnet_perpendicular;
use crate::object::ObjectModel;
use crate::sample::even::EvenSamples;
use crate::sample::{Candidate, hit_skip, radial};

/// How far past the opening `w` hits are still snapped, in thinning radii `r`: a hit beyond
/// `w + 2 r` pairs within `w` only when no sample lies within `2 r` of it. Dex-Net's copy
/// snaps every hit of the whole line; on the 11 reference objects, seeds 1 to 10, walking
/// to the far side of the object gives the same candidates and grasp sets as this reach,
/// which keeps the walk from crossing the whole object.
const REACH_PAST_OPENING: f64 = 2.0;

/// The pairs of sample `i` for direction draw `sub` (`rng` is the sample's own stream): those
/// along `+v`, then those along `-v`, each in the order of their hits from `p`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn pairs_at(
    object: &ObjectModel,
    samples: &EvenSamples,
    i: u32,
    round: u32,
    sub: u32,
    rng: &mut impl Rng,
    mu: f64,
    width: f64,
    out: &mut Vec<Candidate>,
) {
    let p = samples.points[i as usize];
    let n = samples.normals[i as usize];
    let mut d = -n;
    if rng.random::<f64>() > 0.5 {
        d = -d;
    }
    let t1 = dexnet_perpendicular(&d);
    let t2 = d.cross(&t1);
    let phi = rng.random::<f64>() * std::f64::consts::TAU;
    let v = radial(&d, &t1, &t2, phi, rng.random::<f64>() * mu);
    let cos_limit = mu.atan().cos();
    let reach = width + REACH_PAST_OPENING * samples.radius;
    // Samples are at least `r` apart, so a hit nearer than `r / 2` to `p` (its own face among
    // them) has `p` as its nearest sample and gives no pair: the hits start there.
    let from = hit_skip(width).max(0.5 * samples.radius);
    for dir in [v, -v] {
        object.hits(&p, &dir, from, reach, |hit| {
            let Some(j) = samples.nearest(&hit.point) else { return };
            let q = samples.points[j as usize];
            let dist = (p - q).norm();
            if j == i || dist <= 0.0 || dist >= width {
                return;
            }
            let u = (q - p) / dist;
            let n_q = samples.normals[j as usize];
            if n.dot(&u).abs() <= cos_limit || n_q.dot(&u).abs() <= cos_limit {
                return;
            }
            out.push(Candidate {
                round,
                point: i as u64,
                sub,
                grasp: Grasp {
                    center: nalgebra::center(&p, &q),
                    axis: u,
                    width,
                    contacts: [p, q],
                    normals: [n, n_q],
                },
            });
        });
    }
}
