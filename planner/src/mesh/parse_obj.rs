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
use super::text::tokens_before_comment;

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

/// Why a chunk's reading stopped.
enum Stop {
    /// The file is bad: this is the error (the whole-file reading's, in serial mode).
    Bad(MeshError),
    /// A chunk met something only the whole-file reading can judge (any error, or a
    /// relative index reaching into an earlier chunk): read the file serially.
    Serial,
}

impl From<MeshError> for Stop {
    fn from(e: MeshError) -> Stop {
        Stop::Bad(e)
    }
}

/// What one reading (the whole file, or one chunk of it) found.
struct Reading {
    b: RawBuilder,
    ix: Indexing,
    statements: usize,
    /// Physical lines read (without the end-of-file flush).
    lines: usize,
    unknown: Option<(Location, String)>,
    unknown_count: usize,
    /// In a chunk: positions in `b`'s triangles (flattened) of corners given by relative
    /// index, resolved against the chunk's own vertices (the earlier chunks' come first).
    relative: Option<Vec<usize>>,
}

/// Files at least this large are read in parallel chunks (of at least half this).
const PARALLEL_BYTES: usize = 256 << 10;

/// Chunks per thread of a parallel reading, shared out as threads come free. A file usually
/// holds its vertex lines first and its faces after them, and a vertex line costs several
/// times a face line per byte, so equal halves are not equal work. Measured on the
/// 72,704-face endstop under mimalloc (as `dnaas` runs): two threads read it in 5.6-7.2 ms
/// with one chunk each and in 4.8-5.2 ms with eight, one thread in 7.3-7.7 ms.
const CHUNKS_PER_THREAD: usize = 8;

/// Parses an OBJ file (already checked to be text: [`as_text`](super::text::as_text)),
/// scaling coordinates by `scale` (to metres) under `limits`.
///
/// A large file is cut at line ends into chunks, several per thread ([`CHUNKS_PER_THREAD`]),
/// read in parallel and joined in file order; a chunk that meets anything it cannot judge
/// alone (an error, a count limit, a relative index into an earlier chunk) sends the whole
/// file to the serial reading, so every result and every error is exactly the serial
/// reading's.
pub(crate) fn parse_obj(text: &str, scale: f64, limits: Limits) -> Result<RawMesh, MeshError> {
    let threads = rayon::current_num_threads();
    let parts = if threads > 1 { threads * CHUNKS_PER_THREAD } else { 1 };
    parse_obj_in(text, scale, limits, parts, PARALLEL_BYTES)
}

/// [`parse_obj`] in at most `parts` chunks, for a file of at least `min_bytes`.
fn parse_obj_in(
    text: &str,
    scale: f64,
    limits: Limits,
    parts: usize,
    min_bytes: usize,
) -> Result<RawMesh, MeshError> {
    let chunks = chunk_bounds(text, parts, min_bytes);
    let chunked = (chunks.len() > 1).then(|| parse_chunks(text, &chunks, scale, limits));
    if let Some(raw) = chunked.flatten() {
        return Ok(raw);
    }
    match read(text, true, scale, limits, false, true) {
        Ok(r) => finish(r),
        Err(Stop::Bad(e)) => Err(e),
        // Only a chunk defers; the whole-file reading never does.
        Err(Stop::Serial) => Err(MeshError::Internal { detail: "OBJ reading deferred".into() }),
    }
}

