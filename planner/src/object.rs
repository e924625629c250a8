//! The object as the queries see it: a parry3d `TriMesh` (f32 BVH) beside the f64 mesh,
//! with outward face normals, for ray casts (contacts, sampling) and collision tests.
//!
//! Built once per prepared mesh and shared read-only across threads.

use parry3d::query::{Ray, RayCast};
use parry3d::shape::{FeatureId, TriMesh, TriMeshFlags};

use crate::math::{Point3, Vec3, from_parry_point, to_parry_point, to_parry_vec};
use crate::mesh::Mesh;

/// The object could not be turned into a query structure.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ObjectError {
    /// parry3d refused the triangle mesh.
    #[error("the mesh cannot be indexed for ray casts: {0}")]
    TriMesh(String),
    /// No triangles.
    #[error("the mesh has no triangles")]
    Empty,
}

/// A ray hit on the object surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray direction.
    pub distance: f64,
    /// Hit point.
    pub point: Point3,
    /// Index of the hit face.
    pub face: u32,
    /// Outward unit normal of the hit face (f64, from the canonical mesh).
    pub normal: Vec3,
}

/// The object mesh indexed for queries.
#[derive(Clone)]
pub struct ObjectModel {
    trimesh: TriMesh,
    normals: Vec<Vec3>,
    areas: Vec<f64>,
}

impl std::fmt::Debug for ObjectModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ObjectModel").field("faces", &self.normals.len()).finish()
    }
}

impl ObjectModel {
    /// Indexes `mesh` (welded and wound outward).
    pub fn new(mesh: &Mesh) -> Result<ObjectModel, ObjectError> {
        if mesh.faces.is_empty() {
            return Err(ObjectError::Empty);
        }
        let verts = mesh.vertices.iter().map(to_parry_point).collect();
        let trimesh = TriMesh::with_flags(verts, mesh.faces.clone(), TriMeshFlags::empty())
            .map_err(|e| ObjectError::TriMesh(e.to_string()))?;
        let mut normals = Vec::with_capacity(mesh.faces.len());
        let mut areas = Vec::with_capacity(mesh.faces.len());
        for f in 0..mesh.faces.len() {
            let n = mesh.face_cross(f);
            let len = n.norm();
            areas.push(len / 2.0);
            normals.push(if len > 0.0 { n / len } else { Vec3::zeros() });
        }
        Ok(ObjectModel { trimesh, normals, areas })
    }

    /// The parry3d mesh (f32), in the mesh frame.
    pub fn trimesh(&self) -> &TriMesh {
        &self.trimesh
    }

    /// Outward unit normal of face `f`.
    pub fn normal(&self, f: u32) -> Vec3 {
        self.normals[f as usize]
    }

    /// Area of every face, in face order.
    pub fn areas(&self) -> &[f64] {
        &self.areas
    }

    /// Number of faces.
    pub fn face_count(&self) -> usize {
        self.normals.len()
    }

    /// First surface hit of the ray `origin + t·dir`, `0 <= t <= max_dist` (`dir` unit).
    pub fn cast(&self, origin: &Point3, dir: &Vec3, max_dist: f64) -> Option<Hit> {
        let ray = Ray::new(to_parry_point(origin), to_parry_vec(dir));
        let hit = self.trimesh.cast_local_ray_and_get_normal(&ray, max_dist as f32, false)?;
        let face = match hit.feature {
            FeatureId::Face(f) => f % self.normals.len() as u32,
            _ => return None,
        };
        let distance = hit.time_of_impact as f64;
        let point = origin + dir * distance;
        Some(Hit { distance, point, face, normal: self.normals[face as usize] })
    }

    /// The point of the surface at barycentric coordinates `(u, v)` of face `f`.
    pub fn surface_point(&self, f: u32, u: f64, v: f64) -> Point3 {
        let tri = self.trimesh.triangle(f);
        let (a, b, c) =
            (from_parry_point(&tri.a), from_parry_point(&tri.b), from_parry_point(&tri.c));
        a + (b - a) * u + (c - a) * v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::cuboid;

    #[test]
    fn ray_hits_the_box_face_with_its_outward_normal() {
        let m = ObjectModel::new(&cuboid(0.02, 0.04, 0.1)).unwrap();
        let h = m.cast(&Point3::new(-1.0, 0.0, 0.0), &Vec3::x(), 10.0).unwrap();
        assert!((h.distance - 0.99).abs() < 1e-6, "{h:?}");
        assert!((h.normal - (-Vec3::x())).norm() < 1e-12);
        // From inside, the ray exits through the far face.
        let h = m.cast(&Point3::new(0.0, 0.0, 0.0), &Vec3::z(), 10.0).unwrap();
        assert!((h.distance - 0.05).abs() < 1e-6);
        assert!((h.normal - Vec3::z()).norm() < 1e-12);
        assert!(m.cast(&Point3::new(-1.0, 0.0, 0.0), &-Vec3::x(), 10.0).is_none());
    }
}
