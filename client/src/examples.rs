//! Generated example meshes, addressed as `example:NAME` wherever a mesh path is expected,
//! so a fresh checkout can plan without any mesh file. The meshes go through the same OBJ
//! loader as an uploaded file, so their hashes are what an upload of the same OBJ gives.

use planner::mesh::Mesh;
use planner::shapes::{cuboid, cylinder, icosphere, regular_tetrahedron};

/// Names accepted after `example:`.
pub(crate) const NAMES: [&str; 4] = ["box", "cylinder", "sphere", "tetrahedron"];

/// The example mesh `name` (metres), or `None` for an unknown name.
pub(crate) fn example(name: &str) -> Option<Mesh> {
    Some(match name {
        "box" => cuboid(0.03, 0.045, 0.1),
        "cylinder" => cylinder(0.02, 0.1, 64),
        "sphere" => icosphere(0.03, 3),
        "tetrahedron" => regular_tetrahedron(0.04),
        _ => return None,
    })
}