/// Byte ranges of up to `parts` chunks of `text` (at least `min_bytes / 2` each), each
/// ending just after a line feed that ends a line without a continuation; one range for a
/// file under `min_bytes`.
fn chunk_bounds(text: &str, parts: usize, min_bytes: usize) -> Vec<std::ops::Range<usize>> {
    let bytes = text.as_bytes();
    let parts = parts.min(bytes.len() / (min_bytes / 2).max(1)).max(1);
    if bytes.len() < min_bytes || parts < 2 {
        let whole = 0..bytes.len();
        return vec![whole];
    }
    let mut out = Vec::with_capacity(parts);
    let mut start = 0;
    for k in 1..parts {
        let mut cut = (bytes.len() * k / parts).max(start);
        // The next line end whose line does not continue onto the next one.
        let end = loop {
            let Some(nl) = bytes[cut..].iter().position(|&c| c == b'\n') else {
                break None;
            };
            let at = cut + nl;
            // This physical line only (a scan never crosses a line feed, so the cuts cost
            // one pass over the file whatever it holds).
            let from = bytes[..at].iter().rposition(|&c| c == b'\n').map_or(0, |i| i + 1);
            let line = &bytes[from..at];
            let last = line.iter().rposition(|&c| !super::text::is_space_byte(c));
            if last.is_none_or(|j| line[j] != b'\\') {
                break Some(at + 1);
            }
            cut = at + 1;
        };
        let Some(end) = end else { break };
        if end > start {
            out.push(start..end);
            start = end;
        }
    }
    out.push(start..bytes.len());
    out
}

/// Reads `chunks` of `text` in parallel and joins them; `None` when the serial reading
/// must decide.
fn parse_chunks(
    text: &str,
    chunks: &[std::ops::Range<usize>],
    scale: f64,
    limits: Limits,
) -> Option<RawMesh> {
    use rayon::prelude::*;
    let last = chunks.len() - 1;
    let readings: Vec<Reading> = chunks
        .par_iter()
        .enumerate()
        .map(|(k, r)| read(&text[r.clone()], k == last, scale, limits, true, true))
        .collect::<Result<_, _>>()
        .ok()?;
    // Room for every chunk's records in the first chunk's, so that joining moves each
    // record once.
    let vertices = readings.iter().map(|r| r.b.vertex_count()).sum();
    let triangles = readings.iter().map(|r| r.b.triangle_count()).sum();
    let mut all: Option<Reading> = None;
    let mut lines_before = 0usize;
    for mut r in readings {
        // A chunk other than the last ends with a line feed, which it does not split on:
        // it read as many lines as it holds line feeds.
        let lines = r.lines;
        let shift = |at: Location| match at {
            Location::Line(l) => Location::Line(l + lines_before),
            other => other,
        };
        r.unknown = r.unknown.map(|(at, k)| (shift(at), k));
        for fwd in [&mut r.ix.fwd_v, &mut r.ix.fwd_vt, &mut r.ix.fwd_vn] {
            fwd.0 = fwd.0.map(|(m, at)| (m, shift(at)));
        }
        lines_before += lines;
        all = Some(match all {
            None => {
                r.b.reserve(vertices, triangles);
                r
            }
            Some(mut acc) => {
                acc.join(r)?;
                acc
            }
        });
    }
    let mut all = all?;
    all.relative = None;
    // The limits, judged on the whole file (the serial reading names the record).
    let max_vertices = limits.max_vertices.min(u32::MAX as usize - 1);
    if all.b.vertex_count() > max_vertices || all.b.triangle_count() > limits.max_faces {
        return None;
    }
    finish(all).ok()
}

impl Reading {
    /// Appends `next`, the reading of the chunk after this one's; `None` when an index of
    /// it cannot be resolved here.
    fn join(&mut self, next: Reading) -> Option<()> {
        let offset = self.b.vertex_count();
        let mut raw = next.b.finish();
        let flat = raw.triangles.as_flattened_mut();
        for &k in next.relative.as_deref().unwrap_or(&[]) {
            flat[k] = u32::try_from(flat[k] as usize + offset).ok()?;
        }
        self.b.append(raw);
        self.ix.textures += next.ix.textures;
        self.ix.normals += next.ix.normals;
        for (mine, theirs) in [
            (&mut self.ix.fwd_v, next.ix.fwd_v),
            (&mut self.ix.fwd_vt, next.ix.fwd_vt),
            (&mut self.ix.fwd_vn, next.ix.fwd_vn),
        ] {
            if let Some((m, at)) = theirs.0 {
                mine.note(m, at);
            }
        }
        self.statements += next.statements;
        self.unknown_count += next.unknown_count;
        if self.unknown.is_none() {
            self.unknown = next.unknown;
        }
        Some(())
    }
}

