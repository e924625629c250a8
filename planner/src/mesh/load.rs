//! The loading entry points: [`load`] (bytes of an OBJ or STL file) and [`from_triangles`]
//! (an in-memory triangle list), both behind a panic boundary and both ending in the same
//! repair path: weld bit-identical vertices, drop degenerate faces, make the winding
//! consistent and outward, renumber vertices by first use, and report what was found.

use serde::{Deserialize, Serialize};

use super::error::{IndexKind, Location, MeshError};
use super::orient::orient;
use super::parse_obj::parse_obj;
use super::parse_stl::{binary_stl_facets, parse_stl_ascii, parse_stl_binary};
use super::raw::{RawMesh, scale_coordinates};
use super::text::as_text;
use super::topology::{edge_stats, vertex_components};
use super::weld::{drop_degenerate, renumber_by_first_use, weld};
use super::{Limits, Mesh, MeshReport, Units};
use crate::math::Point3;

/// A mesh file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MeshFormat {
    /// Wavefront OBJ (text).
    Obj,
    /// Binary STL.
    StlBinary,
    /// ASCII STL.
    StlAscii,
}

/// What a caller says a file is (its extension, an upload's `format`), before looking at
/// the bytes: [`Declared::resolve`] checks the claim against the content.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Declared {
    /// Wavefront OBJ.
    Obj,
    /// STL, binary or ASCII.
    Stl,
}

impl std::fmt::Display for Declared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Declared::Obj => "OBJ",
            Declared::Stl => "STL",
        })
    }
}

impl Declared {
    /// What a file name's extension declares: `.obj` is OBJ and `.stl` STL (in any case);
    /// `None` for another extension or none (detect the format from the bytes).
    pub fn from_extension(path: &std::path::Path) -> Option<Declared> {
        let ext = path.extension()?.to_str()?;
        if ext.eq_ignore_ascii_case("obj") {
            Some(Declared::Obj)
        } else if ext.eq_ignore_ascii_case("stl") {
            Some(Declared::Stl)
        } else {
            None
        }
    }

    /// The format to read `bytes` with, or [`MeshError::FormatMismatch`] when the content
    /// is plainly another format (a binary STL of the right size or an ASCII STL declared
    /// OBJ; text that is not an ASCII STL declared STL). Binary content declared STL is read
    /// as a binary STL, so a wrong size is reported as such.
    pub fn resolve(self, bytes: &[u8]) -> Result<MeshFormat, MeshError> {
        self.resolve_checked(bytes).map(|(format, _)| format)
    }

    /// [`Declared::resolve`], with the text check it made on the way ([`detect`]).
    fn resolve_checked(self, bytes: &[u8]) -> Result<(MeshFormat, TextCheck<'_>), MeshError> {
        let (found, text) = detect(bytes);
        // Detection found OBJ: the bytes are text, or too short for it to have checked.
        let binary = || text.as_ref().map_or_else(|| is_binary(bytes), Result::is_err);
        match (self, found) {
            (Declared::Obj, MeshFormat::Obj) => Ok((MeshFormat::Obj, text)),
            (Declared::Stl, MeshFormat::StlBinary | MeshFormat::StlAscii) => Ok((found, text)),
            (Declared::Stl, MeshFormat::Obj) if binary() => Ok((MeshFormat::StlBinary, text)),
            (declared, found) => Err(MeshError::FormatMismatch { declared, found }),
        }
    }
}

/// How warnings name the units setting, after the surface the mesh came through.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HintStyle {
    /// The command line (and the zenoh surface it uses): `--units mm`.
    #[default]
    Flags,
    /// The HTTP API: the upload's `?units=mm`.
    Query,
    /// The Python package: the keyword argument `units="mm"`.
    Keyword,
}

impl HintStyle {
    /// How to set `units` on this surface.
    fn units(self, units: Units) -> String {
        match self {
            HintStyle::Flags => format!("--units {}", units.name()),
            HintStyle::Query => format!("?units={}", units.name()),
            HintStyle::Keyword => format!("units=\"{}\"", units.name()),
        }
    }
}

