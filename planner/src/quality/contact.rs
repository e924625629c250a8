//! A grasp contact and its deterministic tangent frame (reference §7.2).
//!
//! Two tangent rules ([`TangentRule`]); the frame turns a polyhedral friction cone about its
//! normal, which changes ε slightly with 3 or 4 facets.
//!
//! [`TangentRule::AlignX`] (Dex-Net's `align_axes`, made exact): with `d` the unit inward normal,
//! `t1` is the unit projection of the object `+x` axis onto the plane normal to `d`; when
//! `d` is within about 1e-6 rad of `±x` that projection vanishes and `+y` is projected
//! instead. `t2 = d × t1`, so `(t1, t2, d)` is right-handed (`t1 × t2 = d`).
//!
//! For `d = -x` this gives `t1 = +y, t2 = -z`; for `d = +x`, `t1 = +y, t2 = +z`: the frames
//! with which the reference values of §13.2 were computed. The rule commutes with every
//! rotation about the object `x` axis (away from the fallback), so the metrics are invariant
//! under such rotations of a whole grasp.
//!
//! [`TangentRule::Svd`] (the version of Dex-Net behind DNaaS, `align_axes=False`): columns 2
//! and 3 of `U` in numpy's SVD of `d` as a 3×1 matrix, the second negated when the pair is
//! left-handed. LAPACK computes that `U` as one Householder reflection `H` with
//! `H d = -s e1`, `s = sign(d_x)` (`+` for 0): `t1 = H e2 = (-s d_y, 1 - d_y²/k, -d_y d_z/k)`,
//! `t2 = s H e3 = s (-s d_z, -d_y d_z/k, 1 - d_z²/k)`, `k = 1 + |d_x|` (equal to numpy's to
//! 1e-15 on 2,000 random directions).

use serde::{Deserialize, Serialize};

use crate::math::{Point3, Vec3};

/// How the tangent frame of a contact is chosen (module doc).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TangentRule {
    /// `t1` is the object `x` axis projected onto the tangent plane.
    #[default]
    AlignX,
    /// numpy's SVD frame, as DNaaS's Dex-Net computed it.
    Svd,
}

impl TangentRule {
    /// The tangent pair `(t1, t2)` of the unit inward normal `d`, right-handed
    /// (`t1 × t2 = d`).
    pub fn tangents(self, d: &Vec3) -> (Vec3, Vec3) {
        match self {
            TangentRule::AlignX => tangents(d),
            TangentRule::Svd => svd_tangents(d),
        }
    }
}

/// Below this norm of the projected `+x` axis the `+y` axis is projected instead.
const ALIGN_FALLBACK: f64 = 1e-6;

/// One contact of a grasp with the object surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Contact point on the surface.
    pub point: Point3,
    /// Outward unit surface normal at the point.
    pub normal: Vec3,
    /// Unit direction in which the jaw travels to reach the point (Dex-Net `in_direction`).
    pub in_direction: Vec3,
}

impl Contact {
    /// A contact from its point, outward normal and jaw direction.
    pub fn new(point: Point3, normal: Vec3, in_direction: Vec3) -> Contact {
        Contact { point, normal, in_direction }
    }

    /// Unit inward normal `d = -normal / |normal|`, or `None` for a zero or non-finite
    /// normal.
    pub fn inward(&self) -> Option<Vec3> {
        unit(&-self.normal)
    }

    /// True when every coordinate is finite.
    pub fn is_finite(&self) -> bool {
        self.point
            .coords
            .iter()
            .chain(self.normal.iter())
            .chain(self.in_direction.iter())
            .all(|v| v.is_finite())
    }
}

/// `v / |v|`, or `None` when `v` is zero or not finite.
pub(crate) fn unit(v: &Vec3) -> Option<Vec3> {
    let n = v.norm();
    if n.is_finite() && n > 1e-300 { Some(v / n) } else { None }
}

/// The tangent pair `(t1, t2)` of a unit inward normal `d` (module doc for the rule).
pub fn tangents(d: &Vec3) -> (Vec3, Vec3) {
    let px = Vec3::x() - d * d.x;
    let n = px.norm();
    let t1 = if n > ALIGN_FALLBACK {
        px / n
    } else {
        let py = Vec3::y() - d * d.y;
        py / py.norm()
    };
    (t1, d.cross(&t1))
}