/// Reads the lines of `text` (numbered from 1); `last` when `text` runs to the end of the
/// file (an open continuation is then flushed). In `chunked` mode any error becomes
/// [`Stop::Serial`], and relative indices are resolved against this text's own vertices
/// and recorded.
fn read(
    text: &str,
    last: bool,
    scale: f64,
    limits: Limits,
    chunked: bool,
    quick: bool,
) -> Result<Reading, Stop> {
    // Room for about twice the records of a typical file (a vertex line takes some 30
    // bytes, and there are about two faces per vertex), so they are rarely moved; pages
    // that are not written cost nothing.
    let b = RawBuilder::with_capacity(scale, limits, text.len() / 40, text.len() / 20);
    let mut r = Reading {
        b,
        lines: 0,
        ix: Indexing::default(),
        statements: 0,
        unknown: None,
        unknown_count: 0,
        relative: chunked.then(Vec::new),
    };
    let mut corners: Vec<u32> = Vec::new();
    let mut open = Continuation::default();
    let body = if last { text } else { text.strip_suffix('\n').unwrap_or(text) };
    let defer = |stop: Stop| if chunked { Stop::Serial } else { stop };
    // The physical lines, as `body.split('\n')` gives them, by hand: a line the quick path
    // reads is scanned once, never searched for its end first.
    let mut at = 0;
    let mut i = 0;
    loop {
        // The common lines first (only outside a continuation: a continued line's next
        // physical line is part of it).
        let quick_read =
            (quick && open.text.is_empty()).then(|| quick_line(body, at, &mut corners));
        let end = match quick_read.flatten() {
            Some((line, end)) => {
                let at = Location::Line(i + 1);
                r.statements += 1;
                let done = match line {
                    Quick::Vertex(xyz) => r.b.push_vertex(xyz, at),
                    Quick::Face => plain_face(&mut r.b, &mut r.ix, &corners, at),
                };
                done.map_err(|e| defer(Stop::Bad(e)))?;
                end
            }
            None => {
                let end = body[at..].find('\n').map_or(body.len(), |k| at + k);
                general_line(&mut r, &mut open, &mut corners, &body[at..end], i).map_err(defer)?;
                end
            }
        };
        i += 1;
        if end == body.len() {
            break;
        }
        at = end + 1;
    }
    r.lines = i;
    // One more, empty, line flushes a continuation left open at the end of the file.
    if last {
        general_line(&mut r, &mut open, &mut corners, "", i).map_err(defer)?;
    }
    Ok(r)
}

/// A logical line being gathered from physical lines that end in `\\`.
#[derive(Default)]
struct Continuation {
    /// Its text so far (empty: none open).
    text: String,
    /// The line number it started on.
    start: usize,
}

/// Reads physical line `i` (0-based) by the general path.
fn general_line(
    r: &mut Reading,
    open: &mut Continuation,
    corners: &mut Vec<u32>,
    physical: &str,
    i: usize,
) -> Result<(), Stop> {
    let trimmed = physical.trim_end_matches(super::text::is_space);
    if let Some(head) = trimmed.strip_suffix('\\') {
        if open.text.is_empty() {
            open.start = i + 1;
        }
        open.text.push_str(head);
        open.text.push(' ');
        return Ok(());
    }
    let joined: String;
    let (line_no, logical): (usize, &str) = if open.text.is_empty() {
        (i + 1, trimmed)
    } else {
        open.text.push_str(trimmed);
        joined = std::mem::take(&mut open.text);
        (open.start, joined.as_str())
    };
    let at = Location::Line(line_no);
    let mut toks = tokens_before_comment(logical);
    let Some(keyword) = toks.next() else { return Ok(()) };
    r.statements += 1;
    match keyword {
        "v" => vertex(&mut r.b, toks, at).map_err(Stop::Bad),
        "vt" => {
            r.ix.textures += 1;
            Ok(())
        }
        "vn" => {
            r.ix.normals += 1;
            Ok(())
        }
        "f" | "fo" => face(&mut r.b, &mut r.ix, corners, r.relative.as_mut(), toks, at),
        k if IGNORED.contains(&k) => Ok(()),
        k => {
            r.unknown_count += 1;
            if r.unknown.is_none() {
                r.unknown = Some((at, excerpt(k)));
            }
            Ok(())
        }
    }
}

