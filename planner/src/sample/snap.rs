//! The `dnaas` profile's pairing (reference §6.3, the mesh sampler of the Dex-Net version
//! DNaaS ran): from each even sample `p` (normal `n`), a direction `d = -n`, reversed with
//! probability 1/2, is tilted inside the sampling cone (`d + r (cos φ t1 + sin φ t2)`,
//! `r ~ U(0, μ)`); the line through `p` along it is cast both ways, and on each half-line the
//! farthest hit within the opening `w` (the DNaaS paper's rule) is snapped to its nearest
//! sample `q` (the Dex-Net copy's rule). A pair is kept when `0 < |p - q| < w` and both
//! normals, taken unsigned, lie within `atan μ` of the axis `u = (q - p) / |q - p|`.
//!
//! Why the farthest hit: the reference data choose it. The Dex-Net copy the reference read
//! snaps every hit; on turbine_housing that gives 27 % of candidates under 1 cm across (pairs
//! across fins inside the housing, whose jaws close on the housing instead: robust quality 0)
//! and 28 % between 4 and 5 cm, where DNaaS's candidates have 8 % and 48 %; the farthest hit
//! gives 17 % and 48 %. Snapping thins out the pairs across walls thinner than the sample
//! spacing: across such a wall the sample nearest to the far side's hit is often `p` itself
//! (no pair) or a neighbour on the near side, whose normal is far from the pair's axis.

use rand::Rng;

use crate::grasp::Grasp;
use crate::math::dexnet_perpendicular;
use crate::object::ObjectModel;
use crate::sample::even::EvenSamples;
use crate::sample::{Candidate, farthest_hit, radial};

/// The pairs of sample `i` for direction draw `sub` (`rng` is the sample's own stream): the
/// one along `+v`, then the one along `-v`.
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
    for dir in [v, -v] {
        if let Some((_, hit)) = farthest_hit(object, &p, &dir, width) {
            let Some(j) = samples.nearest(&hit.point) else { continue };
            let q = samples.points[j as usize];
            let dist = (p - q).norm();
            if j == i || dist <= 0.0 || dist >= width {
                continue;
            }
            let u = (q - p) / dist;
            let n_q = samples.normals[j as usize];
            if n.dot(&u).abs() <= cos_limit || n_q.dot(&u).abs() <= cos_limit {
                continue;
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
        }
    }
}
