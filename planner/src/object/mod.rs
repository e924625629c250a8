//! The object as the queries see it: an f32 bounding-volume hierarchy of its triangles
//! (`bvh`) beside the f64 mesh's outward face normals and areas, for ray casts (contacts,
//! sampling) and collision tests.
//!
//! Built once per prepared mesh and shared read-only across threads.

mod bvh;

use parry3d::query::Ray;
use rayon::prelude::*;

use crate::math::{PPoint, Point3, Vec3, from_parry_point, to_parry_point, to_parry_vec};
use crate::mesh::Mesh;

pub(crate) use bvh::FaceBvh;

/// The object could not be turned into a query structure.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ObjectError {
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
    vertices: Vec<PPoint>,
    faces: Vec<[u32; 3]>,
    bvh: FaceBvh,
    normals: Vec<Vec3>,
    areas: Vec<f64>,
}

impl std::fmt::Debug for ObjectModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ObjectModel").field("faces", &self.normals.len()).finish()
    }
}

thread_local! {
    /// [`ObjectModel::hits`]'s unsorted hits, kept between calls (one allocation per thread).
    static RAW_HITS: std::cell::RefCell<Vec<(u32, f32)>> = const { std::cell::RefCell::new(Vec::new()) };
}

impl ObjectModel {
    /// Indexes `mesh` (welded and wound outward).
    pub fn new(mesh: &Mesh) -> Result<ObjectModel, ObjectError> {
        if mesh.faces.is_empty() {
            return Err(ObjectError::Empty);
        }
        let vertices: Vec<PPoint> = mesh.vertices.iter().map(to_parry_point).collect();
        let faces = mesh.faces.clone();
        // The hierarchy beside the normals and areas (each face's own arithmetic: the same
        // on any pool).
        let (bvh, (normals, areas)) = rayon::join(
            || FaceBvh::new(&vertices, &faces),
            || {
                (0..mesh.faces.len())
                    .into_par_iter()
                    .map(|f| {
                        let n = mesh.face_cross(f);
                        let len = n.norm();
                        (if len > 0.0 { n / len } else { Vec3::zeros() }, len / 2.0)
                    })
                    .unzip()
            },
        );
        Ok(ObjectModel { vertices, faces, bvh, normals, areas })
    }

    /// The hierarchy of the triangles.
    pub(crate) fn bvh(&self) -> &FaceBvh {
        &self.bvh
    }

    /// The f32 corners of face `f` (the vertices the hierarchy holds).
    pub fn triangle(&self, f: u32) -> [PPoint; 3] {
        self.faces[f as usize].map(|i| self.vertices[i as usize])
    }

    /// Bounds of the f32 vertices: `(lo, hi)`.
    pub fn bounds(&self) -> (PPoint, PPoint) {
        let (lo, hi) = self.bvh.bounds().unwrap_or_default(); // never empty: see `new`
        (PPoint::from(lo), PPoint::from(hi))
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
        let (face, toi) = self.bvh.cast(&ray, max_dist as f32)?;
        let distance = toi as f64;
        let point = origin + dir * distance;
        Some(Hit { distance, point, face, normal: self.normals[face as usize] })
    }

    /// Every surface hit of the ray `origin + t·dir`, `min <= t < max_dist` (`dir` unit),
    /// nearest first, to `each`, from one traversal of the hierarchy (a walk of nearest hits
    /// descends from the root once per hit, and was slower). A ray through an edge or a
    /// vertex meets the faces there once: hits within `1e-6 max_dist` of the one before are
    /// dropped, and of hits at one distance the lowest face is kept.
    pub fn hits(
        &self,
        origin: &Point3,
        dir: &Vec3,
        min: f64,
        max_dist: f64,
        mut each: impl FnMut(Hit),
    ) {
        let ray = Ray::new(to_parry_point(origin), to_parry_vec(dir));
        let same = 1e-6 * max_dist;
        RAW_HITS.with_borrow_mut(|raw| {
            raw.clear();
            self.bvh.cast_all(&ray, min as f32, max_dist as f32, raw);
            raw.sort_unstable_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
            let mut last = f64::NEG_INFINITY;
            for &(face, toi) in raw.iter() {
                let distance = toi as f64;
                if distance <= last + same {
                    continue;
                }
                last = distance;
                let point = origin + dir * distance;
                each(Hit { distance, point, face, normal: self.normals[face as usize] });
            }
        });
    }

    /// The point of the surface at barycentric coordinates `(u, v)` of face `f`.
    pub fn surface_point(&self, f: u32, u: f64, v: f64) -> Point3 {
        let [a, b, c] = self.triangle(f).map(|p| from_parry_point(&p));
        a + (b - a) * u + (c - a) * v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::cuboid;

    #[test]
    fn hits_are_every_crossing_once_nearest_first() {
        // Through the middle of two faces, each split in two triangles along a diagonal the
        // line crosses: each face is met once, the near one first.
        let m = ObjectModel::new(&cuboid(0.02, 0.02, 0.02)).unwrap();
        let mut hits = Vec::new();
        m.hits(&Point3::new(-0.05, 0.0, 0.0), &Vec3::x(), 0.0, 1.0, |h| hits.push(h));
        let got: Vec<(f64, f64)> = hits.iter().map(|h| (h.distance, h.normal.x)).collect();
        assert_eq!(got.len(), 2, "{got:?}");
        assert!((got[0].0 - 0.04).abs() < 1e-6 && got[0].1 == -1.0, "{got:?}");
        assert!((got[1].0 - 0.06).abs() < 1e-6 && got[1].1 == 1.0, "{got:?}");
        // Within `[min, max)` only: from just past the near face, short of the far one.
        hits.clear();
        m.hits(&Point3::new(-0.01, 0.0, 0.0), &Vec3::x(), 1e-6, 0.019, |h| hits.push(h));
        assert!(hits.is_empty(), "{hits:?}");
    }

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
