//! The one error type of mesh loading ([`MeshError`]), with where in the input each problem
//! was found ([`Location`]).
//!
//! Every class of bad input of DESIGN §7 has its own variant carrying the offending values,
//! so callers can map them to a 4xx response with a precise message. Numbers are written
//! with [`Num`] (never 300 digits) and echoed input is cut to 40 characters.

use std::fmt;

use super::load::{Declared, MeshFormat};
use crate::display::Num;

/// Where in the input a problem was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Location {
    /// A 1-based line of a text file (OBJ, ASCII STL).
    Line(usize),
    /// A 0-based facet record of a binary STL file.
    Facet(usize),
    /// A 0-based vertex of an in-memory mesh ([`from_triangles`](super::from_triangles)).
    Vertex(usize),
    /// A 0-based face of an in-memory mesh ([`from_triangles`](super::from_triangles)).
    Face(usize),
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Line(n) => write!(f, "line {n}"),
            Location::Facet(n) => write!(f, "facet {n}"),
            Location::Vertex(n) => write!(f, "vertex {n}"),
            Location::Face(n) => write!(f, "face {n}"),
        }
    }
}

/// Which index of an OBJ face corner (`v/vt/vn`) a problem is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IndexKind {
    /// The position index `v`.
    Vertex,
    /// The texture-coordinate index `vt`.
    Texture,
    /// The normal index `vn`.
    Normal,
}

impl fmt::Display for IndexKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            IndexKind::Vertex => "vertex",
            IndexKind::Texture => "texture-coordinate",
            IndexKind::Normal => "normal",
        })
    }
}

