//! Text-file preconditions shared by the OBJ and ASCII STL parsers: valid UTF-8, no control
//! bytes (binary garbage), an optional byte-order mark; and ASCII-whitespace tokenising that
//! only ever slices at ASCII bytes (so no char-boundary panic is possible). Both run over
//! bytes: they are the loader's innermost loops. The control-byte scan tests 64-byte blocks
//! whole (vector compares) and, in a large file, runs in pieces in parallel (the UTF-8
//! check stays one pass: it is what makes the `&str`).

use super::error::MeshError;

/// The input as text: UTF-8 without control bytes other than tab, LF, VT, FF and CR.
/// A leading UTF-8 byte-order mark is skipped.
pub(crate) fn as_text(file: &[u8]) -> Result<&str, MeshError> {
    let bytes = file.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(file);
    let bom = file.len() - bytes.len();
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let offset = e.valid_up_to();
        MeshError::NotUtf8 { line: line_of(bytes, offset), offset: offset + bom }
    })?;
    if let Some(pos) = first_control(bytes) {
        return Err(MeshError::BinaryGarbage { line: line_of(bytes, pos), byte: bytes[pos] });
    }
    Ok(text)
}

/// Bytes per piece of the parallel control-byte scan; smaller inputs are scanned in one.
const CONTROL_PIECE: usize = 64 * 1024;

/// Position of the first control byte ([`is_control`]): pieces of [`CONTROL_PIECE`] bytes
/// scanned in parallel, the first piece (in file order) that holds one deciding, so the
/// answer is the one-pass answer on any pool.
fn first_control(bytes: &[u8]) -> Option<usize> {
    use rayon::prelude::*;
    if bytes.len() <= CONTROL_PIECE {
        return first_control_in(bytes);
    }
    bytes
        .par_chunks(CONTROL_PIECE)
        .enumerate()
        .find_map_first(|(k, piece)| first_control_in(piece).map(|i| k * CONTROL_PIECE + i))
}

/// Bytes per block of [`first_control_in`].
const CONTROL_BLOCK: usize = 64;

/// [`first_control`] in one pass. A block of [`CONTROL_BLOCK`] bytes is tested whole, with
/// no early exit inside it (the compiler turns that test into vector compares), and only
/// a block that holds a control byte is searched byte by byte.
fn first_control_in(bytes: &[u8]) -> Option<usize> {
    let mut blocks = bytes.chunks_exact(CONTROL_BLOCK);
    for (k, block) in blocks.by_ref().enumerate() {
        if block.iter().fold(false, |any, &b| any | is_control(b)) {
            return block.iter().position(|&b| is_control(b)).map(|i| CONTROL_BLOCK * k + i);
        }
    }
    let tail = bytes.len() - blocks.remainder().len();
    blocks.remainder().iter().position(|&b| is_control(b)).map(|i| tail + i)
}

/// Control bytes that never appear in a text mesh file: below tab, from 0x0e (after CR)
/// to 0x1f, and DEL. Written without branches, so that a block's test vectorises.
#[inline]
fn is_control(b: u8) -> bool {
    (b < 0x09) | (b.wrapping_sub(0x0e) < 0x20 - 0x0e) | (b == 0x7f)
}

/// 1-based line number of byte `offset`.
fn line_of(bytes: &[u8], offset: usize) -> usize {
    bytes[..offset.min(bytes.len())].iter().filter(|&&b| b == b'\n').count() + 1
}

/// Whether `c` separates tokens (ASCII whitespace, including vertical tab).
#[inline]
pub(crate) fn is_space(c: char) -> bool {
    c.is_ascii() && is_space_byte(c as u8)
}

/// [`is_space`] of a byte.
#[inline]
pub(crate) fn is_space_byte(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\r' | b'\n' | 0x0b | 0x0c)
}

/// Splits a line into tokens at ASCII whitespace.
#[inline]
pub(crate) fn tokens(line: &str) -> Tokens<'_> {
    Tokens { line, pos: 0, comment: false }
}

/// [`tokens`] of the part of a line before its first `#` (an OBJ comment).
#[inline]
pub(crate) fn tokens_before_comment(line: &str) -> Tokens<'_> {
    Tokens { line, pos: 0, comment: true }
}

/// The tokens of a line ([`tokens`]).
pub(crate) struct Tokens<'a> {
    line: &'a str,
    pos: usize,
    /// Whether a `#` ends the line.
    comment: bool,
}

impl<'a> Iterator for Tokens<'a> {
    type Item = &'a str;

