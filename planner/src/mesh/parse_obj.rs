//! Wavefront OBJ reader (our own; no OBJ crate): positions and faces only.
//!
//! Accepted: `v x y z [w]` and `v x y z r g b` (extra numbers ignored), faces of `v`,
//! `v/vt`, `v//vn`, `v/vt/vn` corners, negative (relative) indices resolved with checked
//! arithmetic, polygons fan-triangulated from their first corner, CRLF, tabs, trailing
//! spaces, `#` comments (also at the end of a line), `\` line continuations. `vt`/`vn` are
//! only counted (so their indices can be checked); `mtllib` (never followed), `usemtl`, `o`,
//! `g`, `s`, `l`, `p` and the free-form geometry statements are ignored. Positive indices may
//! refer forward; every index is checked against the final counts.

use super::Limits;
use super::error::{IndexKind, Location, MeshError, excerpt};
use super::raw::{RawBuilder, RawMesh};
use super::text::{as_text, tokens};

/// OBJ statements that carry nothing we use; skipped silently.
const IGNORED: &[&str] = &[
    "vp",
    "mtllib",
    "usemtl",
    "o",
    "g",
    "s",
    "l",
    "p",
    "cstype",
    "deg",
    "bmat",
    "step",
    "curv",
    "curv2",
    "surf",
    "parm",
    "trim",
    "hole",
    "scrv",
    "sp",
    "end",
    "con",
    "mg",
    "lod",
    "maplib",
    "usemap",
    "c_interp",
    "d_interp",
    "bevel",
    "shadow_obj",
    "trace_obj",
    "ctech",
    "stech",
    "call",
    "csh",
];

/// The largest positive (forward-capable) index seen for one kind, checked at the end.
#[derive(Debug, Default)]
struct Forward(Option<(u64, Location)>);

impl Forward {
    fn note(&mut self, zero_based: u64, at: Location) {
        if self.0.is_none_or(|(m, _)| zero_based > m) {
            self.0 = Some((zero_based, at));
        }
    }

    fn check(&self, kind: IndexKind, count: usize) -> Result<(), MeshError> {
        match self.0 {
            Some((m, at)) if m >= count as u64 => Err(MeshError::IndexOutOfRange {
                at,
                kind,
                index: m as i64 + 1, // m < u32::MAX here
                count,
            }),
            _ => Ok(()),
        }
    }
}

/// Per-kind record counts and forward-reference trackers.
#[derive(Debug, Default)]
struct Indexing {
    textures: usize,
    normals: usize,
    fwd_v: Forward,
    fwd_vt: Forward,
    fwd_vn: Forward,
}

/// Parses an OBJ file, scaling coordinates by `scale` (to metres) under `limits`.
pub(crate) fn parse_obj(bytes: &[u8], scale: f64, limits: Limits) -> Result<RawMesh, MeshError> {
    let text = as_text(bytes)?;
    let mut b = RawBuilder::new(scale, limits);
    let mut ix = Indexing::default();
    let mut corners: Vec<u32> = Vec::new();
    let mut statements = 0usize;
    let mut unknown: Option<(Location, String)> = None;
    let mut unknown_count = 0usize;
    let mut pending = String::new();
    let mut pending_start = 0usize;

    // The extra empty line flushes a continuation left open at the end of the file.
    for (i, physical) in text.split('\n').chain(std::iter::once("")).enumerate() {
        let trimmed = physical.trim_end_matches(super::text::is_space);
        if let Some(head) = trimmed.strip_suffix('\\') {
            if pending.is_empty() {
                pending_start = i + 1;
            }
            pending.push_str(head);
            pending.push(' ');
            continue;
        }
        let joined: String;
        let (line_no, logical): (usize, &str) = if pending.is_empty() {
            (i + 1, trimmed)
        } else {
            pending.push_str(trimmed);
            joined = std::mem::take(&mut pending);
            (pending_start, joined.as_str())
        };
        let at = Location::Line(line_no);
        let content = logical.split('#').next().unwrap_or(""); // ok: split yields >= 1 item
        let mut toks = tokens(content);
        if let Some(keyword) = toks.next() {
            statements += 1;
            match keyword {
                "v" => vertex(&mut b, toks, at)?,
                "vt" => ix.textures += 1,
                "vn" => ix.normals += 1,
                "f" | "fo" => face(&mut b, &mut ix, &mut corners, toks, at)?,
                k if IGNORED.contains(&k) => {}
                k => {
                    unknown_count += 1;
                    if unknown.is_none() {
                        unknown = Some((at, excerpt(k)));
                    }
                }
            }
        }
    }

    if statements == 0 {
        return Err(MeshError::Empty);
    }
    ix.fwd_v.check(IndexKind::Vertex, b.vertex_count())?;
    ix.fwd_vt.check(IndexKind::Texture, ix.textures)?;
    ix.fwd_vn.check(IndexKind::Normal, ix.normals)?;
    if let (Some((at, keyword)), 0, 0) = (&unknown, b.vertex_count(), b.triangle_count()) {
        return Err(MeshError::UnknownFormat { at: *at, keyword: keyword.clone() });
    }
    if b.triangle_count() == 0 {
        return Err(MeshError::NoFaces { vertices: b.vertex_count() });
    }
    if let Some((at, keyword)) = unknown {
        b.warn(format!(
            "ignored {unknown_count} line(s) with unrecognised statements (first at {at}: `{keyword}`)"
        ));
    }
    Ok(b.finish())
}