/// A mesh was refused. Each variant is one class of bad input and names the problem.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    /// The input is larger than [`Limits::max_bytes`](super::Limits).
    #[error("the file is {bytes} bytes, more than the limit of {limit} bytes")]
    TooLarge {
        /// Size of the input.
        bytes: usize,
        /// The limit.
        limit: usize,
    },
    /// More vertex records than [`Limits::max_vertices`](super::Limits).
    #[error("{at}: more than {limit} vertices")]
    TooManyVertices {
        /// Where the limit was crossed.
        at: Location,
        /// The limit.
        limit: usize,
    },
    /// More triangles (after fan triangulation) than [`Limits::max_faces`](super::Limits).
    #[error("{at}: more than {limit} triangles")]
    TooManyFaces {
        /// Where the limit was crossed.
        at: Location,
        /// The limit.
        limit: usize,
    },
    /// Nothing but whitespace and comments.
    #[error("the file is empty")]
    Empty,
    /// The input is not valid UTF-8 text (and not a binary STL).
    #[error("line {line}: invalid UTF-8 at byte offset {offset}; not a text mesh file")]
    NotUtf8 {
        /// 1-based line of the first invalid byte.
        line: usize,
        /// Byte offset of the first invalid byte.
        offset: usize,
    },
    /// A control byte (NUL, ESC...) in a text file: binary garbage.
    #[error("line {line}: control byte 0x{byte:02x} in a text file; binary data?")]
    BinaryGarbage {
        /// 1-based line of the byte.
        line: usize,
        /// The byte.
        byte: u8,
    },
    /// Text without a single recognisable OBJ or STL statement.
    #[error("unknown format: {at}: `{keyword}` is not an OBJ or STL statement")]
    UnknownFormat {
        /// The first unrecognised statement.
        at: Location,
        /// Its keyword (truncated).
        keyword: String,
    },
    /// Vertices but no faces.
    #[error("the file has no faces ({vertices} vertices)")]
    NoFaces {
        /// Vertex records read.
        vertices: usize,
    },
    /// A token that should be a number is not one.
    #[error("{at}: `{text}` is not a number")]
    MalformedNumber {
        /// Where.
        at: Location,
        /// The token (truncated).
        text: String,
    },
    /// A vertex record with fewer than three coordinates.
    #[error("{at}: a vertex needs 3 coordinates, found {found}")]
    TooFewCoordinates {
        /// Where.
        at: Location,
        /// Coordinates found.
        found: usize,
    },
    /// A NaN or infinite coordinate (also a literal that overflows `f64`, like `1e999`).
    #[error("{at}: coordinate {} is not finite", Num(*.value))]
    NonFiniteCoordinate {
        /// Where.
        at: Location,
        /// The value as read.
        value: f64,
    },
    /// A coordinate beyond [`Limits::max_abs_coordinate`](super::Limits) after unit scaling.
    #[error("{at}: coordinate {} m is beyond the limit of +-{} m", Num(*.value), Num(*.limit))]
    CoordinateOutOfRange {
        /// Where.
        at: Location,
        /// The coordinate in metres.
        value: f64,
        /// The limit in metres.
        limit: f64,
    },
    /// A face corner that is not `v`, `v/vt`, `v//vn` or `v/vt/vn` with integer indices.
    #[error("{at}: `{text}` is not a face corner (v, v/vt, v//vn or v/vt/vn)")]
    MalformedIndex {
        /// Where.
        at: Location,
        /// The token (truncated).
        text: String,
    },
    /// Index 0 (OBJ indices start at 1; negative ones count back from the last).
    #[error("{at}: {kind} index 0 is invalid (indices start at 1)")]
    ZeroIndex {
        /// Where.
        at: Location,
        /// Which index.
        kind: IndexKind,
    },
    /// An index that does not fit any integer type we accept.
    #[error("{at}: {kind} index `{text}` overflows")]
    IndexOverflow {
        /// Where.
        at: Location,
        /// Which index.
        kind: IndexKind,
        /// The token (truncated).
        text: String,
    },
    /// An index beyond the records it refers to (after resolving relative indices).
    #[error("{at}: {kind} index {index} is out of range ({count} defined)")]
    IndexOutOfRange {
        /// Where.
        at: Location,
        /// Which index.
        kind: IndexKind,
        /// The index as written in the file (1-based or negative), or 0-based in memory.
        index: i64,
        /// How many records of that kind exist.
        count: usize,
    },
    /// A face with fewer than three corners.
    #[error("{at}: a face needs at least 3 vertices, found {found}")]
    FaceTooFewVertices {
        /// Where.
        at: Location,
        /// Corners found.
        found: usize,
    },
    /// Every face had repeated vertices or zero area.
    #[error("all {faces} faces are degenerate (repeated vertices or zero area)")]
    AllFacesDegenerate {
        /// Triangles read.
        faces: usize,
    },
    /// A binary STL whose size does not match its facet count.
    #[error("binary STL of {bytes} bytes: {}", stl_declared(.declared))]
    StlSize {
        /// Size of the input.
        bytes: usize,
        /// Facet count from the header (`None` when the file is shorter than the header).
        declared: Option<u32>,
    },
    /// An ASCII STL that breaks the `facet / outer loop / vertex / endloop / endfacet` nesting.
    #[error("{at}: {detail}")]
    StlSyntax {
        /// Where.
        at: Location,
        /// What was wrong.
        detail: String,
    },
    /// The caller declared one format (a file extension, an upload's `format`) and the
    /// content is another.
    #[error("declared {declared}, but the content is {}", found_words(.found))]
    FormatMismatch {
        /// What the caller said the file is.
        declared: Declared,
        /// What the bytes are.
        found: MeshFormat,
    },
    /// A bug: loading panicked. The panic was caught; the input is refused.
    #[error("internal error while loading the mesh: {detail}")]
    Internal {
        /// The panic message.
        detail: String,
    },
}

/// The second half of the [`MeshError::StlSize`] message.
fn stl_declared(declared: &Option<u32>) -> String {
    match declared {
        Some(n) => format!(
            "its header declares {n} facets, which take {} bytes (a truncated or padded file, \
             or not a mesh)",
            84 + 50 * *n as u64
        ),
        None => "shorter than the 84-byte header".to_string(),
    }
}

/// What the content of a [`MeshError::FormatMismatch`] is, in words.
fn found_words(found: &MeshFormat) -> &'static str {
    match found {
        MeshFormat::Obj => "text that is not an STL (an OBJ file?)",
        MeshFormat::StlBinary => "a binary STL, not an OBJ file",
        MeshFormat::StlAscii => "an ASCII STL, not an OBJ file",
    }
}

/// Longest excerpt of offending input copied into an error.
const EXCERPT_CHARS: usize = 40;

/// A short copy of `text` for an error message (at most 40 characters, `...` appended).
pub(crate) fn excerpt(text: &str) -> String {
    crate::display::excerpt(text, EXCERPT_CHARS)
}