    #[inline]
    fn next(&mut self) -> Option<&'a str> {
        let b = self.line.as_bytes();
        let mut i = self.pos;
        while i < b.len() && is_space_byte(b[i]) {
            i += 1;
        }
        let start = i;
        while i < b.len() && !is_space_byte(b[i]) && !(self.comment && b[i] == b'#') {
            i += 1;
        }
        // A comment ends the line: nothing after it is a token.
        self.pos = if i < b.len() && b[i] == b'#' && self.comment { b.len() } else { i };
        // Both ends sit next to an ASCII byte or at an end: always char boundaries.
        (start < i).then(|| self.line.get(start..i)).flatten()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reports_the_line_of_invalid_utf8_and_control_bytes() {
        assert_eq!(as_text(b"v 1 2 3\n\xff"), Err(MeshError::NotUtf8 { line: 2, offset: 8 }));
        assert_eq!(as_text(b"v 1\n\nf\x00"), Err(MeshError::BinaryGarbage { line: 3, byte: 0 }));
        assert_eq!(as_text(b"\xEF\xBB\xBFv 1 2 3\r\n"), Ok("v 1 2 3\r\n"));
        assert_eq!(as_text(b"\xEF\xBB\xBF\xC0"), Err(MeshError::NotUtf8 { line: 1, offset: 3 }));
        assert_eq!(tokens(" a\tb\x0bc  ").collect::<Vec<_>>(), ["a", "b", "c"]);
        // NBSP is not a separator: it stays inside the token, sliced at ASCII boundaries.
        assert_eq!(tokens("\u{a0}o").collect::<Vec<_>>(), ["\u{a0}o"]);
        assert_eq!(tokens("  ").next(), None);
        for (line, want) in [
            ("v 1 2 # c", &["v", "1", "2"][..]),
            ("v 1#2 3", &["v", "1"]),
            ("#v 1", &[]),
            ("f 1 2 3#", &["f", "1", "2", "3"]),
            ("  # only", &[]),
        ] {
            let plain: Vec<&str> = tokens(line.split('#').next().unwrap_or("")).collect();
            assert_eq!(tokens_before_comment(line).collect::<Vec<_>>(), want, "{line:?}");
            assert_eq!(plain, want, "{line:?}");
        }
    }

    /// The control bytes are exactly those below 0x20 other than tab, LF, VT, FF and CR,
    /// and DEL.
    #[test]
    fn the_control_bytes_are_the_listed_ones() {
        for b in 0..=255u8 {
            let want = (b < 0x20 && !matches!(b, b'\t' | b'\n' | 0x0b | 0x0c | b'\r')) || b == 0x7f;
            assert_eq!(is_control(b), want, "{b:#x}");
        }
    }

    /// The block-wise scan finds exactly the byte the plain scan finds, wherever it sits.
    #[test]
    fn the_block_wise_control_scan_agrees_with_the_plain_one() {
        // Two whole blocks and a remainder.
        let base: Vec<u8> = b"v 0.5 -1e3 2\r\n\tf 1 2 3\x0b\x0c \xc3\xa9\n".repeat(6);
        for bad in [0u8, 1, 8, 0x0e, 0x1f, 0x7f] {
            for at in 0..base.len() {
                let mut b = base.clone();
                b[at] = bad;
                let plain = b.iter().position(|&c| is_control(c));
                assert_eq!(first_control(&b), plain, "byte {bad:#x} at {at}");
                // A later one in the same block or the next does not hide it.
                for later in [at + 1, at + 7, at + CONTROL_BLOCK] {
                    if let Some(x) = b.get_mut(later) {
                        *x = 0x01;
                    }
                }
                assert_eq!(first_control(&b), Some(at), "byte {bad:#x} at {at}, more after");
            }
        }
        for c in 0..=255u8 {
            let b = [b'a', b'b', b'c', c, b'd', b'e', b'f', b'g', b'h', c];
            assert_eq!(first_control(&b), b.iter().position(|&x| is_control(x)), "{c:#x}");
        }
    }

    /// A text longer than a piece is scanned in pieces in parallel; the first control byte
    /// of the whole text is found wherever it and later ones sit (at piece edges, in a late
    /// piece after a clean early one), on a pool of one thread and of three.
    #[test]
    fn the_piecewise_control_scan_finds_the_first_byte() {
        let line = b"v 0.015719999999999998 -0.5 2\n";
        let base: Vec<u8> = line.iter().copied().cycle().take(5 * CONTROL_PIECE + 123).collect();
        let n = base.len();
        let cases: [&[usize]; 7] = [
            &[],
            &[0],
            &[CONTROL_PIECE - 1, CONTROL_PIECE],
            &[CONTROL_PIECE, 3 * CONTROL_PIECE + 5],
            &[4 * CONTROL_PIECE + 7, 2 * CONTROL_PIECE + 1],
            &[n - 1],
            &[3 * CONTROL_PIECE - 1, n - 1, 17],
        ];
        for threads in [1, 3] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            for at in cases {
                let mut b = base.clone();
                for &i in at {
                    b[i] = 0x01;
                }
                let want = at.iter().copied().min();
                assert_eq!(pool.install(|| first_control(&b)), want, "{at:?}, {threads} threads");
                assert_eq!(first_control_in(&b), want, "{at:?}, one pass");
            }
        }
    }
}