/// The whole file's checks and warnings, after its last line.
fn finish(r: Reading) -> Result<RawMesh, MeshError> {
    let Reading { mut b, ix, statements, unknown, unknown_count, .. } = r;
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
    super::number::parse_f64(t).ok_or_else(|| MeshError::MalformedNumber { at, text: excerpt(t) })
}

/// `f c1 c2 c3 ...`, each corner `v`, `v/vt`, `v//vn` or `v/vt/vn`. With `relative`
/// (a chunk's reading), the positions of corners given by relative index are recorded.
fn face<'a>(
    b: &mut RawBuilder,
    ix: &mut Indexing,
    corners: &mut Vec<u32>,
    relative: Option<&mut Vec<usize>>,
    toks: impl Iterator<Item = &'a str>,
    at: Location,
) -> Result<(), Stop> {
    corners.clear();
    // Which corners (by position in the polygon) were relative; rare, so built on demand.
    let mut rel: Vec<usize> = Vec::new();
    for t in toks {
        // The common corner, a plain 1-based vertex index, without the general path's
        // splitting; anything else (signs, slashes, zero, overflow) takes that path.
        if let Some(i) = plain_index(t.as_bytes()) {
            note_forward(b, ix, i, at);
            corners.push(i);
            continue;
        }
        let malformed = || MeshError::MalformedIndex { at, text: excerpt(t) };
        let mut parts = t.split('/');
        let v = parts.next().filter(|s| !s.is_empty()).ok_or_else(malformed)?;
        let vt = parts.next();
        let vn = parts.next();
        if parts.next().is_some() || (vt == Some("") && vn.is_none()) || vn == Some("") {
            return Err(malformed().into());
        }
        let count = b.vertex_count();
        let i = parse_index(v, t, IndexKind::Vertex, at)?;
        let iv = resolve(i, count, IndexKind::Vertex, at)?;
        if i < 0 {
            rel.push(corners.len());
        }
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
    let first = b.triangle_count();
    b.push_polygon(corners, at)?;
    if let (Some(out), false) = (relative, rel.is_empty()) {
        let mut is_rel = vec![false; corners.len()];
        for &c in &rel {
            is_rel[c] = true;
        }
        // Fan triangle j has corners (0, j + 1, j + 2) of the polygon.
        for j in 0..b.triangle_count() - first {
            for (slot, c) in [(0, 0), (1, j + 1), (2, j + 2)] {
                if is_rel[c] {
                    out.push(3 * (first + j) + slot);
                }
            }
        }
    }
    Ok(())
}

/// Notes a corner's vertex index `i` (0-based) that refers past the vertices read so far.
#[inline]
fn note_forward(b: &RawBuilder, ix: &mut Indexing, i: u32, at: Location) {
    if i as usize >= b.vertex_count() {
        ix.fwd_v.note(i as u64, at);
    }
}

/// A line the quick path read.
enum Quick {
    /// `v x y z`.
    Vertex([f64; 3]),
    /// `f` with plain corners, now in the caller's corner buffer.
    Face,
}

/// The common lines, read in one pass over their bytes: `v` and exactly three numbers, or
/// `f` and at least three plain corner indices ([`plain_index`]), each token ended by
/// whitespace or the line's end. `None` for anything else (a comment, a continuation, more
/// numbers, slashes, a malformed token...): the general path reads that line, and decides
/// every error. Where both read a line, they read the same values. The line starts at byte
/// `at` of `text`; with the line comes the position of its end (its line feed, or the
/// text's end).
#[inline]
fn quick_line(text: &str, at: usize, corners: &mut Vec<u32>) -> Option<(Quick, usize)> {
    let b = text.as_bytes();
    if b.len() < at + 2 || !matches!(b[at + 1], b' ' | b'\t') {
        return None;
    }
    let ends_line = |k: usize| b.get(k).is_none_or(|&c| c == b'\n');
    let mut k = at + 2;
    match b[at] {
        b'v' => {
            let mut xyz = [0.0; 3];
            for x in &mut xyz {
                k = skip_space(b, k);
                let (v, n) = quick_number(text, k)?;
                *x = v;
                k += n;
            }
            k = skip_space(b, k);
            ends_line(k).then_some((Quick::Vertex(xyz), k))
        }
        b'f' => {
            corners.clear();
            loop {
                k = skip_space(b, k);
                if ends_line(k) {
                    break;
                }
                let (i, n) = quick_index(&b[k..])?;
                corners.push(i);
                k += n;
            }
            (corners.len() >= 3).then_some((Quick::Face, k))
        }
        _ => None,
    }
}

/// The first byte at or after `at` that is not whitespace within the line (a line feed
/// ends the line: it is not skipped).
#[inline]
fn skip_space(b: &[u8], mut at: usize) -> usize {
    while b.get(at).is_some_and(|&c| c != b'\n' && super::text::is_space_byte(c)) {
        at += 1;
    }
    at
}

/// The number token at byte `at` of `line` and its length, read as the general path's
/// [`parse_f64`](super::number::parse_f64) reads it: the fast scan's value, or for a plain
/// decimal it cannot do exactly Rust's parser's; `None` for anything else (a token that
/// holds a `#`, `inf`, no number...), which the general path reads.
#[inline]
fn quick_number(line: &str, at: usize) -> Option<(f64, usize)> {
    use super::number::{Scan, scan};
    let b = &line.as_bytes()[at..];
    let ends_token = |n: usize| b.get(n).is_none_or(|&c| super::text::is_space_byte(c));
    match scan(b) {
        Scan::Exact(v, n) if ends_token(n) => Some((v, n)),
        // `n` sits at an ASCII byte or the end: a char boundary.
        Scan::Long(n) if ends_token(n) => line.get(at..at + n)?.parse().ok().map(|v| (v, n)),
        _ => None,
    }
}

/// A plain corner index ([`plain_index`]) at the start of `b`, ended by whitespace or the
/// end, and its length.
#[inline]
fn quick_index(b: &[u8]) -> Option<(u32, usize)> {
    let n = b.iter().position(|c| !c.is_ascii_digit()).unwrap_or(b.len());
    if b.get(n).is_some_and(|&c| !super::text::is_space_byte(c)) {
        return None;
    }
    plain_index(&b[..n]).map(|i| (i, n))
}

/// A polygon of plain corners (0-based, read by the quick path).
fn plain_face(
    b: &mut RawBuilder,
    ix: &mut Indexing,
    corners: &[u32],
    at: Location,
) -> Result<(), MeshError> {
    for &i in corners {
        note_forward(b, ix, i, at);
    }
    b.push_polygon(corners, at)
}

/// The 0-based index of a corner written as 1 to 9 plain digits (no sign, no slash), not
/// zero; `None` for any other corner.
#[inline]
fn plain_index(b: &[u8]) -> Option<u32> {
    if b.is_empty() || b.len() > 9 {
        return None;
    }
    let mut i: u32 = 0;
    for &c in b {
        if !c.is_ascii_digit() {
            return None;
        }
        i = i * 10 + (c - b'0') as u32; // < 10^9: no overflow
    }
    i.checked_sub(1)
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
        parse_obj(s, 1.0, Limits::default())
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

    /// An OBJ text of `n` random lines: vertices, faces by plain and slashed (and with
    /// `relative`, relative) indices, texture and normal records, comments, continuations,
    /// CRLF, unknown statements and, with `bad`, malformed lines and out-of-range indices.
    fn random_obj(seed: u64, n: usize, bad: bool, relative: bool) -> String {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut s = String::new();
        let mut v = 0i64;
        for _ in 0..n {
            match rng.random_range(0..100) {
                0..=39 => {
                    v += 1;
                    let x: f64 = rng.random_range(-1.0..1.0);
                    s += &format!("v {x} {} {:e}\n", rng.random_range(-5i32..5), x / 3.0);
                }
                40..=44 => s += "vt 0.5 0.5\nvn 0 0 1\n",
                45..=47 => s += "# a comment\n",
                48 => s += "v 0.1 \\\n 0.2 0.3\r\n",
                49 => s += "usemtl x\ng part\n",
                50 if bad => s += "f 1 2 x\n",
                51 => s += "frobnicate 3\n",
                52 if bad => s += &format!("f 1 2 {}\n", v + 5),
                _ if v >= 3 => {
                    let corner = |rng: &mut rand_chacha::ChaCha8Rng| -> String {
                        let i = rng.random_range(1..=v);
                        match rng.random_range(0..6) {
                            0 if relative => format!("{}", i - v - 1),
                            1 => format!("{i}/1"),
                            2 if relative => format!("{i}//-1"),
                            3 if relative => format!("{}/1/1", -rng.random_range(1..=v.min(3))),
                            _ => format!("{i}"),
                        }
                    };
                    let k = rng.random_range(3..6);
                    let cs: Vec<String> = (0..k).map(|_| corner(&mut rng)).collect();
                    s += &format!("f {}\n", cs.join(" "));
                }
                _ => {}
            }
        }
        s
    }

    /// Read in chunks, every file gives exactly what the serial reading gives: the same
    /// mesh, or the same error naming the same line.
    #[test]
    fn chunked_reading_equals_the_serial_reading() {
        let limits = Limits::default();
        let mut chunked = 0;
        for seed in 0..60u64 {
            let text = random_obj(seed, 400 + 40 * seed as usize, seed % 3 == 0, seed % 2 == 1);
            let serial = parse_obj_in(&text, 0.01, limits, 1, usize::MAX);
            for parts in [2, 3, 5] {
                let got = parse_obj_in(&text, 0.01, limits, parts, 64);
                assert_eq!(got, serial, "seed {seed}, {parts} parts");
            }
            let chunks = chunk_bounds(&text, 3, 64);
            assert!(chunks.len() > 1, "seed {seed}");
            if let Some(raw) = parse_chunks(&text, &chunks, 0.01, limits) {
                assert_eq!(Ok(raw), serial, "seed {seed}");
                chunked += 1;
            }
            // A face limit only the whole file exceeds.
            if let Ok(raw) = &serial {
                let tight = Limits { max_faces: raw.triangles.len() - 1, ..limits };
                let serial = parse_obj_in(&text, 0.01, tight, 1, usize::MAX);
                assert!(matches!(serial, Err(MeshError::TooManyFaces { .. })));
                assert_eq!(parse_obj_in(&text, 0.01, tight, 4, 64), serial);
            }
        }
        // Most files are read in chunks (the rest: an error, or a relative index into an
        // earlier chunk, sent them to the serial reading).
        assert!(chunked >= 10, "only {chunked} of 60 read in chunks");
        // Chunks end at line ends that do not continue.
        let text = "v 0 0 0\nv 1 \\\n0 0\nv 0 1 0\nf 1 2 3\n".repeat(50);
        for r in chunk_bounds(&text, 7, 16) {
            let piece = &text[r];
            assert!(piece.ends_with('\n') && !piece.trim_end().ends_with('\\'), "{piece:?}");
        }
        // A line feed after a continued line ends a line that does not continue, and a long
        // run of them is cut in one pass (scanning back over every earlier line feed, as a
        // first version did, takes tens of seconds here).
        let mut text = String::from("v 0 0 0\nv 1 0 0\nv 0 1 \\\n0\n \\\n");
        text += &"\n".repeat(300_000);
        text += "v 0 0 1\nf 1 2 3\n";
        let started = std::time::Instant::now();
        let chunks = chunk_bounds(&text, 4, 1 << 16);
        assert!(chunks.len() > 1, "{chunks:?}");
        assert!(started.elapsed().as_secs() < 5, "cutting took {:?}", started.elapsed());
        let serial = parse_obj_in(&text, 1.0, limits, 1, usize::MAX);
        assert_eq!(parse_obj_in(&text, 1.0, limits, 4, 1 << 16), serial);
        assert_eq!(serial.map(|r| r.triangles.len()), Ok(1));
        // A polygon of 200,000 relative corners inside a chunk is read in linear time, and
        // as the serial reading reads it.
        let mut text = "v 0 0 0\nv 1 0 0\nv 0 1 0\n".repeat(4);
        text += "v 1 1 0\n";
        text += &"# padding\n".repeat(20_000);
        text += "f";
        for k in 0..200_000 {
            text += [" -1", " -2", " -3", " -4"][k % 4];
        }
        text += "\n";
        let started = std::time::Instant::now();
        let serial = parse_obj_in(&text, 1.0, limits, 1, usize::MAX);
        assert_eq!(parse_obj_in(&text, 1.0, limits, 2, 1 << 16), serial);
        assert!(started.elapsed().as_secs() < 5, "reading took {:?}", started.elapsed());
        assert_eq!(serial.map(|r| r.triangles.len()), Ok(199_998));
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

    /// The whole-file reading with or without the quick path, printed (so that a NaN in
    /// an error compares equal to itself).
    fn serial(text: &str, limits: Limits, quick: bool) -> String {
        format!("{:?}", serial_raw(text, limits, quick))
    }

    fn serial_raw(text: &str, limits: Limits, quick: bool) -> Result<RawMesh, MeshError> {
        match read(text, true, 0.01, limits, false, quick) {
            Ok(r) => finish(r),
            Err(Stop::Bad(e)) => Err(e),
            Err(Stop::Serial) => panic!("the whole-file reading deferred"),
        }
    }

    /// Lines at the quick path's edges: the ones it takes and the near misses it must leave
    /// to the general path.
    const EDGE_LINES: &[&str] = &[
        "v 1 2 3",
        "v 1 2 3 4",
        "v 1 2",
        "v 1 2 3#c",
        "v 1 2 3 # c",
        "v\t1\t2\t3\r",
        "v  1  2  3  ",
        "v 1 2 3\x0b",
        "v\x0c1 2 3",
        "v 1e 2 3",
        "v 1e5 2 -3E-2",
        "v +1 -2 .5",
        "v 1. 2 3",
        "v - 1 2",
        "v 1..2 3 4",
        "v 1,2 3 4",
        "v 0.12345678901234567 -0.30000000000000004 2",
        "v 12345678901234567890 1 2",
        "v 1e400 1 2",
        "v inf 1 2",
        "v nan 1 2",
        "v 1 2 3 \\",
        "v 1 2 \\",
        " v 1 2 3",
        "vt 1 2",
        "f 1 2 3",
        "f 1 2 3 4 5",
        "f 1 2",
        "f 0 1 2",
        "f 1 2 999",
        "f 1/1 2 3",
        "f -1 -2 -3",
        "f 1 2 3#",
        "f 1 2 3 # c",
        "f 0001 2 3",
        "f 1234567890 1 2",
        "f 999999999 1 2",
        "f 1 2 3\r",
        "f +1 2 3",
        "f\t1\t2\t3",
        "fo 1 2 3",
        "f 1 2 x",
        "f 1 2 3 \\",
        "",
        "# only",
    ];

    /// A random plain decimal or near miss.
    fn random_number(rng: &mut rand_chacha::ChaCha8Rng) -> String {
        use rand::Rng;
        let digits = |rng: &mut rand_chacha::ChaCha8Rng, n: usize| -> String {
            (0..n).map(|_| char::from(b'0' + rng.random_range(0..10u8))).collect()
        };
        let mut t = String::new();
        if rng.random_bool(0.3) {
            t.push(if rng.random_bool(0.5) { '-' } else { '+' });
        }
        let int = rng.random_range(0..12);
        t += &digits(rng, int);
        if rng.random_bool(0.7) {
            t.push('.');
            let frac = rng.random_range(0..20);
            t += &digits(rng, frac);
        }
        if rng.random_bool(0.2) {
            t.push(if rng.random_bool(0.5) { 'e' } else { 'E' });
            t += &rng.random_range(-340..340).to_string();
        }
        t
    }

    /// The quick path changes nothing: every file reads to the same mesh, or fails with the
    /// same error at the same line, with it and without it.
    #[test]
    fn the_quick_path_reads_what_the_general_path_reads() {
        use rand::{Rng, SeedableRng};
        let limits = Limits::default();
        let tight = Limits { max_faces: 5, max_vertices: 6, ..Limits::default() };
        for line in EDGE_LINES {
            let text = format!("v 0 0 0\nv 1 0 0\nv 0 1 0\n{line}\nf 1 2 3\n");
            assert_eq!(serial(&text, limits, true), serial(&text, limits, false), "{line:?}");
        }
        let mut accepted = 0;
        for seed in 0..400u64 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let mut text = "v 0 0 0\nv 1 0 0\nv 0 1 0\n".to_string();
            let mut vertices = 3;
            let odd = rng.random_range(0.0..0.1);
            for _ in 0..rng.random_range(3..40) {
                match rng.random_range(0..10) {
                    0..=3 => {
                        let xyz: Vec<String> = (0..3)
                            .map(|_| match rng.random_bool(odd) {
                                true => random_number(&mut rng),
                                false => format!("{}", rng.random_range(-1.0..1.0)),
                            })
                            .collect();
                        text += &format!("v {}\n", xyz.join(" "));
                        vertices += 1;
                    }
                    4..=8 => {
                        let fewest = if rng.random_bool(odd) { 2 } else { 3 };
                        let k = rng.random_range(fewest..6);
                        let top = vertices + rng.random_bool(odd) as usize;
                        let cs: Vec<String> =
                            (0..k).map(|_| rng.random_range(1..=top).to_string()).collect();
                        text += &format!("f {}\n", cs.join(" "));
                    }
                    _ if rng.random_bool(odd) => {
                        text += EDGE_LINES[rng.random_range(0..EDGE_LINES.len())];
                        text += if rng.random_bool(0.5) { "\n" } else { "\r\n" };
                    }
                    _ => text += "# a comment\n",
                }
            }
            for l in [limits, tight] {
                let quick = serial(&text, l, true);
                assert_eq!(quick, serial(&text, l, false), "seed {seed}:\n{text}");
                accepted += quick.starts_with("Ok") as usize;
            }
            // The file's end: no last line feed, blank lines, a continuation left open.
            let cut = text.trim_end_matches(['\n', '\r']).to_string();
            for end in [cut.clone(), cut.clone() + "\n\n", cut + " \\"] {
                assert_eq!(serial(&end, limits, true), serial(&end, limits, false), "{end:?}");
            }
        }
        // Both outcomes were met often.
        assert!((40..760).contains(&accepted), "{accepted} files read");
        for seed in 0..40 {
            let text = random_obj(seed, 300, seed % 3 == 0, seed % 2 == 1);
            assert_eq!(serial(&text, limits, true), serial(&text, limits, false), "seed {seed}");
        }
    }
}
