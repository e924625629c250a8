//! Triangle meshes: the canonical mesh type, loading (OBJ, STL), repair and validation.
//!
//! Layout:
//! - `types` (this file): [`Mesh`], [`MeshReport`], [`MeshHash`], [`Units`], [`Limits`].
//! - `load`: [`load`](fn@load), [`from_triangles`], [`LoadOptions`], [`MeshFormat`],
//!   [`LoadedMesh`], [`Declared`] (a format claim checked against the bytes), [`HintStyle`];
//!   the panic boundary and the repair path.
//! - `error`: [`MeshError`] (one variant per class of bad input), [`Location`], [`IndexKind`].
//! - `text`, `parse_obj`, `parse_stl`, `raw`: readers producing a raw triangle list.
//! - `weld`: welding, degenerate faces, renumbering by first use.
//! - `topology`: edge counts and components; `orient` (with `patches` and `containment`):
//!   winding.
//! - `hash`: [`Mesh::hash`], [`MeshHash`] text form; `write_obj`: [`Mesh::to_obj`].

use serde::{Deserialize, Serialize};

mod containment;
mod error;
mod hash;
mod load;
mod number;
mod orient;
#[cfg(test)]
mod orient_oracle;
mod parse_obj;
mod parse_stl;
mod patches;
mod raw;
#[cfg(test)]
mod test_soup;
mod text;
mod topology;
mod weld;
mod write_obj;

pub use error::{IndexKind, Location, MeshError};
pub use hash::{MESH_HASH_DOMAIN, MeshHashParseError};
pub use load::{
    Declared, HintStyle, LoadOptions, LoadStep, LoadedMesh, MAX_PLAUSIBLE_DIAGONAL,
    MIN_PLAUSIBLE_DIAGONAL, MeshFormat, detect_format, from_triangles, load, load_observed,
};

use crate::math::{Point3, Vec3};

/// A welded, consistently wound (outward where closed) triangle mesh in metres.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    /// Unique vertex positions.
    pub vertices: Vec<Point3>,
    /// Triangles as indices into `vertices`, counter-clockwise seen from outside.
    pub faces: Vec<[u32; 3]>,
}

impl Mesh {
    /// The three corner positions of face `f`.
    #[inline]
    pub fn triangle(&self, f: usize) -> [Point3; 3] {
        let [a, b, c] = self.faces[f];
        [self.vertices[a as usize], self.vertices[b as usize], self.vertices[c as usize]]
    }

    /// Unnormalised normal (twice the area) of face `f`.
    #[inline]
    pub fn face_cross(&self, f: usize) -> Vec3 {
        let [a, b, c] = self.triangle(f);
        (b - a).cross(&(c - a))
    }

    /// Axis-aligned bounds `(min, max)`; `None` for a mesh without vertices.
    pub fn bounds(&self) -> Option<(Point3, Point3)> {
        let first = *self.vertices.first()?;
        let mut lo = first;
        let mut hi = first;
        for v in &self.vertices {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
        Some((lo, hi))
    }
}

/// BLAKE3 hash of the canonical mesh (see `hash.rs`). Displays as 64 lowercase hex digits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct MeshHash(pub [u8; 32]);

/// Length unit of the coordinates in an input file; the mesh is scaled to metres.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Units {
    /// Metres (no scaling).
    #[default]
    M,
    /// Centimetres (x 0.01).
    Cm,
    /// Millimetres (x 0.001).
    Mm,
}

impl Units {
    /// The unit's symbol (`m`, `cm`, `mm`), as the `units` setting spells it.
    pub fn name(self) -> &'static str {
        match self {
            Units::M => "m",
            Units::Cm => "cm",
            Units::Mm => "mm",
        }
    }

    /// Factor that converts a coordinate in these units to metres.
    pub fn to_metres(self) -> f64 {
        match self {
            Units::M => 1.0,
            Units::Cm => 0.01,
            Units::Mm => 0.001,
        }
    }
}

/// Explicit input limits. Inputs beyond them are refused with a typed error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Largest accepted file, in bytes (default 64 MiB).
    pub max_bytes: usize,
    /// Largest accepted number of triangles after fan triangulation (default 500,000).
    pub max_faces: usize,
    /// Largest accepted number of vertex records in the file (default 1,500,000).
    pub max_vertices: usize,
    /// Largest accepted absolute coordinate after unit scaling, in metres (default 1e3).
    pub max_abs_coordinate: f64_bits::F64,
}

/// `f64` wrapper so [`Limits`] can stay `Eq` (limits are compared in tests).
pub mod f64_bits {
    /// An `f64` compared by bit pattern.
    #[derive(Debug, Clone, Copy)]
    pub struct F64(pub f64);
    impl PartialEq for F64 {
        fn eq(&self, o: &Self) -> bool {
            self.0.to_bits() == o.0.to_bits()
        }
    }
    impl Eq for F64 {}
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_bytes: 64 << 20,
            max_faces: 500_000,
            max_vertices: 1_500_000,
            max_abs_coordinate: f64_bits::F64(1e3),
        }
    }
}

/// What the loader found and repaired. Warnings are user-facing sentences.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshReport {
    /// Every edge is shared by exactly two faces (watertight, manifold) and the winding is
    /// consistent (orientable), after degenerate faces were dropped.
    pub closed: bool,
    /// Edges used by exactly one face.
    pub boundary_edges: usize,
    /// Edges used by more than two faces.
    pub non_manifold_edges: usize,
    /// Connected components (by shared vertices).
    pub components: usize,
    /// Vertex records removed by welding identical positions.
    pub welded_vertices: usize,
    /// Faces dropped because they had fewer than 3 distinct vertices or zero area.
    pub dropped_faces: usize,
    /// Faces whose winding disagreed with the majority of their piece (faces connected
    /// through manifold edges) and was flipped to agree with their neighbours. A whole-piece
    /// inside-out flip is not counted here.
    pub reoriented_faces: usize,
    /// The whole mesh (or at least one piece of it) was wound inward by majority (negative
    /// signed volume) and was flipped.
    pub flipped_inside_out: bool,
    /// Human-readable warnings (open mesh, non-manifold edges, several components...).
    pub warnings: Vec<String>,
}
