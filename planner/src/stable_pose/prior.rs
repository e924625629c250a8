//! Prior probability of landing on a hull face: the solid angle it subtends at the centre of
//! mass over 4π (Goldberg et al. 1999; reference §3.1).
//!
//! Computed with Van Oosterom–Strackee, `tan(Ω/2) = |a·(b×c)| / (|a||b||c| + (a·b)|c| +
//! (a·c)|b| + (b·c)|a|)` for `a, b, c` the corners relative to the COM, evaluated with
//! `atan2` so that Ω ∈ [0, 2π] for any triangle. meshpy used L'Huilier's formula with arc
//! lengths from `acos`, which is the same quantity but loses precision on small triangles.

use crate::math::Point3;

/// Unsigned solid angle (steradians) of triangle `(a, b, c)` seen from `eye`.
/// On the triangle's plane it is 0 outside the triangle and 2π inside it; 0 on a corner.
pub fn solid_angle(eye: &Point3, a: &Point3, b: &Point3, c: &Point3) -> f64 {
    let (ra, rb, rc) = (a - eye, b - eye, c - eye);
    let (la, lb, lc) = (ra.norm(), rb.norm(), rc.norm());
    let num = ra.dot(&rb.cross(&rc)).abs();
    let den = la * lb * lc + ra.dot(&rb) * lc + ra.dot(&rc) * lb + rb.dot(&rc) * la;
    if num == 0.0 && den == 0.0 {
        return 0.0;
    }
    2.0 * num.atan2(den)
}

/// Solid angle of triangle `(a, b, c)` seen from `com`, over 4π.
pub fn triangle_prior(com: &Point3, a: &Point3, b: &Point3, c: &Point3) -> f64 {
    solid_angle(com, a, b, c) / (4.0 * std::f64::consts::PI)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn octant_is_an_eighth_of_the_sphere() {
        let o = Point3::origin();
        let (x, y, z) =
            (Point3::new(1.0, 0.0, 0.0), Point3::new(0.0, 2.0, 0.0), Point3::new(0.0, 0.0, 3.0));
        assert!((solid_angle(&o, &x, &y, &z) - PI / 2.0).abs() < 1e-15);
        // Orientation does not matter.
        assert!((solid_angle(&o, &x, &z, &y) - PI / 2.0).abs() < 1e-15);
    }

    #[test]
    fn box_face_matches_the_closed_form() {
        // Face z = C/2 of a box A x B x C seen from the centre (reference §13.3).
        let (a, b, c) = (1.0f64, 2.0f64, 3.0f64);
        let (x, y, z) = (a / 2.0, b / 2.0, c / 2.0);
        let exact = 4.0 * (x * y / (z * (x * x + y * y + z * z).sqrt())).atan();
        let o = Point3::origin();
        let p = [
            Point3::new(-x, -y, z),
            Point3::new(x, -y, z),
            Point3::new(x, y, z),
            Point3::new(-x, y, z),
        ];
        let two = solid_angle(&o, &p[0], &p[1], &p[2]) + solid_angle(&o, &p[0], &p[2], &p[3]);
        assert!((two - exact).abs() < 1e-15);
        assert!((exact / (4.0 * PI) - 0.056126).abs() < 5e-7);
    }

    #[test]
    fn faces_of_a_closed_surface_sum_to_one_even_beyond_a_hemisphere() {
        // A tetrahedron seen from a point near one face: one face subtends almost 2π.
        let t = [
            Point3::new(1.0, 1.0, 1.0),
            Point3::new(1.0, -1.0, -1.0),
            Point3::new(-1.0, 1.0, -1.0),
            Point3::new(-1.0, -1.0, 1.0),
        ];
        let eye = Point3::new(0.3, 0.3, -0.35);
        let faces = [[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]];
        let s: f64 = faces.iter().map(|f| triangle_prior(&eye, &t[f[0]], &t[f[1]], &t[f[2]])).sum();
        assert!((s - 1.0).abs() < 1e-14, "{s}");
        let on_plane = Point3::new(5.0, 5.0, 0.0);
        let flat = solid_angle(
            &on_plane,
            &Point3::new(0.0, 0.0, 0.0),
            &Point3::new(1.0, 0.0, 0.0),
            &Point3::new(0.0, 1.0, 0.0),
        );
        assert_eq!(flat, 0.0);
    }
}
