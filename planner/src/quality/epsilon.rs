//! Ferrari-Canny L1 quality ε of a grasp (reference §8.3).
//!
//! ε is the radius of the largest ball about the origin inside `conv(W)`, `W` the wrench set
//! ([`super::wrench_set`]): 0 when a contact slips out of its cone, 0 when the origin is not
//! strictly inside the hull, otherwise the distance from the origin to the hull boundary.
//!
//! Steps: (1) the wrench set; (2) Wolfe's min-norm point: the origin counts as outside when
//! its norm exceeds `min(wrench_norm_thresh, 1e-10·max|w|)`; (3) the exact boundary distance
//! ([`super::hull6`]): `None` (rank < 6, e.g. hard fingers on two contacts) gives 0, as does a
//! distance `≤ 1e-12·max|w|` (origin on the boundary).
//!
//! Deviations from Dex-Net: no per-facet QP (the facet-plane offset is the same number when
//! the origin is inside); no "support of the min-norm weights ≤ 5 means boundary" heuristic
//! (the exact hull decides); an origin outside the hull by less than `wrench_norm_thresh`
//! scores 0, where Dex-Net would go on to score it; degenerate (coplanar) wrench sets get
//! their true ε where qhull fails and Dex-Net returns 0.

use super::hull6::boundary_distance_with;
use super::min_norm::{min_norm, norm};
use super::wrench::{Wrench, wrench_set};
use super::{Contact, QualityConfig, QualityError};
use crate::math::Point3;

/// Relative min-norm above which the origin is outside, whatever the configured threshold.
const INSIDE_TOL: f64 = 1e-10;
/// Relative boundary distance at or below which the origin is on the boundary.
const BOUNDARY_TOL: f64 = 1e-12;

/// Reusable buffers for [`ferrari_canny_l1_with`] (no allocation once warm).
#[derive(Debug, Default, Clone)]
pub struct EpsilonWorkspace {
    wrenches: Vec<Wrench>,
    scaled: Vec<Wrench>,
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
    Ok(epsilon_of_wrenches(&ws.wrenches, cfg.wrench_norm_thresh, &mut ws.scaled))
}

/// ε of a wrench set: distance from the origin to the boundary of `conv(w)`, 0 unless the
/// origin is strictly inside.
pub(crate) fn epsilon_of_wrenches(w: &[Wrench], thresh: f64, scaled: &mut Vec<Wrench>) -> f64 {
    let scale = w.iter().map(norm).fold(0.0, f64::max);
    if !(scale.is_finite() && scale > 0.0) {
        return 0.0;
    }
    let Some(mn) = min_norm(w) else { return 0.0 };
    // NaN norms fail this test too.
    let inside = mn.norm <= thresh.min(INSIDE_TOL * scale);
    if !inside {
        return 0.0;
    }
    match boundary_distance_with(w, scaled) {
        Some(d) if d > BOUNDARY_TOL * scale => d,
        _ => 0.0,
    }
}
