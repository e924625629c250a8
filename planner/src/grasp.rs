//! Parallel-jaw grasps and their frames (Dex-Net's `ParallelJawPtGrasp3D` conventions).
//!
//! Grasp frame: `x` = approach direction (out of the palm toward the object), `y` = the grasp
//! axis (closing direction), `z = x × y`; origin at the grasp centre. The approach angle θ
//! rotates the frame about the axis: `x(θ) = cos θ x0 + sin θ z0`, where
//! `x0 = normalise(a_y, -a_x, 0)` (or `+x` when `a ∥ z`) and `z0 = x0 × a`.

use serde::{Deserialize, Serialize};

use crate::math::{Mat3, Mat4, Point3, Vec3, dexnet_perpendicular};

/// An antipodal grasp on the mesh, in the mesh frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Grasp {
    /// Midpoint of the two contacts.
    pub center: Point3,
    /// Unit grasp axis, from contact 0 to contact 1.
    pub axis: Vec3,
    /// Maximum opening of the gripper used for this grasp (metres).
    pub width: f64,
    /// Contact points on the surface.
    pub contacts: [Point3; 2],
    /// Outward unit surface normals at the contacts.
    pub normals: [Vec3; 2],
}

impl Grasp {
    /// Distance between the two contacts.
    pub fn contact_width(&self) -> f64 {
        (self.contacts[1] - self.contacts[0]).norm()
    }
}

/// The unrotated frame axes `(x0, z0)` for grasp axis `a` (unit).
#[inline]
pub fn base_axes(axis: &Vec3) -> (Vec3, Vec3) {
    let x0 = dexnet_perpendicular(axis);
    let z0 = x0.cross(axis);
    (x0, z0)
}

/// Approach direction `x(θ)` for grasp axis `a` (unit) and approach angle θ.
#[inline]
pub fn approach_direction(axis: &Vec3, theta: f64) -> Vec3 {
    let (x0, z0) = base_axes(axis);
    x0 * theta.cos() + z0 * theta.sin()
}

/// Rotation of the grasp frame in the mesh frame: columns `[x(θ), a, z(θ)]`.
pub fn grasp_rotation(axis: &Vec3, theta: f64) -> Mat3 {
    let (x0, z0) = base_axes(axis);
    let (s, c) = theta.sin_cos();
    let x = x0 * c + z0 * s;
    let z = -x0 * s + z0 * c;
    Mat3::from_columns(&[x, *axis, z])
}

/// 4x4 pose of the grasp frame in the mesh frame (rotation [`grasp_rotation`], origin `c`).
pub fn grasp_pose(center: &Point3, axis: &Vec3, theta: f64) -> Mat4 {
    let r = grasp_rotation(axis, theta);
    let mut m = Mat4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&center.coords);
    m
}

/// Dex-Net's grasp distance for coverage pruning:
/// `|c1 − c2| + α·(2/π)·acos(|a1·a2|)` (the axis sign is meaningless).
pub fn grasp_distance(c1: &Point3, a1: &Vec3, c2: &Point3, a2: &Vec3, alpha: f64) -> f64 {
    let d = (c1 - c2).norm();
    let cos = a1.dot(a2).abs().min(1.0);
    d + alpha * std::f64::consts::FRAC_2_PI * cos.acos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_is_right_handed_and_orthonormal() {
        for axis in [Vec3::x(), Vec3::z(), Vec3::new(0.3, -0.4, 0.866).normalize()] {
            for k in 0..8 {
                let r = grasp_rotation(&axis, k as f64 * 0.7);
                assert!((r.transpose() * r - Mat3::identity()).norm() < 1e-12);
                assert!((r.determinant() - 1.0).abs() < 1e-12);
                assert!((r.column(1) - axis).norm() < 1e-12);
                let x = approach_direction(&axis, k as f64 * 0.7);
                assert!((r.column(0) - x).norm() < 1e-12);
                assert!(x.dot(&axis).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn grasp_distance_ignores_axis_sign() {
        let c = Point3::origin();
        let a = Vec3::x();
        assert_eq!(grasp_distance(&c, &a, &c, &-a, 0.05), 0.0);
        let d = grasp_distance(&c, &a, &c, &Vec3::y(), 0.05);
        assert!((d - 0.05).abs() < 1e-12);
    }
}