/// How to read a mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LoadOptions {
    /// The file format; when `None`, the declared one checked against the content, or
    /// detected with [`detect_format`].
    pub format: Option<MeshFormat>,
    /// The format the file's name declares, checked against the content as
    /// [`Declared::resolve`] does (in the same pass as the loader's own text check); used
    /// when `format` is `None`.
    pub declared: Option<Declared>,
    /// Units of the file's coordinates (the mesh is scaled to metres).
    pub units: Units,
    /// Input limits.
    pub limits: Limits,
    /// How warnings name settings (`--units` on the command line, `?units=` over HTTP).
    pub hints: HintStyle,
}

/// A loaded, repaired mesh and what was found and fixed on the way.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedMesh {
    /// The canonical mesh (metres, welded, wound outward, vertices in order of first use).
    pub mesh: Mesh,
    /// Findings, repairs and warnings.
    pub report: MeshReport,
}

/// A bounding-box diagonal below this (metres) draws a scale warning.
pub const MIN_PLAUSIBLE_DIAGONAL: f64 = 1e-3;
/// A bounding-box diagonal above this (metres) draws a scale warning.
pub const MAX_PLAUSIBLE_DIAGONAL: f64 = 10.0;

/// Guesses the format: binary STL when the size is exactly `84 + 50 n` for the facet count
/// `n` in its header; ASCII STL when the text starts with `solid` and contains `facet`;
/// binary STL too when the content is not text and at least a header long (so a binary
/// STL whose size disagrees with its facet count is reported as such); otherwise OBJ.
pub fn detect_format(bytes: &[u8]) -> MeshFormat {
    detect(bytes).0
}

/// The text check ([`as_text`]) of a file, when it was made.
type TextCheck<'a> = Option<Result<&'a str, MeshError>>;

/// [`detect_format`], with the text check it made on the way (when it made one), so that
/// the text readers need not make it again.
fn detect(bytes: &[u8]) -> (MeshFormat, TextCheck<'_>) {
    if binary_stl_facets(bytes).is_some() {
        return (MeshFormat::StlBinary, None);
    }
    // Not text (invalid UTF-8 or control bytes) and at least a header long: binary STL.
    let text = (bytes.len() >= super::parse_stl::STL_HEADER).then(|| as_text(bytes));
    if let Some(Err(_)) = text {
        return (MeshFormat::StlBinary, text);
    }
    let body = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let start = body.iter().position(|b| !b.is_ascii_whitespace()).unwrap_or(body.len());
    let head = &body[start..];
    let solid = head.starts_with(b"solid") && head.get(5).is_none_or(|b| b.is_ascii_whitespace());
    if solid && head.windows(5).any(|w| w == b"facet") {
        (MeshFormat::StlAscii, text)
    } else {
        (MeshFormat::Obj, text)
    }
}

/// Whether `bytes` is not text (invalid UTF-8 or control bytes), as the text readers judge.
fn is_binary(bytes: &[u8]) -> bool {
    as_text(bytes).is_err()
}

/// A step of [`load_observed`], reported as it finishes (for profiles: the planner reads
/// no clock, the caller may).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoadStep {
    /// The file read into vertex records and triangles (text check, tokens, numbers).
    Parse,
    /// Bit-identical vertices merged.
    Weld,
    /// Degenerate faces dropped.
    Degenerate,
    /// Edge counts and manifold face pairs (and, beside them, connected components counted).
    Topology,
    /// Consistent, outward winding.
    Orient,
    /// Vertices renumbered by first use.
    Renumber,
    /// The report written.
    Report,
}

/// Reads, validates and repairs a mesh file. Never panics: a panic inside is caught and
/// returned as [`MeshError::Internal`].
pub fn load(bytes: &[u8], opts: &LoadOptions) -> Result<LoadedMesh, MeshError> {
    load_observed(bytes, opts, |_| {})
}