/// `v x y z [more numbers]`.
fn vertex<'a>(
    b: &mut RawBuilder,
    toks: impl Iterator<Item = &'a str>,
    at: Location,
) -> Result<(), MeshError> {
    let mut xyz = [0.0; 3];
    let mut found = 0usize;
    for t in toks {
        let v = parse_number(t, at)?;
        if found < 3 {
            xyz[found] = v;
        }
        found += 1;
    }
    if found < 3 {
        return Err(MeshError::TooFewCoordinates { at, found });
    }
    b.push_vertex(xyz, at)
}

/// A decimal floating-point literal (`nan`/`inf` parse here and are refused later).
pub(crate) fn parse_number(t: &str, at: Location) -> Result<f64, MeshError> {
    t.parse::<f64>().map_err(|_| MeshError::MalformedNumber { at, text: excerpt(t) })
}

/// `f c1 c2 c3 ...`, each corner `v`, `v/vt`, `v//vn` or `v/vt/vn`.
fn face<'a>(
    b: &mut RawBuilder,
    ix: &mut Indexing,
    corners: &mut Vec<u32>,
    toks: impl Iterator<Item = &'a str>,
    at: Location,
) -> Result<(), MeshError> {
    corners.clear();
    for t in toks {
        let malformed = || MeshError::MalformedIndex { at, text: excerpt(t) };
        let mut parts = t.split('/');
        let v = parts.next().filter(|s| !s.is_empty()).ok_or_else(malformed)?;
        let vt = parts.next();
        let vn = parts.next();
        if parts.next().is_some() || (vt == Some("") && vn.is_none()) || vn == Some("") {
            return Err(malformed());
        }
        let count = b.vertex_count();
        let iv = resolve(parse_index(v, t, IndexKind::Vertex, at)?, count, IndexKind::Vertex, at)?;
        if iv as usize >= count {
            ix.fwd_v.note(iv as u64, at);
        }
        if let Some(s) = vt.filter(|s| !s.is_empty()) {
            let i = resolve(
                parse_index(s, t, IndexKind::Texture, at)?,
                ix.textures,
                IndexKind::Texture,
                at,
            )?;
            if i as usize >= ix.textures {
                ix.fwd_vt.note(i as u64, at);
            }
        }
        if let Some(s) = vn {
            let i = resolve(
                parse_index(s, t, IndexKind::Normal, at)?,
                ix.normals,
                IndexKind::Normal,
                at,
            )?;
            if i as usize >= ix.normals {
                ix.fwd_vn.note(i as u64, at);
            }
        }
        corners.push(iv);
    }
    b.push_polygon(corners, at)
}

/// An optionally signed decimal integer, non-zero; `corner` is the whole token, for errors.
fn parse_index(s: &str, corner: &str, kind: IndexKind, at: Location) -> Result<i64, MeshError> {
    let digits = s.strip_prefix(['-', '+']).unwrap_or(s);
    if digits.is_empty() || !digits.bytes().all(|c| c.is_ascii_digit()) {
        return Err(MeshError::MalformedIndex { at, text: excerpt(corner) });
    }
    let i =
        s.parse::<i64>().map_err(|_| MeshError::IndexOverflow { at, kind, text: excerpt(s) })?;
    if i == 0 {
        return Err(MeshError::ZeroIndex { at, kind });
    }
    Ok(i)
}

/// 0-based index of OBJ index `i` when `count` records of its kind precede it. Negative
/// indices must land inside `[0, count)`; positive ones only need to fit `u32` here (they may
/// refer forward and are checked at the end).
fn resolve(i: i64, count: usize, kind: IndexKind, at: Location) -> Result<u32, MeshError> {
    let out_of_range = || MeshError::IndexOutOfRange { at, kind, index: i, count };
    let zero_based = if i < 0 {
        let c = i64::try_from(count).map_err(|_| out_of_range())?;
        c.checked_add(i).filter(|&r| r >= 0).ok_or_else(out_of_range)?
    } else {
        i - 1 // i >= 1
    };
    u32::try_from(zero_based).ok().filter(|&r| r < u32::MAX).ok_or_else(out_of_range)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<RawMesh, MeshError> {
        parse_obj(s.as_bytes(), 1.0, Limits::default())
    }

    #[test]
    fn reads_corner_forms_relative_indices_and_polygons() {
        let r = parse(
            "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0 1.0\nvt 0 0\nvn 0 0 1\n\
             f 1/1 2//1 3/1/1 -1\nf -4 -3 -2\n",
        )
        .unwrap();
        assert_eq!(r.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 2]]);
        assert_eq!(r.positions.len(), 4);
    }

    #[test]
    fn continuation_comments_and_crlf() {
        let r =
            parse("v 0 0 0 # origin\r\nv 1 \\\r\n 0 0\r\nv 0 1 0\t \r\nf 1 2 \\\n 3\r\n").unwrap();
        assert_eq!(r.positions[1], crate::math::Point3::new(1.0, 0.0, 0.0));
        assert_eq!(r.triangles, vec![[0, 1, 2]]);
    }

    #[test]
    fn forward_references_are_checked_at_the_end() {
        assert!(parse("f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n").is_ok());
        assert_eq!(
            parse("f 1 2 4\nv 0 0 0\nv 1 0 0\nv 0 1 0\n").unwrap_err(),
            MeshError::IndexOutOfRange {
                at: Location::Line(1),
                kind: IndexKind::Vertex,
                index: 4,
                count: 3
            }
        );
    }

    #[test]
    fn malformed_corners_are_refused() {
        for bad in ["f 1/ 2 3", "f /1 2 3", "f 1/2/3/4 2 3", "f 1//  2 3", "f 1x 2 3", "f - 2 3"] {
            let src = format!("v 0 0 0\nv 1 0 0\nv 0 1 0\n{bad}\n");
            assert!(
                matches!(parse(&src), Err(MeshError::MalformedIndex { at: Location::Line(4), .. })),
                "{bad}: {:?}",
                parse(&src)
            );
        }
    }
}
