//! The planner's top-level error: everything that can refuse a request.

use crate::hull3::HullError;
use crate::mesh::MeshError;
use crate::object::ObjectError;
use crate::params::ParamError;

/// Why a request cannot be planned. Every variant is the client's input at fault and maps
/// to exit code 1 / HTTP 4xx.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The mesh file was refused.
    #[error("invalid mesh: {0}")]
    Mesh(#[from] MeshError),
    /// A parameter is out of range.
    #[error("invalid parameter: {0}")]
    Params(#[from] ParamError),
    /// The mesh cannot be indexed.
    #[error("invalid mesh: {0}")]
    Object(#[from] ObjectError),
    /// The mesh is flat or degenerate: it has no 3-D convex hull.
    #[error("invalid mesh: {0}")]
    Hull(#[from] HullError),
}