/// [`load`], calling `on_step` after each [`LoadStep`] (the output is the same).
pub fn load_observed(
    bytes: &[u8],
    opts: &LoadOptions,
    mut on_step: impl FnMut(LoadStep),
) -> Result<LoadedMesh, MeshError> {
    if bytes.len() > opts.limits.max_bytes {
        return Err(MeshError::TooLarge { bytes: bytes.len(), limit: opts.limits.max_bytes });
    }
    guarded(|| {
        let scale = opts.units.to_metres();
        let (format, checked) = match (opts.format, opts.declared) {
            (Some(format), _) => (format, None),
            (None, Some(declared)) => declared.resolve_checked(bytes)?,
            (None, None) => detect(bytes),
        };
        let text = || checked.unwrap_or_else(|| as_text(bytes));
        let raw = match format {
            MeshFormat::Obj => parse_obj(text()?, scale, opts.limits)?,
            MeshFormat::StlBinary => parse_stl_binary(bytes, scale, opts.limits)?,
            MeshFormat::StlAscii => parse_stl_ascii(text()?, scale, opts.limits)?,
        };
        on_step(LoadStep::Parse);
        repair(raw, opts, &mut on_step)
    })
}

/// Validates and repairs an in-memory triangle list (coordinates in `opts.units`) exactly as
/// [`load`] does a file. `opts.format` is ignored.
pub fn from_triangles(
    vertices: Vec<Point3>,
    faces: Vec<[u32; 3]>,
    opts: &LoadOptions,
) -> Result<LoadedMesh, MeshError> {
    guarded(|| {
        let limits = &opts.limits;
        // Indices are u32: never more vertices than that, whatever the limit says.
        let max_vertices = limits.max_vertices.min(u32::MAX as usize - 1);
        if vertices.len() > max_vertices {
            let at = Location::Vertex(max_vertices);
            return Err(MeshError::TooManyVertices { at, limit: max_vertices });
        }
        if faces.len() > limits.max_faces {
            let at = Location::Face(limits.max_faces);
            return Err(MeshError::TooManyFaces { at, limit: limits.max_faces });
        }
        let scale = opts.units.to_metres();
        let positions = vertices
            .iter()
            .enumerate()
            .map(|(i, p)| scale_coordinates([p.x, p.y, p.z], scale, limits, Location::Vertex(i)))
            .collect::<Result<Vec<_>, _>>()?;
        for (f, t) in faces.iter().enumerate() {
            if let Some(&i) = t.iter().find(|&&i| i as usize >= positions.len()) {
                return Err(MeshError::IndexOutOfRange {
                    at: Location::Face(f),
                    kind: IndexKind::Vertex,
                    index: i as i64,
                    count: positions.len(),
                });
            }
        }
        repair(RawMesh { positions, triangles: faces, warnings: Vec::new() }, opts, &mut |_| {})
    })
}

/// Runs `f`, turning a panic into [`MeshError::Internal`].
pub(crate) fn guarded<T>(f: impl FnOnce() -> Result<T, MeshError>) -> Result<T, MeshError> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let detail = if let Some(s) = payload.downcast_ref::<&str>() {
                (*s).to_string()
            } else if let Some(s) = payload.downcast_ref::<String>() {
                s.clone()
            } else {
                "panic".to_string()
            };
            Err(MeshError::Internal { detail })
        }
    }
}

