//! Closing the jaws: the contacts of a grasp on the mesh (reference §7.1, the mesh version
//! DNaaS used). Each jaw starts at full opening, `c ∓ (w/2)·a`, and travels toward the centre;
//! its contact is the first surface hit before the centre. With `facing` (the `dnaas`
//! profile, as Dex-Net's `find_contacts_trimesh`), a hit face whose normal points along the
//! jaw's travel, i.e. a jaw that started inside the material and meets a face from behind, has
//! its normal turned to oppose the jaw; without it that contact slips (quality 0).

use crate::math::{Point3, Vec3};
use crate::object::ObjectModel;
use crate::quality::Contact;

/// The two contacts of the open jaws at `center ± (width/2)·axis` closing along the axis,
/// or `None` when a jaw reaches the centre without touching the surface; `facing` turns
/// each normal against its jaw (module doc).
pub fn close_jaws(
    object: &ObjectModel,
    center: &Point3,
    axis: &Vec3,
    width: f64,
    facing: bool,
) -> Option<[Contact; 2]> {
    let half = width / 2.0;
    let g1 = center - axis * half;
    let g2 = center + axis * half;
    let h1 = object.cast(&g1, axis, half)?;
    let h2 = object.cast(&g2, &-axis, half)?;
    let turn = |n: Vec3, jaw: Vec3| if facing && n.dot(&jaw) > 0.0 { -n } else { n };
    Some([
        Contact { point: h1.point, normal: turn(h1.normal, *axis), in_direction: *axis },
        Contact { point: h2.point, normal: turn(h2.normal, -axis), in_direction: -axis },
    ])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::cuboid;

    #[test]
    fn jaws_close_on_the_box_faces() {
        let object = ObjectModel::new(&cuboid(0.02, 0.04, 0.1)).unwrap();
        let [a, b] = close_jaws(&object, &Point3::origin(), &Vec3::y(), 0.05, false).unwrap();
        assert!((a.point - Point3::new(0.0, -0.02, 0.0)).norm() < 1e-6);
        assert!((b.point - Point3::new(0.0, 0.02, 0.0)).norm() < 1e-6);
        assert!((a.normal + Vec3::y()).norm() < 1e-12);
        assert!((b.normal - Vec3::y()).norm() < 1e-12);
        // Too narrow an opening along the long side: the jaws start inside the box, and the
        // first hit is the far face seen from inside, i.e. a normal along the jaw travel.
        let c = close_jaws(&object, &Point3::origin(), &Vec3::z(), 0.05, false);
        assert!(c.is_none_or(|[a, _]| a.normal.dot(&Vec3::z()) > 0.0));
        // Facing: the same far face, its normal turned against the jaw.
        let c = close_jaws(&object, &Point3::origin(), &Vec3::z(), 0.05, true);
        assert!(c.is_none_or(|[a, b]| a.normal == -Vec3::z() && b.normal == Vec3::z()));
        // Beside the box, nothing to touch.
        let beside = Point3::new(1.0, 0.0, 0.0);
        assert!(close_jaws(&object, &beside, &Vec3::y(), 0.05, true).is_none());
    }
}
