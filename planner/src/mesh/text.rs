//! Text-file preconditions shared by the OBJ and ASCII STL parsers: valid UTF-8, no control
//! bytes (binary garbage), an optional byte-order mark; and ASCII-whitespace tokenising that
//! only ever slices at ASCII bytes (so no char-boundary panic is possible).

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
    if let Some(pos) = bytes.iter().position(|&b| is_control(b)) {
        return Err(MeshError::BinaryGarbage { line: line_of(bytes, pos), byte: bytes[pos] });
    }
    Ok(text)
}

/// Control bytes that never appear in a text mesh file.
fn is_control(b: u8) -> bool {
    (b < 0x20 && !matches!(b, b'\t' | b'\n' | 0x0b | 0x0c | b'\r')) || b == 0x7f
}

/// 1-based line number of byte `offset`.
fn line_of(bytes: &[u8], offset: usize) -> usize {
    bytes[..offset.min(bytes.len())].iter().filter(|&&b| b == b'\n').count() + 1
}

/// Whether `c` separates tokens (ASCII whitespace, including vertical tab).
#[inline]
pub(crate) fn is_space(c: char) -> bool {
    matches!(c, ' ' | '\t' | '\r' | '\n' | '\x0b' | '\x0c')
}

/// Splits a line into tokens at ASCII whitespace.
#[inline]
pub(crate) fn tokens(line: &str) -> impl Iterator<Item = &str> {
    line.split(is_space).filter(|t| !t.is_empty())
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
    }
}
