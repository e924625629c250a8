//! The prepare stage: mass properties, centre of mass, convex hull and stable poses.
//!
//! [`PreparedMesh`] is what every worker builds locally from the canonical mesh (the BVH);
//! [`PrepareOutput`] is the small, serialisable result of the prepare task.

use serde::{Deserialize, Serialize};

use crate::hull3::convex_hull;
use crate::mass::{ComSource, MassProperties, cone_centroid, mass_properties};
use crate::math::Point3;
use crate::mesh::{LoadedMesh, Mesh, MeshHash, MeshReport};
use crate::object::ObjectModel;
use crate::output::MeshSummary;
use crate::params::{ComMode, PlanParams};
use crate::pipeline::PlanError;
use crate::sample::SurfaceTable;
use crate::stable_pose::stable_poses;

/// A canonical mesh with its query structures, built once per mesh and shared.
#[derive(Debug, Clone)]
pub struct PreparedMesh {
    /// The canonical mesh.
    pub mesh: Mesh,
    /// Loader findings.
    pub report: MeshReport,
    /// Canonical hash.
    pub hash: MeshHash,
    /// BVH and normals.
    pub object: ObjectModel,
    /// Area table for surface sampling.
    pub surface: SurfaceTable,
}

impl PreparedMesh {
    /// Indexes a loaded mesh.
    pub fn new(loaded: LoadedMesh) -> Result<PreparedMesh, PlanError> {
        let (object, hash) = rayon::join(|| ObjectModel::new(&loaded.mesh), || loaded.mesh.hash());
        Ok(Self::assemble(loaded, hash, object?))
    }

    /// [`PreparedMesh::new`] for a mesh whose hash this process has just computed
    /// (`hash` must be `loaded.mesh.hash()`): the same index, without hashing again.
    pub fn with_hash(loaded: LoadedMesh, hash: MeshHash) -> Result<PreparedMesh, PlanError> {
        debug_assert_eq!(hash, loaded.mesh.hash());
        let object = ObjectModel::new(&loaded.mesh)?;
        Ok(Self::assemble(loaded, hash, object))
    }

    fn assemble(loaded: LoadedMesh, hash: MeshHash, object: ObjectModel) -> PreparedMesh {
        let surface = SurfaceTable::new(&object);
        PreparedMesh { mesh: loaded.mesh, report: loaded.report, hash, object, surface }
    }

    /// The facts the final merge needs about this mesh.
    pub fn summary(&self) -> MeshSummary {
        let (lo, hi) = self.mesh.bounds().unwrap_or_default();
        MeshSummary {
            hash: self.hash,
            vertices: self.mesh.vertices.len(),
            faces: self.mesh.faces.len(),
            closed: self.report.closed,
            bounds: [[lo.x, lo.y, lo.z], [hi.x, hi.y, hi.z]],
            warnings: self.report.warnings.clone(),
        }
    }
}

/// A stable pose as the pipeline passes it between stages.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseInfo {
    /// Probability of resting in this pose.
    pub probability: f64,
    /// Rotation object → table frame, rows.
    pub rotation: [[f64; 3]; 3],
    /// Translation after rotation (0, 0, z).
    pub translation: [f64; 3],
}

/// Result of the prepare stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PrepareOutput {
    /// Mass properties of the mesh (uniform density).
    pub mass: MassProperties,
    /// Centre of mass the planner uses.
    pub com: [f64; 3],
    /// Where it came from.
    pub com_source: ComSource,
    /// Stable poses, most probable first.
    pub poses: Vec<PoseInfo>,
}

/// Computes mass properties, the effective centre of mass and the stable poses.
pub fn prepare(prepared: &PreparedMesh, params: &PlanParams) -> Result<PrepareOutput, PlanError> {
    params.validate()?;
    let settings = params.settings();
    let mass = mass_properties(&prepared.mesh, prepared.report.closed);
    let (com, com_source) = match (params.com, settings.com_mode) {
        (Some(c), _) => (Point3::new(c[0], c[1], c[2]), ComSource::User),
        (None, ComMode::FileOrigin) => (Point3::origin(), ComSource::FileOrigin),
        (None, ComMode::Computed) => (mass.center_of_mass, mass.com_source),
        (None, ComMode::Dnaas) if prepared.report.closed => (mass.center_of_mass, mass.com_source),
        (None, ComMode::Dnaas) => match cone_centroid(&prepared.mesh) {
            Some(c) => (c, ComSource::OpenCentroid),
            None => (mass.center_of_mass, mass.com_source),
        },
    };
    let hull = convex_hull(&prepared.mesh.vertices)?;
    let poses = stable_poses(
        &prepared.mesh.vertices,
        &hull,
        &com,
        settings.pose_mode,
        settings.min_pose_probability,
    );
    let poses = poses
        .iter()
        .map(|p| PoseInfo {
            probability: p.probability,
            rotation: [
                [p.rotation[(0, 0)], p.rotation[(0, 1)], p.rotation[(0, 2)]],
                [p.rotation[(1, 0)], p.rotation[(1, 1)], p.rotation[(1, 2)]],
                [p.rotation[(2, 0)], p.rotation[(2, 1)], p.rotation[(2, 2)]],
            ],
            translation: [p.translation.x, p.translation.y, p.translation.z],
        })
        .collect();
    Ok(PrepareOutput { mass, com: [com.x, com.y, com.z], com_source, poses })
}
