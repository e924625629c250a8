//! The grasp set: the result of a planning request, as serialised to JSON and sent over the
//! wire (`dnaas.grasp_set/1`, DESIGN.md §5). All geometry is in the frame of the mesh as
//! uploaded, after unit scaling. Everything except `timings_ms` is a pure function of the
//! mesh and the parameters.

use serde::{Deserialize, Serialize};

use crate::params::PlanParams;
use crate::robust::RobustQuality;

/// Schema tag of [`GraspSet`].
pub const SCHEMA: &str = "dnaas.grasp_set/1";

/// A planning result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspSet {
    /// Always [`SCHEMA`].
    pub schema: String,
    /// The mesh the grasps are on.
    pub mesh: MeshInfo,
    /// Every effective parameter.
    pub params: PlanParams,
    /// Hex BLAKE3 of the canonical parameter encoding.
    pub params_hash: String,
    /// Stable resting poses, most probable first.
    pub stable_poses: Vec<PoseOut>,
    /// Collision-free grasps, best robust quality first (ties by id).
    pub grasps: Vec<GraspOut>,
    /// Wall-clock time per stage, filled in by the caller (not deterministic).
    pub timings_ms: Timings,
}

/// Facts about the canonical mesh.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshInfo {
    /// Hex BLAKE3 of the canonical mesh.
    pub hash: String,
    /// Unique vertices.
    pub vertices: usize,
    /// Triangles.
    pub faces: usize,
    /// Watertight and manifold.
    pub closed: bool,
    /// Enclosed volume in m³ (0 when open).
    pub volume: f64,
    /// Centre of mass used by the planner.
    pub center_of_mass: [f64; 3],
    /// Where the centre of mass came from.
    pub com_source: String,
    /// Axis-aligned bounds `[min, max]`.
    pub bounds: [[f64; 3]; 2],
    /// Loader warnings, and a planning one when the part is larger than the gripper opening
    /// in every direction and no grasp has positive quality.
    pub warnings: Vec<String>,
}

/// What the final merge needs to know about the canonical mesh (kept by the coordinator
/// from intake, so it never rebuilds the mesh's BVH).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshSummary {
    /// Canonical hash.
    pub hash: crate::mesh::MeshHash,
    /// Unique vertices.
    pub vertices: usize,
    /// Triangles.
    pub faces: usize,
    /// Watertight and manifold.
    pub closed: bool,
    /// Axis-aligned bounds `[min, max]`.
    pub bounds: [[f64; 3]; 2],
    /// Loader warnings.
    pub warnings: Vec<String>,
}

/// One stable pose and the crane grasps that work from it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseOut {
    /// Pose id (index in this list).
    pub id: u32,
    /// Probability of coming to rest in this pose.
    pub probability: f64,
    /// Rotation object → table frame (rows are the table axes in object coordinates).
    pub rotation: [[f64; 3]; 3],
    /// Translation after the rotation: puts the resting plane at z = 0.
    pub translation: [f64; 3],
    /// Ids of the grasps executable from above in this pose.
    pub crane_grasps: Vec<u32>,
    /// The aligned approach of each crane grasp (same order as `crane_grasps`).
    pub crane_approaches: Vec<[f64; 3]>,
}

/// One grasp.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspOut {
    /// Grasp id.
    pub id: u32,
    /// Midpoint of the contacts.
    pub center: [f64; 3],
    /// Unit grasp axis (contact 0 → contact 1).
    pub axis: [f64; 3],
    /// Distance between the contacts, at most the gripper opening: how far the jaws close.
    /// (DNaaS's `open_width` is the opening itself, the set's `params.gripper.width`.)
    pub width: f64,
    /// Contact points.
    pub contacts: [[f64; 3]; 2],
    /// Outward surface normals at the contacts.
    pub normals: [[f64; 3]; 2],
    /// Collision-free approach direction (unit, normal to the axis).
    pub approach: [f64; 3],
    /// Gripper pose: grasp frame (x approach, y axis, z = x × y) in the mesh frame, row-major.
    pub pose: [[f64; 4]; 4],
    /// Robust quality.
    pub quality: RobustQuality,
}

/// Milliseconds per stage.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// Mass properties, hull, stable poses.
    pub prepare: f64,
    /// Antipodal sampling and pruning.
    pub sample: f64,
    /// Gripper collision checks and crane grasps.
    pub collide: f64,
    /// Monte-Carlo robust quality.
    pub robust: f64,
    /// Whole request.
    pub total: f64,
}
