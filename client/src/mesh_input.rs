//! Reading a mesh named on the command line: a file, a device (`/dev/zero`), a pipe,
//! stdin (`-`), or `example:NAME`. Every read streams under the same byte limit as an
//! upload (the coordinator's default `--max-upload-bytes`, 64 MiB) and stops at the limit,
//! so an endless input is refused at once in bounded memory; the format a file's
//! extension declares is checked against its bytes.

use std::io::Read;
use std::path::Path;

use anyhow::{Context, anyhow};
use planner::mesh::{Declared, MeshFormat};

use crate::exit::Failure;

/// The largest mesh accepted, bytes: the planner's file limit, also the default upload limit.
pub(crate) fn max_bytes() -> usize {
    planner::mesh::Limits::default().max_bytes
}

/// `limit` bytes in words: `67108864 bytes (64 MiB)`.
fn limit_words(limit: usize) -> String {
    if limit.is_multiple_of(1 << 20) {
        format!("{limit} bytes ({} MiB)", limit >> 20)
    } else {
        format!("{limit} bytes")
    }
}

fn too_large(what: &str, limit: usize) -> Failure {
    Failure::Refused(anyhow!(
        "{what} is larger than the limit of {} (the default --max-upload-bytes of a \
         coordinator); reading stopped there",
        limit_words(limit)
    ))
}

/// Reads at most `limit` bytes of `r`; `None` when there is more.
fn read_limited(r: impl Read, limit: usize, hint: usize) -> std::io::Result<Option<Vec<u8>>> {
    let mut out = Vec::with_capacity(hint.min(limit).saturating_add(1));
    r.take(limit as u64 + 1).read_to_end(&mut out)?;
    Ok((out.len() <= limit).then_some(out))
}

/// The bytes of the mesh at `path` (`-` is stdin), at most `limit` of them.
pub(crate) fn read_mesh(path: &Path, limit: usize) -> Result<Vec<u8>, Failure> {
    if let Some(name) = path.to_str().and_then(|s| s.strip_prefix("example:")) {
        return crate::examples::example(name).map(|m| m.to_obj().into_bytes()).ok_or_else(|| {
            Failure::Usage(anyhow!(
                "unknown example {:?}: expected one of {}",
                planner::display::excerpt(name, 40),
                crate::examples::NAMES.join(", ")
            ))
        });
    }
    if path.as_os_str() == "-" {
        let stdin = std::io::stdin().lock();
        return read_limited(stdin, limit, 0)
            .context("cannot read stdin")
            .map_err(Failure::Usage)?
            .ok_or_else(|| too_large("stdin", limit));
    }
    let file = std::fs::File::open(path)
        .with_context(|| format!("cannot read {}", path.display()))
        .map_err(Failure::Usage)?;
    let meta = file
        .metadata()
        .with_context(|| format!("cannot read {}", path.display()))
        .map_err(Failure::Usage)?;
    // A regular file's size is known: refuse it before reading. Devices and pipes report
    // 0 (or nothing useful): the read itself stops at the limit.
    let size = if meta.is_file() { meta.len() } else { 0 };
    if size > limit as u64 {
        return Err(too_large(&format!("{} ({size} bytes)", path.display()), limit));
    }
    if let Some(bytes) = read_halves(&file, size) {
        return Ok(bytes);
    }
    read_limited(file, limit, size as usize)
        .with_context(|| format!("cannot read {}", path.display()))
        .map_err(Failure::Usage)?
        .ok_or_else(|| too_large(&path.display().to_string(), limit))
}

/// Files at least this large are read in two halves at once (each thread takes the page
/// faults of its own half of the buffer).
const SPLIT_READ_BYTES: u64 = 1 << 20;

