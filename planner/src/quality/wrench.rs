//! The wrench set of a grasp: points in R^6 whose convex hull the metrics examine
//! (reference §8.2).
//!
//! For each contact, for each cone edge `f_j` ([`super::friction_cone()`]): the point
//! `n_mag · [f_j ; ts · (p − com) × f_j]`. With soft fingers, then `2·N` pure torsion points:
//! first `[0 ; +π r_f² μ ts · n_mag d_i]` for every contact `i`, then the same with `−`.
//! Two contacts with `N_c = 3` give 10 points; with `N_c = 8`, 20.

use super::contact::Contact;
use super::friction_cone::{cone_frame, edge_angle};
use super::{MAX_CONE_FACES, QualityConfig, QualityError};
use crate::math::{Point3, Vec3};

/// A wrench `[force ; torque]`.
pub type Wrench = [f64; 6];

/// Fills `out` (cleared first) with the wrench set of `contacts` about `com`.
///
/// Returns `Ok(false)`, with `out` cleared, when some contact slips out of its cone (Dex-Net
/// `all_contacts_required`: such a grasp scores 0).
pub fn wrench_set(
    contacts: &[Contact],
    com: &Point3,
    cfg: &QualityConfig,
    out: &mut Vec<Wrench>,
) -> Result<bool, QualityError> {
    out.clear();
    cfg.validate(contacts.len())?;
    if !com.coords.iter().all(|v| v.is_finite()) {
        return Err(QualityError::CenterOfMass);
    }
    let mu = cfg.friction;
    let ts = cfg.torque_scaling;
    let mut dirs = [(0.0, 0.0); MAX_CONE_FACES];
    for (j, dir) in dirs.iter_mut().enumerate().take(cfg.cone_faces) {
        let (s, c) = edge_angle(j, cfg.cone_faces).sin_cos();
        *dir = (c, s);
    }
    // Scaled inward normals for the torsion points, written after the cone points.
    let mut torsion_dirs = [Vec3::zeros(); MAX_TORSION_CONTACTS];
    let soft = cfg.soft_fingers;
    for (index, c) in contacts.iter().enumerate() {
        let frame = cone_frame(c, index, cfg.tangents)?;
        if !frame.holds(mu) {
            out.clear();
            return Ok(false);
        }
        let arm = (c.point - com) * ts;
        for &(co, s) in &dirs[..cfg.cone_faces] {
            let f = frame.edge(mu, co, s) * frame.n_mag;
            out.push(join(&f, &arm.cross(&f)));
        }
        if soft && index < MAX_TORSION_CONTACTS {
            torsion_dirs[index] = frame.inward * frame.n_mag;
        }
    }
    if soft {
        let k = std::f64::consts::PI * cfg.finger_radius * cfg.finger_radius * mu * ts;
        for sign in [1.0, -1.0] {
            for d in &torsion_dirs[..contacts.len()] {
                out.push(join(&Vec3::zeros(), &(d * (sign * k))));
            }
        }
    }
    Ok(true)
}

/// Contacts with torsion points at most (bounded by [`super::MAX_WRENCH_POINTS`] / 3).
const MAX_TORSION_CONTACTS: usize = super::MAX_WRENCH_POINTS / 3;

#[inline]
fn join(f: &Vec3, t: &Vec3) -> Wrench {
    [f.x, f.y, f.z, t.x, t.y, t.z]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pair(r: f64) -> [Contact; 2] {
        [
            Contact::new(Point3::new(r, 0.0, 0.0), Vec3::x(), -Vec3::x()),
            Contact::new(Point3::new(-r, 0.0, 0.0), -Vec3::x(), Vec3::x()),
        ]
    }

    #[test]
    fn layout_and_values() {
        let cfg = QualityConfig { cone_faces: 4, ..QualityConfig::dnaas() };
        let mut w = Vec::new();
        assert!(wrench_set(&pair(0.02), &Point3::origin(), &cfg, &mut w).unwrap());
        assert_eq!(w.len(), 12);
        // Contact 0, edge 0: d = -x, t1 = +y: f = (-1, 0.5, 0); τ = ts (0.02 x) × f.
        let expect = [-1.0, 0.5, 0.0, 0.0, 0.0, 100.0 * 0.02 * 0.5];
        for (a, b) in w[0].iter().zip(expect) {
            assert!((a - b).abs() < 1e-12, "{:?}", w[0]);
        }
        let k = std::f64::consts::PI * 1e-4 * 0.5 * 100.0;
        assert_eq!(w[8], [0.0, 0.0, 0.0, -k, 0.0, 0.0]);
        assert_eq!(w[9], [0.0, 0.0, 0.0, k, 0.0, 0.0]);
        assert_eq!(w[10], [0.0, 0.0, 0.0, k, 0.0, 0.0]);
        assert_eq!(w[11], [0.0, 0.0, 0.0, -k, 0.0, 0.0]);
    }

    #[test]
    fn slipping_contact_gives_false_and_n_mag_scales() {
        let cfg = QualityConfig::dnaas();
        let mut w = Vec::new();
        let mut cs = pair(0.02);
        let tilt: f64 = 0.3;
        cs[0].in_direction = Vec3::new(-tilt.cos(), tilt.sin(), 0.0);
        assert!(wrench_set(&cs, &Point3::origin(), &cfg, &mut w).unwrap());
        assert!((w[0][0] + tilt.cos()).abs() < 1e-12);
        cs[0].in_direction = Vec3::new(-0.5, 0.5, 0.0);
        assert!(!wrench_set(&cs, &Point3::origin(), &cfg, &mut w).unwrap());
        assert!(w.is_empty());
    }
}
