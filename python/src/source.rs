//! Where a mesh comes from: a file path, a file's bytes, or vertex and face arrays (sent by
//! the Python layer as little-endian float64 and int64 bytes), read as the CLI reads a file
//! (the same byte limit, the extension's format checked against the bytes).

use std::path::PathBuf;

use planner::math::Point3;
use planner::mesh::{Declared, LoadOptions, LoadedMesh, MeshError, from_triangles, load};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyTuple};

use crate::error::Failure;

/// A mesh to load.
pub(crate) enum Source {
    /// A file: OBJ or STL by its extension, else detected.
    Path(PathBuf),
    /// A file's bytes, with the format the caller declared (`obj`, `stl`) or none.
    Bytes(Vec<u8>, Option<Declared>),
    /// `(n, 3)` float64 vertices and `(m, 3)` int64 faces, row-major, little-endian.
    Arrays { vertices: Vec<u8>, faces: Vec<u8> },
}

impl Source {
    /// From the Python layer's tuple: `("path", path)`, `("bytes", data, "obj"|"stl"|None)`
    /// or `("arrays", vertex_bytes, face_bytes)`.
    pub(crate) fn extract(t: &Bound<'_, PyTuple>) -> PyResult<Source> {
        let kind: String = t.get_item(0)?.extract()?;
        match kind.as_str() {
            "path" => Ok(Source::Path(t.get_item(1)?.extract()?)),
            "bytes" => {
                let declared: Option<String> = t.get_item(2)?.extract()?;
                let declared = match declared.as_deref() {
                    None => None,
                    Some("obj") => Some(Declared::Obj),
                    Some("stl") => Some(Declared::Stl),
                    Some(other) => {
                        return Err(PyErr::from(Failure::bad_request(format!(
                            "format = {other:?}: expected \"obj\", \"stl\" or None"
                        ))));
                    }
                };
                Ok(Source::Bytes(bytes_at(t, 1)?, declared))
            }
            "arrays" => Ok(Source::Arrays { vertices: bytes_at(t, 1)?, faces: bytes_at(t, 2)? }),
            other => Err(PyTypeError::new_err(format!("unknown mesh source kind {other:?}"))),
        }
    }

    /// Reads and repairs the mesh.
    pub(crate) fn load(&self, opts: &LoadOptions) -> Result<LoadedMesh, Failure> {
        match self {
            Source::Path(path) => {
                let bytes = read_limited(path, opts.limits.max_bytes)?;
                let format = Declared::from_extension(path)
                    .map(|d| d.resolve(&bytes))
                    .transpose()
                    .map_err(|e| refused_file(path, e))?;
                load(&bytes, &LoadOptions { format, ..*opts }).map_err(|e| refused_file(path, e))
            }
            Source::Bytes(bytes, declared) => {
                let format =
                    declared.map(|d| d.resolve(bytes)).transpose().map_err(Failure::mesh)?;
                load(bytes, &LoadOptions { format, ..*opts }).map_err(Failure::mesh)
            }
            Source::Arrays { vertices, faces } => {
                let (vertices, faces) = arrays(vertices, faces)?;
                from_triangles(vertices, faces, opts).map_err(Failure::mesh)
            }
        }
    }
}

/// Item `i` of `t`, a `bytes` object, copied (the work runs without the GIL).
fn bytes_at(t: &Bound<'_, PyTuple>, i: usize) -> PyResult<Vec<u8>> {
    Ok(t.get_item(i)?.cast::<PyBytes>()?.as_bytes().to_vec())
}

fn refused_file(path: &std::path::Path, e: MeshError) -> Failure {
    Failure::mesh(format!("{} was refused: {e}", path.display()))
}

/// The file's bytes; a file over `limit` bytes is refused before it is read.
fn read_limited(path: &std::path::Path, limit: usize) -> Result<Vec<u8>, Failure> {
    let named = |e: std::io::Error| {
        Failure::Io(std::io::Error::new(e.kind(), format!("cannot read {}: {e}", path.display())))
    };
    let size = std::fs::metadata(path).map_err(named)?.len();
    if size > limit as u64 {
        return Err(refused_file(path, MeshError::TooLarge { bytes: size as usize, limit }));
    }
    std::fs::read(path).map_err(named)
}

/// Decodes the arrays' bytes; a face index outside `0..vertices` (negative ones too) is
/// refused naming the face and the index.
fn arrays(vertices: &[u8], faces: &[u8]) -> Result<(Vec<Point3>, Vec<[u32; 3]>), Failure> {
    let vertices: Vec<Point3> = vertices
        .chunks_exact(24)
        .map(|c| {
            let f = |i: usize| {
                let mut b = [0u8; 8];
                b.copy_from_slice(&c[8 * i..8 * i + 8]);
                f64::from_le_bytes(b)
            };
            Point3::new(f(0), f(1), f(2))
        })
        .collect();
    let n = vertices.len();
    let faces = faces
        .chunks_exact(24)
        .enumerate()
        .map(|(fi, c)| {
            let mut t = [0u32; 3];
            for (k, slot) in t.iter_mut().enumerate() {
                let mut b = [0u8; 8];
                b.copy_from_slice(&c[8 * k..8 * k + 8]);
                let v = i64::from_le_bytes(b);
                *slot = u32::try_from(v).ok().filter(|&v| (v as usize) < n).ok_or_else(|| {
                    Failure::mesh(format!(
                        "faces[{fi}] has vertex index {v}: expected 0 to {} ({n} vertices)",
                        n as i64 - 1
                    ))
                })?;
            }
            Ok(t)
        })
        .collect::<Result<Vec<_>, Failure>>()?;
    Ok((vertices, faces))
}