/// [`TangentRule::Svd`]'s pair (module doc for the closed form).
pub fn svd_tangents(d: &Vec3) -> (Vec3, Vec3) {
    let s = if d.x >= 0.0 { 1.0 } else { -1.0 };
    let k = 1.0 + d.x.abs();
    let t1 = Vec3::new(-s * d.y, 1.0 - d.y * d.y / k, -d.y * d.z / k);
    let t2 = Vec3::new(-s * d.z, -d.y * d.z / k, 1.0 - d.z * d.z / k) * s;
    (t1, t2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn svd_frames_match_numpy() {
        // numpy.linalg.svd(d.reshape(3, 1))[0][:, 1:], right-handed as Dex-Net makes it.
        let cases = [
            (Vec3::x(), Vec3::y(), Vec3::z()),
            (-Vec3::x(), Vec3::y(), -Vec3::z()),
            (Vec3::z(), Vec3::y(), -Vec3::x()),
            (-Vec3::y(), Vec3::x(), Vec3::z()),
        ];
        for (d, t1, t2) in cases {
            let (a, b) = svd_tangents(&d);
            assert!((a - t1).norm() < 1e-15 && (b - t2).norm() < 1e-15, "{d:?}: {a:?} {b:?}");
        }
        // numpy for d = (0.3, -0.5, 0.8) / |.|:
        // U[:, 1] = (0.50507627, 0.80422634, 0.31323786),
        // U[:, 2] = (-0.80812204, 0.31323786, 0.49881943).
        let d = Vec3::new(0.3, -0.5, 0.8).normalize();
        let (a, b) = svd_tangents(&d);
        assert!((a - Vec3::new(0.50507627, 0.80422634, 0.31323786)).norm() < 1e-7, "{a:?}");
        assert!((b - Vec3::new(-0.80812204, 0.31323786, 0.49881943)).norm() < 1e-7, "{b:?}");
    }

    #[test]
    fn svd_frames_are_orthonormal_and_right_handed() {
        for d in [
            Vec3::new(0.3, -0.5, 0.8),
            Vec3::new(-0.3, -0.5, 0.8),
            Vec3::new(0.0, 0.6, -0.8),
            Vec3::new(-1.0, 1e-9, 0.0),
            Vec3::new(-0.2, 0.9, 0.1),
        ] {
            let d = d.normalize();
            let (t1, t2) = svd_tangents(&d);
            assert!((t1.norm() - 1.0).abs() < 1e-12 && (t2.norm() - 1.0).abs() < 1e-12);
            assert!(t1.dot(&d).abs() < 1e-12 && t2.dot(&d).abs() < 1e-12);
            assert!((t1.cross(&t2) - d).norm() < 1e-12, "{d:?}");
        }
    }

    #[test]
    fn reference_frames_of_13_2() {
        let (t1, t2) = tangents(&-Vec3::x());
        assert_eq!(t1, Vec3::y());
        assert_eq!(t2, -Vec3::z());
        let (t1, t2) = tangents(&Vec3::x());
        assert_eq!(t1, Vec3::y());
        assert_eq!(t2, Vec3::z());
    }

    #[test]
    fn frames_are_orthonormal_and_right_handed() {
        for d in [
            Vec3::new(0.3, -0.5, 0.8),
            Vec3::new(0.0, 0.0, -1.0),
            Vec3::new(1.0, 1e-9, 0.0),
            Vec3::new(-0.2, 0.9, 0.1),
        ] {
            let d = d.normalize();
            let (t1, t2) = tangents(&d);
            assert!((t1.norm() - 1.0).abs() < 1e-12);
            assert!((t2.norm() - 1.0).abs() < 1e-12);
            assert!(t1.dot(&d).abs() < 1e-12 && t2.dot(&d).abs() < 1e-12);
            assert!((t1.cross(&t2) - d).norm() < 1e-12);
        }
    }

    #[test]
    fn aligned_with_x_when_possible() {
        let d = Vec3::new(0.1, 0.7, -0.3).normalize();
        let (t1, _) = tangents(&d);
        // t1 maximises the x component among unit tangents: it is the normalised projection.
        let best = (1.0 - d.x * d.x).sqrt();
        assert!((t1.x - best).abs() < 1e-12);
    }
}
