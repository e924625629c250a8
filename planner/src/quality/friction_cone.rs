//! The polyhedral friction cone of one contact and its slip test (reference §7.3).
//!
//! With `d` the unit inward normal, `(t1, t2)` from a [`TangentRule`] and `ĵ` the unit jaw
//! direction: `n_mag = max(ĵ·d, 0)`, tangential part `τ = |(ĵ·t1, ĵ·t2)|`; the contact slips
//! when `μ·n_mag < τ` (the jaw pushes outside the cone). Cone edges (not normalised, norm
//! `√(1+μ²)`): `f_j = d + μ (cos(2πj/N_c) t1 + sin(2πj/N_c) t2)`, `j = 0..N_c`.

use super::QualityError;
use super::contact::{Contact, TangentRule, unit};
use crate::math::Vec3;

/// The frame of a contact's friction cone and the normal-force scale of the jaw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConeFrame {
    /// Unit inward normal `d`.
    pub inward: Vec3,
    /// First tangent `t1`.
    pub t1: Vec3,
    /// Second tangent `t2 = d × t1`.
    pub t2: Vec3,
    /// Normal component of the unit jaw direction, clamped at 0 (`n_mag`).
    pub n_mag: f64,
    /// Tangential component of the unit jaw direction (`τ`).
    pub tangential: f64,
}

impl ConeFrame {
    /// True unless the jaw direction lies outside the cone of friction `friction`
    /// (Dex-Net's rule `μ·n_mag < τ` means slip).
    #[inline]
    pub fn holds(&self, friction: f64) -> bool {
        friction * self.n_mag >= self.tangential
    }

    /// Unscaled cone edge `f = d + μ (c t1 + s t2)` for the unit tangent direction `(c, s)`.
    #[inline]
    pub fn edge(&self, friction: f64, cos: f64, sin: f64) -> Vec3 {
        self.inward + (self.t1 * cos + self.t2 * sin) * friction
    }
}

/// The cone frame of contact `c` (number `index` in its grasp, for errors), its tangents
/// by `rule`.
pub fn cone_frame(c: &Contact, index: usize, rule: TangentRule) -> Result<ConeFrame, QualityError> {
    if !c.is_finite() {
        return Err(QualityError::Contact { index });
    }
    let inward = c.inward().ok_or(QualityError::Contact { index })?;
    let jaw = unit(&c.in_direction).ok_or(QualityError::Contact { index })?;
    let (t1, t2) = rule.tangents(&inward);
    let n_mag = jaw.dot(&inward).max(0.0);
    let (a, b) = (jaw.dot(&t1), jaw.dot(&t2));
    Ok(ConeFrame { inward, t1, t2, n_mag, tangential: (a * a + b * b).sqrt() })
}

/// A contact's friction cone.
#[derive(Debug, Clone, PartialEq)]
pub struct FrictionCone {
    /// Frame and normal-force scale.
    pub frame: ConeFrame,
    /// The `N_c` unscaled edges `f_j`.
    pub edges: Vec<Vec3>,
}

/// The friction cone of `c` with `faces` facets and coefficient `friction` (tangents by
/// `rule`), or `None` when the contact slips.
pub fn friction_cone(
    c: &Contact,
    friction: f64,
    faces: usize,
    rule: TangentRule,
) -> Result<Option<FrictionCone>, QualityError> {
    if !(friction.is_finite() && friction >= 0.0) {
        return Err(QualityError::Friction(friction));
    }
    if faces == 0 || faces > super::MAX_CONE_FACES {
        return Err(QualityError::ConeFaces { faces, max: super::MAX_CONE_FACES });
    }
    let frame = cone_frame(c, 0, rule)?;
    if !frame.holds(friction) {
        return Ok(None);
    }
    let edges = (0..faces)
        .map(|j| {
            let (s, co) = edge_angle(j, faces).sin_cos();
            frame.edge(friction, co, s)
        })
        .collect();
    Ok(Some(FrictionCone { frame, edges }))
}

/// Angle of cone edge `j` of `faces`.
#[inline]
pub(crate) fn edge_angle(j: usize, faces: usize) -> f64 {
    2.0 * std::f64::consts::PI * j as f64 / faces as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Point3;

    fn antipodal(normal: Vec3) -> Contact {
        Contact::new(Point3::origin(), normal, -normal)
    }

    #[test]
    fn edges_have_tangential_norm_mu() {
        for faces in [1, 3, 4, 8, 16] {
            let c = antipodal(Vec3::new(0.2, -0.4, 0.7).normalize());
            let cone = friction_cone(&c, 0.35, faces, TangentRule::AlignX).unwrap().unwrap();
            assert_eq!(cone.edges.len(), faces);
            for e in &cone.edges {
                let normal_part = e.dot(&cone.frame.inward);
                assert!((normal_part - 1.0).abs() < 1e-12);
                let tangential = (e - cone.frame.inward * normal_part).norm();
                assert!((tangential - 0.35).abs() < 1e-12);
            }
            assert_eq!(cone.frame.n_mag, 1.0);
        }
    }

    #[test]
    fn slip_test_matches_the_cone_angle() {
        let n = Vec3::z();
        for (tilt, holds) in [(0.40, true), (0.46, true), (0.47, false), (1.0, false)] {
            // atan(0.5) = 0.4636 rad
            let jaw = Vec3::new(f64::sin(tilt), 0.0, -f64::cos(tilt));
            let c = Contact::new(Point3::origin(), n, jaw);
            assert_eq!(
                friction_cone(&c, 0.5, 3, TangentRule::AlignX).unwrap().is_some(),
                holds,
                "tilt {tilt}"
            );
            let f = cone_frame(&c, 0, TangentRule::AlignX).unwrap();
            assert!((f.n_mag - tilt.cos()).abs() < 1e-12);
        }
        // Jaw pulling away from the surface: n_mag = 0, always slips.
        let c = Contact::new(Point3::origin(), n, Vec3::new(0.1, 0.0, 1.0));
        assert!(friction_cone(&c, 10.0, 3, TangentRule::AlignX).unwrap().is_none());
    }

    #[test]
    fn bad_input_is_an_error() {
        let c = Contact::new(Point3::origin(), Vec3::zeros(), Vec3::z());
        assert_eq!(
            friction_cone(&c, 0.5, 3, TangentRule::AlignX),
            Err(QualityError::Contact { index: 0 })
        );
        let c = antipodal(Vec3::z());
        assert_eq!(
            friction_cone(&c, -1.0, 3, TangentRule::AlignX),
            Err(QualityError::Friction(-1.0))
        );
        assert!(matches!(
            friction_cone(&c, 0.5, 0, TangentRule::AlignX),
            Err(QualityError::ConeFaces { .. })
        ));
        let c = Contact::new(Point3::new(f64::NAN, 0.0, 0.0), Vec3::z(), -Vec3::z());
        assert!(friction_cone(&c, 0.5, 3, TangentRule::AlignX).is_err());
    }
}
