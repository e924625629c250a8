//! The parsers' common output: a raw triangle list (not yet welded), built through
//! [`RawBuilder`], which scales to metres and enforces the coordinate and count limits as
//! records arrive, so every refusal names the line (or facet) it came from.

use super::Limits;
use super::error::{Location, MeshError};
use crate::math::Point3;

/// Vertex positions (metres) and triangles straight from a file or a caller.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct RawMesh {
    /// Positions in metres, in record order, `-0.0` normalised to `0.0`.
    pub(crate) positions: Vec<Point3>,
    /// Triangles (fan-triangulated polygons) indexing `positions`.
    pub(crate) triangles: Vec<[u32; 3]>,
    /// User-facing notes from parsing (ignored statements...).
    pub(crate) warnings: Vec<String>,
}

/// Accumulates a [`RawMesh`] while checking [`Limits`].
#[derive(Debug)]
pub(crate) struct RawBuilder {
    scale: f64,
    limits: Limits,
    raw: RawMesh,
}

impl RawBuilder {
    /// A builder scaling coordinates by `scale` (to metres) under `limits`.
    pub(crate) fn new(scale: f64, limits: Limits) -> RawBuilder {
        RawBuilder { scale, limits, raw: RawMesh::default() }
    }

    /// [`RawBuilder::new`] with room for `vertices` and `triangles` before any move.
    pub(crate) fn with_capacity(
        scale: f64,
        limits: Limits,
        vertices: usize,
        triangles: usize,
    ) -> RawBuilder {
        let raw = RawMesh {
            positions: Vec::with_capacity(vertices.min(limits.max_vertices)),
            triangles: Vec::with_capacity(triangles.min(limits.max_faces)),
            warnings: Vec::new(),
        };
        RawBuilder { scale, limits, raw }
    }

    /// Room for `vertices` and `triangles` in all (those so far included) before any move.
    pub(crate) fn reserve(&mut self, vertices: usize, triangles: usize) {
        let raw = &mut self.raw;
        raw.positions.reserve(vertices.saturating_sub(raw.positions.len()));
        raw.triangles.reserve(triangles.saturating_sub(raw.triangles.len()));
    }

    /// Vertex records so far.
    pub(crate) fn vertex_count(&self) -> usize {
        self.raw.positions.len()
    }

    /// Triangles so far.
    pub(crate) fn triangle_count(&self) -> usize {
        self.raw.triangles.len()
    }

    /// Adds a warning sentence.
    pub(crate) fn warn(&mut self, w: String) {
        self.raw.warnings.push(w);
    }

    /// Adds one vertex given in file units.
    pub(crate) fn push_vertex(&mut self, xyz: [f64; 3], at: Location) -> Result<(), MeshError> {
        // Indices are u32: never more vertices than that, whatever the limit says.
        let limit = self.limits.max_vertices.min(u32::MAX as usize - 1);
        if self.raw.positions.len() >= limit {
            return Err(MeshError::TooManyVertices { at, limit });
        }
        let p = scale_coordinates(xyz, self.scale, &self.limits, at)?;
        self.raw.positions.push(p);
        Ok(())
    }

    /// Adds a polygon (already-resolved 0-based corners), fan-triangulated from its first
    /// corner. Index range is the caller's business.
    pub(crate) fn push_polygon(&mut self, corners: &[u32], at: Location) -> Result<(), MeshError> {
        if corners.len() < 3 {
            return Err(MeshError::FaceTooFewVertices { at, found: corners.len() });
        }
        let added = corners.len() - 2;
        if self.raw.triangles.len().saturating_add(added) > self.limits.max_faces {
            return Err(MeshError::TooManyFaces { at, limit: self.limits.max_faces });
        }
        let c0 = corners[0];
        for w in corners[1..].windows(2) {
            self.raw.triangles.push([c0, w[0], w[1]]);
        }
        Ok(())
    }

    /// Appends a mesh read after this one (its indices already refer to the joined
    /// vertices).
    pub(crate) fn append(&mut self, next: RawMesh) {
        self.raw.positions.extend(next.positions);
        self.raw.triangles.extend(next.triangles);
        self.raw.warnings.extend(next.warnings);
    }

    /// The mesh read so far.
    pub(crate) fn finish(self) -> RawMesh {
        self.raw
    }
}

/// Checks a coordinate triple (finite, within the limit after scaling) and returns it in
/// metres with `-0.0` turned into `0.0` (so welding by bit pattern merges them).
pub(crate) fn scale_coordinates(
    xyz: [f64; 3],
    scale: f64,
    limits: &Limits,
    at: Location,
) -> Result<Point3, MeshError> {
    let max = limits.max_abs_coordinate.0;
    let mut out = [0.0; 3];
    for (o, &v) in out.iter_mut().zip(&xyz) {
        if !v.is_finite() {
            return Err(MeshError::NonFiniteCoordinate { at, value: v });
        }
        let s = v * scale;
        if s.is_nan() || max.is_nan() || s.abs() > max {
            return Err(MeshError::CoordinateOutOfRange { at, value: s, limit: max });
        }
        *o = s + 0.0; // -0.0 + 0.0 == +0.0
    }
    Ok(Point3::new(out[0], out[1], out[2]))
}
