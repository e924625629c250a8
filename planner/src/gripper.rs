//! The parametric parallel-jaw gripper (DNaaS `ParametrizedParallelJawGripper`).
//!
//! Geometry in the grasp frame (x approach, y closing axis, z = x × y, origin at the grasp
//! centre): two tapered fingers and a palm box, all convex; see
//! `shared/reference/dexnet-algorithms.md` §5.

use serde::{Deserialize, Serialize};

/// Gripper dimensions in metres. Field names follow the CLI flags (snake case).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GripperParams {
    /// Maximum opening between the inner finger faces (DNaaS `width`; default 0.05).
    pub width: f64,
    /// Finger length from palm to tip (DNaaS `palm_depth`; default 0.05).
    pub finger_length: f64,
    /// Finger thickness along the closing axis at the tip (DNaaS `fingertip_x`; default 0.01).
    pub fingertip_thickness: f64,
    /// Finger width across the closing axis (DNaaS `fingertip_y`; default 0.01).
    pub fingertip_width: f64,
    /// How far the fingertips reach past the grasp axis along the approach (DNaaS
    /// `gripper_offset`; default 0.01).
    pub offset: f64,
}

impl Default for GripperParams {
    fn default() -> Self {
        GripperParams {
            width: 0.05,
            finger_length: 0.05,
            fingertip_thickness: 0.01,
            fingertip_width: 0.01,
            offset: 0.01,
        }
    }
}
