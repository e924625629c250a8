//! STL readers: binary (80-byte header, `u32` facet count, 50 bytes per facet, `f32`
//! coordinates) and ASCII (`solid / facet / outer loop / vertex / endloop / endfacet /
//! endsolid`). Facet normals and attribute bytes are ignored; every facet's corners become
//! new vertices (welding happens later).

use super::Limits;
use super::error::{Location, MeshError, excerpt};
use super::parse_obj::parse_number;
use super::raw::{RawBuilder, RawMesh};
use super::text::tokens;

/// Size of the binary STL header plus the facet count.
pub(crate) const STL_HEADER: usize = 84;
/// Size of one binary STL facet record.
pub(crate) const STL_FACET: usize = 50;

/// The facet count a binary STL header declares, when `bytes` has exactly the size that
/// count implies.
pub(crate) fn binary_stl_facets(bytes: &[u8]) -> Option<u32> {
    let n = u32::from_le_bytes(bytes.get(80..STL_HEADER)?.try_into().ok()?);
    let expected = STL_HEADER as u64 + STL_FACET as u64 * n as u64;
    (bytes.len() as u64 == expected).then_some(n)
}

/// Parses a binary STL (its size must match its header).
pub(crate) fn parse_stl_binary(
    bytes: &[u8],
    scale: f64,
    limits: Limits,
) -> Result<RawMesh, MeshError> {
    let declared =
        bytes.get(80..STL_HEADER).and_then(|h| h.try_into().ok()).map(u32::from_le_bytes);
    let n = binary_stl_facets(bytes).ok_or(MeshError::StlSize { bytes: bytes.len(), declared })?;
    let n = n as usize;
    if n == 0 {
        return Err(MeshError::NoFaces { vertices: 0 });
    }
    if n > limits.max_faces {
        return Err(MeshError::TooManyFaces {
            at: Location::Facet(limits.max_faces),
            limit: limits.max_faces,
        });
    }
    let mut b = RawBuilder::new(scale, limits);
    for (i, rec) in bytes[STL_HEADER..].chunks_exact(STL_FACET).enumerate() {
        let at = Location::Facet(i);
        let first = b.vertex_count() as u32; // <= 3 * max_faces, checked by push_vertex
        for k in 0..3 {
            let mut xyz = [0.0; 3];
            for (j, c) in xyz.iter_mut().enumerate() {
                let o = 12 + 12 * k + 4 * j;
                let raw = [rec[o], rec[o + 1], rec[o + 2], rec[o + 3]];
                *c = f32::from_le_bytes(raw) as f64;
            }
            b.push_vertex(xyz, at)?;
        }
        b.push_polygon(&[first, first + 1, first + 2], at)?;
    }
    Ok(b.finish())
}

/// Where the ASCII reader is in the facet grammar.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Outside,
    InFacet,
    InLoop,
    LoopDone,
}

/// Parses an ASCII STL.
pub(crate) fn parse_stl_ascii(
    text: &str,
    scale: f64,
    limits: Limits,
) -> Result<RawMesh, MeshError> {
    let mut b = RawBuilder::new(scale, limits);
    let mut state = State::Outside;
    let mut corners: Vec<u32> = Vec::with_capacity(3);
    let mut statements = 0usize;
    let mut last_line = 0usize;
    for (i, line) in text.split('\n').enumerate() {
        let at = Location::Line(i + 1);
        last_line = i + 1;
        let mut toks = tokens(line);
        let Some(keyword) = toks.next() else { continue };
        statements += 1;
        let syntax = |detail: String| MeshError::StlSyntax { at, detail };
        state = match (keyword, state) {
            ("solid" | "endsolid", State::Outside) => State::Outside,
            ("facet", State::Outside) => State::InFacet,
            ("outer", State::InFacet) => {
                if toks.next() != Some("loop") {
                    return Err(syntax("expected `outer loop`".into()));
                }
                corners.clear();
                State::InLoop
            }
            ("vertex", State::InLoop) => {
                let mut xyz = [0.0; 3];
                let mut found = 0usize;
                for t in toks {
                    let v = parse_number(t, at)?;
                    if found < 3 {
                        xyz[found] = v;
                    }
                    found += 1;
                }
                if found != 3 {
                    return Err(MeshError::TooFewCoordinates { at, found });
                }
                corners.push(b.vertex_count() as u32); // <= max_vertices
                b.push_vertex(xyz, at)?;
                State::InLoop
            }
            ("endloop", State::InLoop) => {
                b.push_polygon(&corners, at)?;
                State::LoopDone
            }
            ("endfacet", State::LoopDone) => State::Outside,
            (k, s) => {
                return Err(syntax(format!("unexpected `{}` {}", excerpt(k), where_(s))));
            }
        };
    }
    if statements == 0 {
        return Err(MeshError::Empty);
    }
    if state != State::Outside {
        return Err(MeshError::StlSyntax {
            at: Location::Line(last_line),
            detail: format!("the file ends {}", where_(state)),
        });
    }
    if b.triangle_count() == 0 {
        return Err(MeshError::NoFaces { vertices: b.vertex_count() });
    }
    Ok(b.finish())
}

/// Describes a grammar state for an error message.
fn where_(s: State) -> &'static str {
    match s {
        State::Outside => "outside a facet",
        State::InFacet => "inside a facet, before `outer loop`",
        State::InLoop => "inside `outer loop`",
        State::LoopDone => "after `endloop`, before `endfacet`",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ascii_grammar_errors_name_the_line() {
        let src = "solid x\nfacet normal 0 0 1\nvertex 0 0 0\n";
        assert_eq!(
            parse_stl_ascii(src, 1.0, Limits::default()).unwrap_err(),
            MeshError::StlSyntax {
                at: Location::Line(3),
                detail: "unexpected `vertex` inside a facet, before `outer loop`".into()
            }
        );
        let open = "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n";
        assert!(matches!(
            parse_stl_ascii(open, 1.0, Limits::default()),
            Err(MeshError::StlSyntax { at: Location::Line(5), .. })
        ));
    }

    #[test]
    fn binary_size_must_match_the_header() {
        let mut bytes = vec![0u8; 84 + 50];
        bytes[80] = 1;
        assert_eq!(binary_stl_facets(&bytes), Some(1));
        bytes.push(0);
        assert_eq!(binary_stl_facets(&bytes), None);
        assert_eq!(
            parse_stl_binary(&bytes, 1.0, Limits::default()).unwrap_err(),
            MeshError::StlSize { bytes: 135, declared: Some(1) }
        );
        assert_eq!(
            parse_stl_binary(&[0; 10], 1.0, Limits::default()).unwrap_err(),
            MeshError::StlSize { bytes: 10, declared: None }
        );
    }
}
