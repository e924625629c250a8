//! Two-contact force closure: Nguyen's antipodality test (reference §8.1).
//!
//! For each contact `i` with unit inward normal `d_i` and the other contact point `p_j`,
//! `α_i = acos(|d_i·(p_j − p_i)| / |p_j − p_i|)` (absolute value: normals may be unoriented);
//! closure holds iff both `α_i ≤ atan μ`. Coincident points (or a zero normal, or any
//! non-finite value) give `false`.

use super::contact::Contact;

/// Contacts closer than this (metres) count as coincident.
const COINCIDENT: f64 = 1e-12;

/// True when the two contacts form a force-closure grasp with friction `friction`.
pub fn force_closure(c1: &Contact, c2: &Contact, friction: f64) -> bool {
    if !(c1.is_finite() && c2.is_finite() && friction.is_finite() && friction >= 0.0) {
        return false;
    }
    let v = c2.point - c1.point;
    let dist = v.norm();
    if dist <= COINCIDENT {
        return false;
    }
    let limit = friction.atan();
    [(c1, v), (c2, -v)].iter().all(|(c, towards)| match c.inward() {
        Some(d) => (d.dot(towards).abs() / dist).min(1.0).acos() <= limit,
        None => false,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Point3, Vec3};

    fn contact(p: [f64; 3], n: [f64; 3]) -> Contact {
        let n = Vec3::from(n).normalize();
        Contact::new(Point3::from(p), n, -n)
    }

    #[test]
    fn antipodal_box_pair_closes() {
        let a = contact([0.02, 0.0, 0.0], [1.0, 0.0, 0.0]);
        let b = contact([-0.02, 0.0, 0.0], [-1.0, 0.0, 0.0]);
        assert!(force_closure(&a, &b, 0.5));
        assert!(force_closure(&a, &b, 0.0));
        // Unoriented normals are accepted (absolute value).
        let flipped = contact([-0.02, 0.0, 0.0], [1.0, 0.0, 0.0]);
        assert!(force_closure(&a, &flipped, 0.5));
    }

    #[test]
    fn coincident_points_and_perpendicular_normals_fail() {
        let a = contact([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]);
        assert!(!force_closure(&a, &a, 0.5));
        let b = contact([-0.02, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let c = contact([0.02, 0.0, 0.0], [1.0, 0.0, 0.0]);
        assert!(!force_closure(&c, &b, 0.5));
        assert!(!force_closure(&c, &b, f64::NAN));
    }
}
