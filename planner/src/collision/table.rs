//! The table of a stable pose as a half-space in object coordinates, and the exact test of a
//! gripper part (or its sweep) against it.
//!
//! A stable pose maps object points `v` to the table frame by `R v + t` (rows of `R` = table
//! axes in object coordinates, `t = (0, 0, z)` with `min_v (R v)_z + z = 0`), so the resting
//! plane is `{p : up·p = −t_z}` with `up = R[2, :]`. The table checked for collisions is
//! lowered by the clearance `table_offset` (DNaaS lifts the object by the same `delta`).
//! The solid table is `{p : up·p ≤ height}`: a convex part collides with it iff one of its
//! corners is at or below the plane (touching counts).

use crate::math::{Mat3, Vec3};

/// The table surface `{p : up·p = height}` in object coordinates, solid below.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TablePlane {
    /// Unit normal of the table, pointing up into the object (object coordinates).
    pub up: Vec3,
    /// Height of the table surface along `up`.
    pub height: f64,
}

impl TablePlane {
    /// The plane with normal `up` (normalised here; a zero vector gives a plane that never
    /// collides) at `height`.
    pub fn new(up: Vec3, height: f64) -> TablePlane {
        let n = up.norm();
        let up = if n > 0.0 { up / n } else { Vec3::zeros() };
        TablePlane { up, height: if n > 0.0 { height / n } else { f64::NEG_INFINITY } }
    }

    /// The table of a stable pose `(rotation, translation)` (object → table frame), lowered by
    /// `table_offset` metres.
    pub fn from_pose(rotation: &Mat3, translation: &Vec3, table_offset: f64) -> TablePlane {
        let up = rotation.row(2).transpose();
        TablePlane::new(up, -translation.z - table_offset)
    }

    /// Signed height of `p` above the table surface.
    pub fn elevation(&self, p: &crate::math::Point3) -> f64 {
        self.up.dot(&p.coords) - self.height
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Point3;

    #[test]
    fn plane_of_a_box_resting_on_its_minus_x_face() {
        // Box 0.02 × 0.04 × 0.1 on its −x face: up = +x; rows = (y, z, x); lowest vertex
        // (R v)_z = v_x = −0.01, so t_z = 0.01 and the resting plane is x = −0.01.
        let r = Mat3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0);
        let t = Vec3::new(0.0, 0.0, 0.01);
        let plane = TablePlane::from_pose(&r, &t, 0.005);
        assert_eq!(plane.up, Vec3::x());
        assert!((plane.height + 0.015).abs() < 1e-15);
        // A box corner rests 5 mm above the lowered table.
        assert!((plane.elevation(&Point3::new(-0.01, 0.02, 0.05)) - 0.005).abs() < 1e-15);
        // Same as the table frame z plus the offset: (R v + t)_z + delta.
        let v = Point3::new(0.003, -0.2, 0.7);
        let z = (r * v.coords + t).z;
        assert!((plane.elevation(&v) - (z + 0.005)).abs() < 1e-15);
    }

    #[test]
    fn new_normalises() {
        let p = TablePlane::new(Vec3::new(0.0, 0.0, 2.0), 1.0);
        assert_eq!((p.up, p.height), (Vec3::z(), 0.5));
        let p = TablePlane::new(Vec3::zeros(), 1.0);
        assert!(p.elevation(&Point3::origin()) > 0.0);
    }
}
