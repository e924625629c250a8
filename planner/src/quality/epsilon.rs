//! Ferrari-Canny L1 quality ε of a grasp (reference §8.3).
//!
//! ε is the radius of the largest ball about the origin inside `conv(W)`, `W` the wrench set
//! ([`super::wrench_set`]): 0 when a contact slips out of its cone, 0 when the origin is not
//! strictly inside the hull, otherwise the distance from the origin to the hull boundary.
//!
//! Steps: (1) the wrench set; (2) the signed boundary distance of its hull
//! ([`super::hull6`]); `None` (affine rank < 6, e.g. hard fingers on two contacts) gives 0,
//! as does a distance `<= 1e-12·max|w|` (origin outside or on the boundary).
//!
//! Deviations from Dex-Net: no per-facet QP (the facet-plane offset is the same number when
//! the origin is inside); the inside test is exact instead of "min-norm `<=
//! wrench_norm_thresh` and more than 5 weights above 1e-4", so an origin outside the hull by
//! less than the threshold scores 0 where Dex-Net would score it, and `wrench_norm_thresh`
//! (validated, kept for configuration compatibility) cannot change a result; degenerate
//! (coplanar) wrench sets get their true ε where qhull fails and Dex-Net returns 0.

use super::hull6::{HullScratch, inside_depth};
use super::min_norm::norm;
use super::wrench::{Wrench, wrench_set};
use super::{Contact, QualityConfig, QualityError};
use crate::math::Point3;

/// Relative boundary distance at or below which the origin is on the boundary.
const BOUNDARY_TOL: f64 = 1e-12;

/// Reusable buffers for [`ferrari_canny_l1_with`] (no allocation once warm).
#[derive(Debug, Default, Clone)]
pub struct EpsilonWorkspace {
    wrenches: Vec<Wrench>,
    hull: HullScratch,
}

impl EpsilonWorkspace {
    /// An empty workspace.
    pub fn new() -> EpsilonWorkspace {
        EpsilonWorkspace::default()
    }

    /// The wrench set of the last evaluation (empty if a contact slipped).
    pub fn wrenches(&self) -> &[Wrench] {
        &self.wrenches
    }
}

/// Ferrari-Canny L1 ε of the grasp `contacts` about `com`. Invalid input (see
/// [`try_ferrari_canny_l1`]) scores 0.
pub fn ferrari_canny_l1(contacts: &[Contact], com: &Point3, cfg: &QualityConfig) -> f64 {
    try_ferrari_canny_l1(contacts, com, cfg).unwrap_or(0.0)
}

/// [`ferrari_canny_l1`] reporting invalid configuration or contacts as an error.
pub fn try_ferrari_canny_l1(
    contacts: &[Contact],
    com: &Point3,
    cfg: &QualityConfig,
) -> Result<f64, QualityError> {
    ferrari_canny_l1_with(&mut EpsilonWorkspace::new(), contacts, com, cfg)
}

/// [`try_ferrari_canny_l1`] using the buffers of `ws`.
pub fn ferrari_canny_l1_with(
    ws: &mut EpsilonWorkspace,
    contacts: &[Contact],
    com: &Point3,
    cfg: &QualityConfig,
) -> Result<f64, QualityError> {
    if !wrench_set(contacts, com, cfg, &mut ws.wrenches)? {
        return Ok(0.0);
    }
    Ok(epsilon_of_wrenches(&ws.wrenches, &mut ws.hull))
}

/// ε of a wrench set: distance from the origin to the boundary of `conv(w)`, 0 unless the
/// origin is strictly inside.
pub(crate) fn epsilon_of_wrenches(w: &[Wrench], hull: &mut HullScratch) -> f64 {
    let scale = w.iter().map(norm).fold(0.0, f64::max);
    if !(scale.is_finite() && scale > 0.0) {
        return 0.0;
    }
    match inside_depth(w, hull) {
        Some(d) if d > BOUNDARY_TOL * scale => d,
        _ => 0.0,
    }
}