/// A regular file of `size` bytes (already within the limit) read in two halves in
/// parallel; `None` when it is small, or when it turned out not to be `size` bytes long
/// (the caller then reads it as a stream, which settles the limit and any error).
#[cfg(unix)]
fn read_halves(file: &std::fs::File, size: u64) -> Option<Vec<u8>> {
    use std::os::unix::fs::FileExt;
    if size < SPLIT_READ_BYTES {
        return None;
    }
    let len = usize::try_from(size).ok()?;
    let mut out = vec![0u8; len];
    let (a, b) = out.split_at_mut(len / 2);
    let at = a.len() as u64;
    let mut first = move || file.read_exact_at(a, 0);
    let second = move || file.read_exact_at(b, at);
    // Inside a pool (`hash` and `plan` read inside theirs) its threads read; elsewhere one
    // scoped thread takes the second half.
    let (ra, rb) = if rayon::current_thread_index().is_some() {
        rayon::join(first, second)
    } else {
        std::thread::scope(|s| {
            let other = s.spawn(second);
            (first(), other.join().unwrap_or_else(|_| Err(std::io::ErrorKind::Other.into())))
        })
    };
    let whole = ra.is_ok() && rb.is_ok();
    // Nothing past the end: the file did not grow since its size was read.
    let ended = whole && matches!(file.read_at(&mut [0u8; 1], size), Ok(0));
    ended.then_some(out)
}

#[cfg(not(unix))]
fn read_halves(_: &std::fs::File, _: u64) -> Option<Vec<u8>> {
    None
}

/// The format a path declares: `.obj` is OBJ, `.stl` is STL (binary or ASCII, told by the
/// bytes), `example:NAME` is OBJ; anything else (stdin, no extension) is detected.
pub(crate) fn declared_format(path: &Path) -> Option<Declared> {
    if path.to_str().is_some_and(|s| s.starts_with("example:")) {
        return Some(Declared::Obj);
    }
    Declared::from_extension(path)
}

/// The format to load `bytes` of `path` with: the declared one checked against the
/// content (a mismatch is refused naming both), or `None` to detect.
pub(crate) fn format_of(path: &Path, bytes: &[u8]) -> Result<Option<MeshFormat>, Failure> {
    declared_format(path)
        .map(|d| d.resolve(bytes))
        .transpose()
        .with_context(|| format!("{} was refused", path.display()))
        .map_err(Failure::Refused)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_stop_one_byte_past_the_limit() {
        assert_eq!(read_limited(&b"abcd"[..], 4, 0).unwrap(), Some(b"abcd".to_vec()));
        assert_eq!(read_limited(&b"abcde"[..], 4, 0).unwrap(), None);
        let endless = std::io::repeat(0);
        assert_eq!(read_limited(endless, 1000, 0).unwrap(), None);
        assert_eq!(limit_words(64 << 20), "67108864 bytes (64 MiB)");
        assert_eq!(limit_words(1000), "1000 bytes");
    }

    /// A large file read in halves is the file, byte for byte; one that is not the size it
    /// was said to be is left to the stream reading.
    #[test]
    fn a_file_read_in_halves_is_the_whole_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("big.obj");
        let bytes: Vec<u8> =
            (0..3_000_001u32).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8).collect();
        std::fs::write(&path, &bytes).unwrap();
        assert_eq!(read_mesh(&path, max_bytes()).unwrap(), bytes);
        let file = std::fs::File::open(&path).unwrap();
        assert_eq!(read_halves(&file, bytes.len() as u64).as_deref(), Some(&bytes[..]));
        assert_eq!(read_halves(&file, bytes.len() as u64 - 1), None, "the file is longer");
        assert_eq!(read_halves(&file, bytes.len() as u64 + 1), None, "the file is shorter");
        assert_eq!(read_halves(&file, 1000), None, "small files are streamed");
        // Inside a pool (as `hash` and `plan` read) its threads read the halves.
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let inside = pool.install(|| read_halves(&file, bytes.len() as u64));
        assert_eq!(inside.as_deref(), Some(&bytes[..]));
        let shorter = pool.install(|| read_halves(&file, bytes.len() as u64 + 1));
        assert_eq!(shorter, None, "the file is shorter (in a pool)");
    }
}
