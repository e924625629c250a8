//! Point-in-closed-surface tests by the winding number (sum of signed solid angles, Van
//! Oosterom and Strackee 1983). Used to tell an outer shell from a cavity wall when choosing
//! the outward winding of each closed piece.

use crate::math::{Point3, Vec3};

/// `|(a-p) . ((b-p) x (c-p))|` below this fraction of `|a-p| |b-p| |c-p|`: `p` lies in the
/// triangle's plane.
const COPLANAR: f64 = 1e-12;

/// Signed solid angle of triangle `(a, b, c)` seen from `p` (positive when the triangle is
/// counter-clockwise seen from `p`), in steradians.
pub(crate) fn solid_angle(p: &Point3, a: &Point3, b: &Point3, c: &Point3) -> f64 {
    let (ra, rb, rc): (Vec3, Vec3, Vec3) = (a - p, b - p, c - p);
    let (la, lb, lc) = (ra.norm(), rb.norm(), rc.norm());
    let num = ra.dot(&rb.cross(&rc));
    // `p` in the triangle's plane (up to rounding): seen edge-on the angle is 0, or +-2 pi
    // with the sign of the rounding noise when `p` lies on the triangle itself. Count 0, so
    // a point on a surface gets the same winding number whatever the corner order.
    if num.abs() <= COPLANAR * la * lb * lc {
        return 0.0;
    }
    let den = la * lb * lc + ra.dot(&rb) * lc + ra.dot(&rc) * lb + rb.dot(&rc) * la;
    2.0 * num.atan2(den)
}

/// Winding number of the triangles `faces` (with `flip[f]` reversing face `f`) around `p`:
/// about +-1 inside a closed surface, 0 outside.
pub(crate) fn winding_number(
    p: &Point3,
    positions: &[Point3],
    triangles: &[[u32; 3]],
    faces: &[u32],
    flip: impl Fn(u32) -> bool,
) -> f64 {
    let total: f64 = faces
        .iter()
        .map(|&f| {
            let [a, b, c] = triangles[f as usize].map(|i| positions[i as usize]);
            let w = solid_angle(p, &a, &b, &c);
            if flip(f) { -w } else { w }
        })
        .sum();
    total / (4.0 * std::f64::consts::PI)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::cuboid;

    #[test]
    fn winding_number_of_a_box() {
        let m = cuboid(1.0, 2.0, 3.0);
        let faces: Vec<u32> = (0..m.faces.len() as u32).collect();
        let w = |p: Point3| winding_number(&p, &m.vertices, &m.faces, &faces, |_| false);
        assert!((w(Point3::new(0.1, 0.2, 0.3)) - 1.0).abs() < 1e-9);
        assert!(w(Point3::new(0.6, 0.0, 0.0)).abs() < 1e-9);
        let flipped = winding_number(&Point3::origin(), &m.vertices, &m.faces, &faces, |_| true);
        assert!((flipped + 1.0).abs() < 1e-9);
    }
}
