//! The `dnaas` binary's input and output edges, run as a user runs it: a mesh read from a
//! device, a pipe or stdin stops at the upload byte limit (fast, in bounded memory) with a
//! message naming the limit; a closed stdout (`| head`) ends the command quietly; messages
//! say a reason once, write numbers compactly and never suggest the unit already in use.

use std::io::Write;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const DNAAS: &str = env!("CARGO_BIN_EXE_dnaas");

/// The mesh byte limit, as `dnaas` reports it (the default `--max-upload-bytes`).
const LIMIT: &str = "67108864";

/// A memory cap for the child (KiB of address space): far above what a 64 MiB read needs,
/// far below what reading an endless input would take.
const ADDRESS_SPACE_KIB: u64 = 2 << 20;

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `dnaas ARGS` under an address-space cap, stdin from `stdin`.
fn capped(args: &[&str], stdin: Stdio) -> Child {
    Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -v {ADDRESS_SPACE_KIB} && exec \"$0\" \"$@\""))
        .arg(DNAAS)
        .args(args)
        .stdin(stdin)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run dnaas")
}

/// Waits at most `limit` for `child`; kills it and fails the test when it takes longer.
fn finish_within(mut child: Child, limit: Duration, what: &str) -> (Output, Duration) {
    let start = Instant::now();
    loop {
        if child.try_wait().expect("wait").is_some() {
            return (child.wait_with_output().expect("output"), start.elapsed());
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let o = child.wait_with_output().expect("output");
            panic!("{what} still running after {limit:?}; stderr: {}", stderr(&o));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn assert_refused_at_the_limit(o: &Output, took: Duration, what: &str) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(1), "{what}: {err}");
    assert!(err.contains(LIMIT) && err.contains("64 MiB"), "{what}: no limit named: {err}");
    assert!(!err.contains("panicked"), "{what}: {err}");
    println!("{what}: refused in {took:?}");
}

#[test]
fn an_endless_device_is_refused_at_the_byte_limit_in_bounded_memory() {
    for args in [["hash", "/dev/zero", ""], ["plan", "/dev/zero", "--local"]] {
        let args: Vec<&str> = args.into_iter().filter(|a| !a.is_empty()).collect();
        let child = capped(&args, Stdio::null());
        let (o, took) = finish_within(child, Duration::from_secs(30), &args.join(" "));
        assert_refused_at_the_limit(&o, took, &args.join(" "));
    }
}

/// Writes an endless OBJ-looking stream into `w` until the reader goes away.
fn feed_forever(mut w: impl Write + Send + 'static) -> std::thread::JoinHandle<u64> {
    std::thread::spawn(move || {
        let chunk = "v 0 0 0\n".repeat(8192);
        let mut sent = 0u64;
        while w.write_all(chunk.as_bytes()).is_ok() {
            sent += chunk.len() as u64;
        }
        sent
    })
}

#[test]
fn an_endless_pipe_on_stdin_is_refused_at_the_byte_limit() {
    for path in ["-", "/dev/stdin"] {
        let mut child = capped(&["hash", path], Stdio::piped());
        let feeder = feed_forever(child.stdin.take().unwrap());
        let (o, took) = finish_within(child, Duration::from_secs(30), &format!("hash {path}"));
        assert_refused_at_the_limit(&o, took, &format!("hash {path} (endless pipe)"));
        let sent = feeder.join().unwrap();
        // It stopped reading at the limit: the feeder got no further than the limit plus
        // what the pipe buffers.
        assert!(sent < (64 << 20) + (8 << 20), "{path}: {sent} bytes were consumed");
    }
}

#[test]
fn a_mesh_on_stdin_hashes_like_the_file() {
    let file = Command::new(DNAAS).args(["hash", "example:box"]).output().unwrap();
    assert_eq!(file.status.code(), Some(0));
    let obj = planner::shapes::cuboid(0.03, 0.045, 0.1).to_obj();
    let mut child = Command::new(DNAAS)
        .args(["hash", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(obj.as_bytes()).unwrap();
    let (o, _) = finish_within(child, Duration::from_secs(30), "hash -");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(o.stdout, file.stdout);
}

/// `dnaas ... | head`: stdout's reader is gone before the command writes.
fn with_closed_stdout(args: &[&str]) -> Output {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let child = Command::new(DNAAS)
        .args(args)
        .stdout(writer)
        .stderr(Stdio::piped())
        .spawn()
        .expect("run dnaas");
    finish_within(child, Duration::from_secs(60), &args.join(" ")).0
}

#[test]
fn a_closed_stdout_ends_the_command_quietly() {
    for args in [
        &["hash", "example:box"][..],
        &["plan", "example:box", "--local", "--grasps", "5", "--samples", "2"][..],
    ] {
        let o = with_closed_stdout(args);
        let err = stderr(&o);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(!err.contains("error"), "{args:?}: {err}");
        assert_eq!(o.status.code(), Some(0), "{args:?}: {err}");
    }
}

#[test]
fn a_reason_is_printed_once() {
    let dir = tempfile::tempdir().unwrap();
    let tri = dir.path().join("triangle.obj");
    std::fs::write(&tri, "v 0 0 0\nv 0.01 0 0\nv 0 0.01 0\nf 1 2 3\n").unwrap();
    let o = Command::new(DNAAS).args(["plan", tri.to_str().unwrap(), "--local"]).output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let reason = "needs at least 4 points";
    assert_eq!(err.matches(reason).count(), 1, "{err}");
}

#[test]
fn huge_numbers_are_written_compactly() {
    for args in [
        &["plan", "example:box", "--local", "--gripper-width", "1e300"][..],
        &["plan", "example:box", "--local", "--com", "1e300,0,0"][..],
    ] {
        let o = Command::new(DNAAS).args(args).output().unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains("1e300"), "{err}");
        assert!(err.len() < 200, "{} chars: {err}", err.len());
    }
}

#[test]
fn the_unit_hint_does_not_suggest_the_unit_in_use() {
    let dir = tempfile::tempdir().unwrap();
    let tiny = dir.path().join("tiny.obj");
    std::fs::write(&tiny, planner::shapes::cuboid(1e-5, 1e-5, 1e-5).to_obj()).unwrap();
    let o = Command::new(DNAAS)
        .args(["plan", tiny.to_str().unwrap(), "--local", "--grasps", "2", "--samples", "2"])
        .output()
        .unwrap();
    let err = stderr(&o);
    assert!(err.contains("tiny"), "{err}");
    assert!(!err.contains("--units m?"), "{err}");
}
