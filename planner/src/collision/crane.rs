//! Crane grasps of a stable pose (reference §10): grasps whose axis is nearly parallel to
//! the table, approached from above, free of the object and of the table.

use super::approach::Checker;
use super::table::TablePlane;
use crate::grasp::approach_direction;
use crate::gripper::GripperModel;
use crate::math::{Point3, Vec3};
use crate::object::ObjectModel;
use crate::params::Settings;

/// The approach angle that points most nearly down at the table: the argmax over the
/// `steps`-point grid `θ_k = 2πk/steps` of `x(θ_k)·(−up)`, ties to the last (DNaaS).
/// `None` when `steps == 0`.
pub fn table_aligned_angle(axis: &Vec3, up: &Vec3, steps: usize) -> Option<f64> {
    let mut best: Option<(f64, f64)> = None;
    for k in 0..steps {
        let theta = std::f64::consts::TAU * k as f64 / steps as f64;
        let down = -approach_direction(axis, theta).dot(up);
        if best.is_none_or(|(b, _)| down >= b) {
            best = Some((down, theta));
        }
    }
    best.map(|(_, theta)| theta)
}

/// The crane approach angle of a grasp on the stable pose whose table is `table`, or `None`.
///
/// Skipped (`None`) unless the axis is within `settings.crane_tolerance` of the table plane
/// (`asin |up·a| <` tolerance). Then, from the aligned angle θ* of [`table_aligned_angle`]
/// (`settings.crane_alignment_steps`), tries `θ* + φ` for each `φ` of
/// `settings.crane_offsets` in order; the first approach free of the object and of the table
/// along the whole path wins. The angle is returned in `[0, 2π)`.
pub fn crane_angle(
    object: &ObjectModel,
    gripper: &GripperModel,
    center: &Point3,
    axis: &Vec3,
    table: &TablePlane,
    settings: &Settings,
) -> Option<f64> {
    let tilt = table.up.dot(axis).abs().min(1.0).asin();
    if tilt.partial_cmp(&settings.crane_tolerance) != Some(std::cmp::Ordering::Less) {
        return None;
    }
    let aligned = table_aligned_angle(axis, &table.up, settings.crane_alignment_steps)?;
    let checker = Checker::new(object, gripper, settings);
    let mut hint = None;
    settings
        .crane_offsets
        .iter()
        .map(|phi| (aligned + phi).rem_euclid(std::f64::consts::TAU))
        .find(|&theta| checker.is_free_hinted(center, axis, theta, Some(table), &mut hint))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aligned_angle_points_down_and_ties_go_last() {
        // Axis y: x(θ) = cos θ·x + sin θ·z. With up = +x the best is θ = π (k = 32 of 64).
        let t = table_aligned_angle(&Vec3::y(), &Vec3::x(), 64).unwrap();
        assert!((t - std::f64::consts::PI).abs() < 1e-12);
        // up = −z: x(θ)·z = sin θ, best at θ = π/2 (k = 16).
        let t = table_aligned_angle(&Vec3::y(), &-Vec3::z(), 64).unwrap();
        assert!((t - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // up parallel to the axis: every angle ties at 0, the last one wins.
        let t = table_aligned_angle(&Vec3::y(), &Vec3::y(), 64).unwrap();
        assert!((t - std::f64::consts::TAU * 63.0 / 64.0).abs() < 1e-12);
        assert_eq!(table_aligned_angle(&Vec3::y(), &Vec3::x(), 0), None);
    }
}
