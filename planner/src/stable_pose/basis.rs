//! The frame of a resting pose (reference §3.2 steps 6-7, meshpy `_compute_basis` and
//! `get_T_surface_obj`): rotation rows are the table's x, y, z axes in object coordinates,
//! z = up (into the object from the resting plane), x = first principal axis of the hull
//! vertices projected on the table plane; the translation lifts the lowest vertex to z = 0.

use crate::math::{Mat3, Point3, Vec3};

/// Rotation (object -> table frame) of a pose with unit `up`, per meshpy: provisional
/// `x0 = normalise(-up_y, up_x, 0)` (or `+x` when `up = ±z`), `y0 = up × x0`; then
/// `x` = first principal direction of `hull_points` projected on the `(x0, y0)` plane, signed
/// as scikit-learn's PCA signs it (the point with the largest |score| scores positive, first
/// such point on ties), and `y = up × x`. The result is orthonormal with determinant +1.
pub fn pose_rotation(up: &Vec3, hull_points: &[Point3]) -> Mat3 {
    let z = *up;
    let t = Vec3::new(-z.y, z.x, 0.0);
    let x0 = if t.norm() == 0.0 { Vec3::x() } else { t.normalize() };
    let y0 = z.cross(&x0).normalize();
    let x = principal_direction(&x0, &y0, hull_points).unwrap_or(x0);
    let y = z.cross(&x);
    Mat3::from_rows(&[x.transpose(), y.transpose(), z.transpose()])
}

/// First principal direction (unit, in 3-D) of the points' coordinates along `(e0, e1)`.
fn principal_direction(e0: &Vec3, e1: &Vec3, points: &[Point3]) -> Option<Vec3> {
    if points.is_empty() {
        return None;
    }
    let q: Vec<(f64, f64)> =
        points.iter().map(|p| (e0.dot(&p.coords), e1.dot(&p.coords))).collect();
    let n = q.len() as f64;
    let mx = q.iter().map(|v| v.0).sum::<f64>() / n;
    let my = q.iter().map(|v| v.1).sum::<f64>() / n;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for &(a, b) in &q {
        let (a, b) = (a - mx, b - my);
        sxx += a * a;
        sxy += a * b;
        syy += b * b;
    }
    let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let (c, s) = (theta.cos(), theta.sin());
    // Sign: the sample with the largest |score| gets a positive score.
    let mut best = (0.0f64, 0.0f64);
    for &(a, b) in &q {
        let score = (a - mx) * c + (b - my) * s;
        if score.abs() > best.0 {
            best = (score.abs(), score);
        }
    }
    let sign = if best.1 < 0.0 { -1.0 } else { 1.0 };
    let x = (e0 * c + e1 * s) * sign;
    let len = x.norm();
    (len > 0.0).then(|| x / len)
}

/// Translation `(0, 0, -min_v (R v)_z)` that puts the lowest of `points` on the table z = 0.
pub fn table_translation(rotation: &Mat3, points: &[Point3]) -> Vec3 {
    let up = rotation.row(2).transpose();
    let lowest = points.iter().map(|p| up.dot(&p.coords)).fold(f64::INFINITY, f64::min);
    if lowest.is_finite() { Vec3::new(0.0, 0.0, -lowest) } else { Vec3::zeros() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_pose_aligns_x_with_the_long_side() {
        // Box 1 x 2 x 3 resting on its -z face (up = +z): long side in the table plane is y.
        let m = crate::shapes::cuboid(1.0, 2.0, 3.0);
        let r = pose_rotation(&Vec3::z(), &m.vertices);
        assert!((r.row(0).transpose().dot(&Vec3::y()).abs() - 1.0).abs() < 1e-12);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        assert!((r * r.transpose() - Mat3::identity()).norm() < 1e-12);
        let t = table_translation(&r, &m.vertices);
        assert!((t - Vec3::new(0.0, 0.0, 1.5)).norm() < 1e-12);
        // Up = -x: the long in-plane side is z.
        let r = pose_rotation(&-Vec3::x(), &m.vertices);
        assert!((r.row(0).transpose().dot(&Vec3::z()).abs() - 1.0).abs() < 1e-12);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        assert_eq!(r.row(2).transpose(), -Vec3::x());
    }

    #[test]
    fn pca_sign_puts_the_extreme_point_on_the_positive_side() {
        // Points along a line in the table plane, one far outlier at negative x.
        let pts: Vec<Point3> =
            [-5.0, 0.0, 1.0, 2.0].iter().map(|&x| Point3::new(x, 0.01 * x * x, 0.0)).collect();
        let r = pose_rotation(&Vec3::z(), &pts);
        let x = r.row(0).transpose();
        assert!(x.dot(&Vec3::new(-1.0, 0.0, 0.0)) > 0.99, "{x}");
    }
}