/// The shared repair path (see the module doc).
fn repair(
    raw: RawMesh,
    opts: &LoadOptions,
    on_step: &mut dyn FnMut(LoadStep),
) -> Result<LoadedMesh, MeshError> {
    let input_faces = raw.triangles.len();
    if input_faces == 0 {
        return Err(MeshError::NoFaces { vertices: raw.positions.len() });
    }
    let records = raw.positions.len();
    let (welded, tris) = weld(&raw.positions, raw.triangles);
    drop(raw.positions);
    on_step(LoadStep::Weld);
    let (mut tris, dropped) = drop_degenerate(&welded, tris);
    if tris.is_empty() {
        return Err(MeshError::AllFacesDegenerate { faces: input_faces });
    }
    on_step(LoadStep::Degenerate);
    // Components by shared vertices do not change with winding or numbering: counted
    // beside the edge grouping, which is one serial pass.
    let (stats, components) =
        rayon::join(|| edge_stats(&tris), || vertex_components(welded.len(), &tris));
    on_step(LoadStep::Topology);
    let o = orient(&welded, &tris, &stats);
    on_step(LoadStep::Orient);
    for (t, &flip) in tris.iter_mut().zip(&o.flip) {
        if flip {
            t.swap(1, 2);
        }
    }
    let (vertices, faces) = renumber_by_first_use(&welded, tris);
    let mesh = Mesh { vertices, faces };
    on_step(LoadStep::Renumber);
    let closed = stats.boundary == 0 && stats.non_manifold == 0 && o.conflicts == 0;

    let mut warnings = raw.warnings;
    if dropped > 0 {
        warnings
            .push(format!("dropped {dropped} degenerate face(s) (repeated vertices or zero area)"));
    }
    let unused = welded.len() - mesh.vertices.len();
    if unused > 0 {
        warnings.push(format!("removed {unused} unused vertices"));
    }
    if stats.boundary > 0 {
        warnings.push(format!(
            "the mesh is open ({} boundary edges): it is not watertight, so its volume and \
             centre of mass are estimates",
            stats.boundary
        ));
    }
    if stats.non_manifold > 0 {
        warnings.push(format!(
            "{} non-manifold edge(s) (shared by more than two faces)",
            stats.non_manifold
        ));
    }
    if o.conflicts > 0 {
        warnings.push(format!(
            "{} edge(s) join faces whose winding cannot be made consistent (non-orientable)",
            o.conflicts
        ));
    }
    if components > 1 {
        warnings.push(format!("the mesh has {components} separate components"));
    }
    if o.reoriented > 0 {
        warnings.push(format!(
            "fixed inconsistent winding: {} face(s) flipped to agree with their neighbours",
            o.reoriented
        ));
    }
    if o.inside_out_patches > 0 {
        warnings.push(if o.patches == 1 {
            "fixed inward winding: the mesh was inside out (negative volume) and was flipped"
                .to_string()
        } else {
            format!(
                "fixed inward winding: {} of {} pieces were inside out and were flipped",
                o.inside_out_patches, o.patches
            )
        });
    }
    if o.cavities > 0 {
        warnings.push(format!("{} closed inner shell(s) kept as cavity walls", o.cavities));
    }
    if o.nesting_skipped {
        warnings.push("too many separate pieces to look for cavities: all wound outward".into());
    }
    warnings.extend(scale_warning(&mesh, opts.units, opts.hints));

    let report = MeshReport {
        closed,
        boundary_edges: stats.boundary,
        non_manifold_edges: stats.non_manifold,
        components,
        welded_vertices: records - welded.len(),
        dropped_faces: dropped,
        reoriented_faces: o.reoriented,
        flipped_inside_out: o.inside_out_patches > 0,
        warnings,
    };
    on_step(LoadStep::Report);
    Ok(LoadedMesh { mesh, report })
}

/// A warning when the bounding box is implausibly small or large for a graspable object.
/// It suggests the largest unit for a tiny mesh and the smallest for a huge one, never the
/// unit the file was read in (then there is nothing to suggest but checking the file), in
/// the words of the caller's surface (`hints`).
fn scale_warning(mesh: &Mesh, units: Units, hints: HintStyle) -> Option<String> {
    let (lo, hi) = mesh.bounds()?;
    let d = (hi - lo).norm();
    let (what, bound, better) = if d < MIN_PLAUSIBLE_DIAGONAL {
        ("tiny", "under 1 mm", Units::M)
    } else if d > MAX_PLAUSIBLE_DIAGONAL {
        ("huge", "over 10 m", Units::Mm)
    } else {
        return None;
    };
    let advice = if better == units {
        "check the file's scale".to_string()
    } else {
        format!("did you mean {}?", hints.units(better))
    };
    Some(format!(
        "the mesh is {what}: its bounding-box diagonal is {d:.3e} m ({bound}) with the file \
         read in {}; {advice}",
        units.name()
    ))
}

