//! The planner's top-level error: everything that can refuse a request. Each variant says
//! its cause in its own message and does not expose it again as a `source`, so an error
//! chain (`{:#}`) says the reason once.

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
    Mesh(MeshError),
    /// A parameter is out of range.
    #[error("invalid parameter: {0}")]
    Params(ParamError),
    /// The mesh cannot be indexed.
    #[error("invalid mesh: {0}")]
    Object(ObjectError),
    /// The mesh is flat or degenerate: it has no 3-D convex hull.
    #[error("invalid mesh: {0}")]
    Hull(HullError),
}

impl From<MeshError> for PlanError {
    fn from(e: MeshError) -> Self {
        PlanError::Mesh(e)
    }
}

impl From<ParamError> for PlanError {
    fn from(e: ParamError) -> Self {
        PlanError::Params(e)
    }
}

impl From<ObjectError> for PlanError {
    fn from(e: ObjectError) -> Self {
        PlanError::Object(e)
    }
}

impl From<HullError> for PlanError {
    fn from(e: HullError) -> Self {
        PlanError::Hull(e)
    }
}
