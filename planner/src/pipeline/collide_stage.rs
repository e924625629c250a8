//! The collide stage: for each grasp of a chunk, the first collision-free approach angle
//! and, per stable pose, whether it is a crane grasp (approach from above, free of object and
//! table).

use serde::{Deserialize, Serialize};

use crate::collision::{TablePlane, crane_angle, first_free_angle};
use crate::grasp::{Grasp, approach_direction};
use crate::gripper::GripperModel;
use crate::math::{Mat3, Vec3};
use crate::object::ObjectModel;
use crate::params::Settings;
use crate::pipeline::PoseInfo;

/// Collision outcome of one grasp.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CollideResult {
    /// Index of the grasp in the candidate pool.
    pub pool_index: u32,
    /// First collision-free approach angle, if any.
    pub approach_angle: Option<f64>,
    /// `(pose index, aligned approach direction)` for every pose this grasp is a crane
    /// grasp of.
    pub crane: Vec<(u32, [f64; 3])>,
}

/// Checks the pool grasps `items` = `(pool index, grasp)`; the output is parallel to it.
pub fn collide_chunk(
    object: &ObjectModel,
    gripper: &GripperModel,
    poses: &[PoseInfo],
    settings: &Settings,
    items: &[(u32, Grasp)],
) -> Vec<CollideResult> {
    let tables: Vec<TablePlane> = poses
        .iter()
        .map(|p| {
            let r = Mat3::from_row_slice(&[
                p.rotation[0][0],
                p.rotation[0][1],
                p.rotation[0][2],
                p.rotation[1][0],
                p.rotation[1][1],
                p.rotation[1][2],
                p.rotation[2][0],
                p.rotation[2][1],
                p.rotation[2][2],
            ]);
            let t = Vec3::new(p.translation[0], p.translation[1], p.translation[2]);
            TablePlane::from_pose(&r, &t, settings.table_offset)
        })
        .collect();
    items
        .iter()
        .map(|(idx, g)| {
            let angle = first_free_angle(object, gripper, &g.center, &g.axis, settings);
            let crane = if angle.is_some() {
                tables
                    .iter()
                    .enumerate()
                    .filter_map(|(k, t)| {
                        crane_angle(object, gripper, &g.center, &g.axis, t, settings).map(|th| {
                            let a = approach_direction(&g.axis, th);
                            (k as u32, [a.x, a.y, a.z])
                        })
                    })
                    .collect()
            } else {
                Vec::new()
            };
            CollideResult { pool_index: *idx, approach_angle: angle, crane }
        })
        .collect()
}

/// Keeps the collision-free grasps in pool order, at most `limit`; returns
/// `(pool index, approach angle)` pairs. Their position in this list is the final grasp id.
pub fn select_free(results: &[CollideResult], limit: usize) -> Vec<(u32, f64)> {
    results.iter().filter_map(|r| r.approach_angle.map(|a| (r.pool_index, a))).take(limit).collect()
}