/// The `../shared` gate of the tests (one copy, shared with `planner/tests`).
#[cfg(test)]
#[path = "../../tests/support/shared.rs"]
mod shared;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_panic_boundary_turns_a_panic_into_an_error() {
        let r: Result<(), MeshError> = guarded(|| panic!("boom {}", 7));
        assert_eq!(r, Err(MeshError::Internal { detail: "boom 7".into() }));
        let r: Result<u8, MeshError> = guarded(|| Ok(3));
        assert_eq!(r, Ok(3));
    }

    /// The README's facts for the two meshes it calls open are about the file as is: with
    /// the repeated-index faces kept, they have non-manifold edges and 9 / 3 pieces
    /// connected through manifold edges (trimesh's face-adjacency components).
    #[test]
    fn readme_topology_of_the_files_as_is() {
        for (name, pieces, dropped) in [("dnaas_gearbox.obj", 9, 16), ("dnaas_mount1.obj", 3, 4)] {
            let Some(bytes) = shared::read_shared_mesh(name) else { return };
            let raw = parse_obj(as_text(&bytes).unwrap(), 1.0, Limits::default()).unwrap();
            let (welded, tris) = weld(&raw.positions, raw.triangles.clone());
            let stats = edge_stats(&tris);
            let o = orient(&welded, &tris, &stats);
            assert!(stats.non_manifold > 0 && stats.boundary == 0, "{name}: {stats:?}");
            assert_eq!(o.patches, pieces, "{name}");
            let (kept, n) = drop_degenerate(&welded, tris.clone());
            assert_eq!(n, dropped, "{name}");
            let after = edge_stats(&kept);
            assert_eq!((after.boundary, after.non_manifold), (0, 0), "{name}");
        }
    }

    #[test]
    fn detection() {
        assert_eq!(detect_format(b"solid x\n facet normal 0 0 1\n"), MeshFormat::StlAscii);
        assert_eq!(detect_format(b"  solid x\n"), MeshFormat::Obj);
        assert_eq!(detect_format(b"solidity facet"), MeshFormat::Obj);
        assert_eq!(detect_format(b"v 0 0 0\n"), MeshFormat::Obj);
        let mut bin = vec![b's'; 84 + 100];
        bin[80..84].copy_from_slice(&2u32.to_le_bytes());
        assert_eq!(detect_format(&bin), MeshFormat::StlBinary);
        // One byte short of its declared size it is still binary (the NULs of its count),
        // so the binary STL reader names the size mismatch.
        bin.pop();
        assert_eq!(detect_format(&bin), MeshFormat::StlBinary);
        // Text of any size, and binary shorter than a header, are OBJ (the text reader
        // names what is wrong).
        assert_eq!(detect_format(&[b's'; 183]), MeshFormat::Obj);
        assert_eq!(detect_format(&[0u8; 83]), MeshFormat::Obj);
    }

    /// A declared format handed to the loader gives what resolving it first, then loading
    /// with the resolved format, gives: the same mesh, or the same refusal.
    #[test]
    fn the_loader_resolves_a_declared_format_as_resolve_does() {
        let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
        let ascii = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n\
                     vertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
        let mut binary = vec![0u8; 84 + 50];
        binary[80..84].copy_from_slice(&1u32.to_le_bytes());
        for (k, v) in [1.0f32, 0.0, 0.0, 0.0, 1.0, 0.0].iter().enumerate() {
            let at = 84 + 12 + 12 + 4 * k;
            binary[at..at + 4].copy_from_slice(&v.to_le_bytes());
        }
        let mut garbage = tri.as_bytes().repeat(10);
        garbage[30] = 0;
        let inputs: [&[u8]; 6] =
            [tri.as_bytes(), ascii.as_bytes(), &binary, &garbage, b"v 0 0\x00", b"\xff\xfe"];
        for bytes in inputs {
            for declared in [Declared::Obj, Declared::Stl] {
                let via_resolve = declared.resolve(bytes).and_then(|format| {
                    load(bytes, &LoadOptions { format: Some(format), ..Default::default() })
                });
                let opts = LoadOptions { declared: Some(declared), ..Default::default() };
                assert_eq!(load(bytes, &opts), via_resolve, "{declared:?} {bytes:?}");
            }
        }
    }
}
