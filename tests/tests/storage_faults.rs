//! Storage faults with real processes and real file systems: a second coordinator on the
//! same `--db`, a full disk (a real tmpfs of a few MB filled with a filler file, then
//! freed), a directory the coordinator may not use (EACCES), a missing parent, and a copy of
//! a database damaged by truncation and bit flips.
//!
//! The tmpfs tests need root (to mount); without it they print SKIP, except under CI
//! (`CI=true`), where not being able to mount fails them. Every mount is unmounted when its
//! test ends, also on failure.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use dnaas_tests::{Cluster, bin, free_port, wait_output};

const T: Duration = Duration::from_secs(180);

/// A tmpfs mounted for one test; unmounted on drop.
struct Tmpfs {
    dir: tempfile::TempDir,
}

impl Tmpfs {
    /// Mounts a tmpfs of `size` (e.g. "8m"), or explains why not (`None` = skip).
    fn mount(size: &str) -> Option<Tmpfs> {
        let dir = tempfile::tempdir().expect("tempdir");
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir.path())
            .stderr(Stdio::piped())
            .output();
        match ok {
            Ok(o) if o.status.success() => Some(Tmpfs { dir }),
            other => {
                let why = match other {
                    Ok(o) => String::from_utf8_lossy(&o.stderr).into_owned(),
                    Err(e) => e.to_string(),
                };
                assert!(
                    std::env::var("CI").as_deref() != Ok("true"),
                    "cannot mount a tmpfs under CI (the storage-fault tests need root): {why}"
                );
                eprintln!("SKIP: cannot mount a tmpfs (needs root): {why}");
                None
            }
        }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// Fills the file system with `filler` until it refuses more (ENOSPC).
    fn fill(&self) {
        let mut f = std::fs::File::create(self.path("filler")).expect("filler");
        let chunk = vec![0xa5u8; 64 << 10];
        loop {
            match f.write_all(&chunk) {
                Ok(()) => {}
                Err(e) if e.raw_os_error() == Some(28) => break,
                Err(e) => panic!("filling the tmpfs: {e}"),
            }
        }
        // Single bytes too, so not even a partial page is left.
        while f.write_all(&[0]).is_ok() {}
        let _ = f.sync_all();
    }

    fn free(&self) {
        std::fs::remove_file(self.path("filler")).expect("remove filler");
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(self.dir.path()).status();
    }
}

/// A minimal HTTP/1.1 exchange: `(status, body)`.
fn http(port: u16, method: &str, path: &str, body: &[u8]) -> (u16, String) {
    let mut s = TcpStream::connect(("127.0.0.1", port)).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    let head = format!(
        "{method} {path} HTTP/1.1\r\nhost: x\r\nconnection: close\r\ncontent-length: {}\r\n\r\n",
        body.len()
    );
    s.write_all(head.as_bytes()).unwrap();
    s.write_all(body).unwrap();
    let mut out = Vec::new();
    if let Err(e) = s.read_to_end(&mut out) {
        panic!(
            "{method} {path}: reading the reply: {e}; got so far: {:?}",
            String::from_utf8_lossy(&out)
        );
    }
    let text = String::from_utf8_lossy(&out).into_owned();
    let status = text.split(' ').nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    let body = text.split_once("\r\n\r\n").map(|(_, b)| b.to_string()).unwrap_or_default();
    // Chunked bodies: the JSON is the longest line.
    let body = if body.trim_start().starts_with('{') || body.trim_start().starts_with('[') {
        body
    } else {
        body.lines().max_by_key(|l| l.len()).unwrap_or("").to_string()
    };
    (status, body)
}

fn json(body: &str) -> serde_json::Value {
    serde_json::from_str(body).unwrap_or_else(|e| panic!("not JSON ({e}): {body}"))
}

/// An OBJ box of the example's size (12 faces).
fn box_obj(scale: f64) -> String {
    let (x, y, z) = (0.03 * scale / 2.0, 0.045 * scale / 2.0, 0.1 * scale / 2.0);
    let mut s = String::new();
    for (a, b, c) in [
        (-x, -y, -z),
        (x, -y, -z),
        (x, y, -z),
        (-x, y, -z),
        (-x, -y, z),
        (x, -y, z),
        (x, y, z),
        (-x, y, z),
    ] {
        s += &format!("v {a} {b} {c}\n");
    }
    s += "f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";
    s
}

/// A closed UV sphere of radius `r` with `n` rings (about 2n² faces): a mesh too big to
/// fit in a full disk's last page.
fn sphere_obj(r: f64, n: usize) -> String {
    let mut s = format!("v 0 0 {r}\n");
    let seg = 2 * n;
    for i in 1..n {
        let th = std::f64::consts::PI * i as f64 / n as f64;
        for j in 0..seg {
            let ph = 2.0 * std::f64::consts::PI * j as f64 / seg as f64;
            s += &format!(
                "v {} {} {}\n",
                r * th.sin() * ph.cos(),
                r * th.sin() * ph.sin(),
                r * th.cos()
            );
        }
    }
    s += &format!("v 0 0 {}\n", -r);
    let ring = |i: usize, j: usize| 2 + (i - 1) * seg + (j % seg);
    let south = 2 + (n - 1) * seg;
    for j in 0..seg {
        s += &format!("f 1 {} {}\n", ring(1, j), ring(1, j + 1));
    }
    for i in 1..n - 1 {
        for j in 0..seg {
            let (a, b, c, d) = (ring(i, j), ring(i, j + 1), ring(i + 1, j), ring(i + 1, j + 1));
            s += &format!("f {a} {c} {d}\nf {a} {d} {b}\n");
        }
    }
    for j in 0..seg {
        s += &format!("f {south} {} {}\n", ring(n - 1, j + 1), ring(n - 1, j));
    }
    s
}

fn upload(port: u16, obj: &str) -> String {
    let (st, body) = http(port, "POST", "/api/v1/meshes?format=obj", obj.as_bytes());
    assert_eq!(st, 201, "upload: {body}");
    json(&body)["mesh_hash"].as_str().unwrap().to_string()
}

fn post_job(port: u16, mesh: &str, seed: u64) -> (u16, String, Duration) {
    let t = Instant::now();
    let body = format!(r#"{{"mesh_hash":"{mesh}","params":{{"seed":{seed},"grasps":5}}}}"#);
    let (st, b) = http(port, "POST", "/api/v1/jobs", body.as_bytes());
    (st, b, t.elapsed())
}

/// Posts a job and waits until it is done: its id.
fn plan_done(port: u16, mesh: &str, seed: u64) -> String {
    let (st, body, _) = post_job(port, mesh, seed);
    assert_eq!(st, 202, "{body}");
    let job = json(&body)["job_id"].as_str().unwrap().to_string();
    wait_done(port, &job);
    job
}

fn wait_done(port: u16, job: &str) {
    let deadline = Instant::now() + T;
    loop {
        let (st, body) = http(port, "GET", &format!("/api/v1/jobs/{job}"), b"");
        if st == 200 {
            match json(&body)["state"].as_str() {
                Some("done") => return,
                Some("failed") | Some("cancelled") => panic!("job {job} ended badly: {body}"),
                _ => {}
            }
        }
        assert!(Instant::now() < deadline, "job {job} did not finish: {st} {body}");
        std::thread::sleep(Duration::from_millis(100)); // ok: poll interval
    }
}

fn is_storage_full(status: u16, body: &str) -> bool {
    status == 507 && json(body)["error"]["code"] == "storage_full"
}

fn assert_clear_refusal(status: u16, body: &str, what: &str) {
    assert!(
        is_storage_full(status, body),
        "{what}: expected 507 storage_full, got {status} {body}"
    );
    let msg = json(body)["error"]["message"].as_str().unwrap_or("").to_string();
    assert!(msg.contains("full"), "{what}: unclear message {msg:?}");
    assert!(!msg.contains("Os {") && !msg.contains("shutting down"), "{what}: {msg:?}");
}

fn corrupt_copies(dir: &Path) -> Vec<PathBuf> {
    // Only `dir`'s own (`<name>.corrupt-N`): another database beside it may have been moved
    // aside before.
    let own = format!("{}.corrupt", dir.file_name().unwrap().to_string_lossy());
    std::fs::read_dir(dir.parent().unwrap())
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with(&own)))
        .collect()
}

#[test]
fn a_second_coordinator_on_the_same_db_refuses_to_start_and_touches_nothing() {
    let mut c = Cluster::new();
    c.start_coordinator(&["--workers", "1"]);
    let out = c.path("a.json");
    let o = c.client(
        &[
            "submit",
            "example:box",
            "--seed",
            "1",
            "--grasps",
            "5",
            "--wait",
            "--out",
            out.to_str().unwrap(),
        ],
        T,
    );
    assert_eq!(o.code(), 0, "{}", o.stderr);
    let first = std::fs::read(&out).unwrap();

    let second = Command::new(bin("dnaas-coordinator"))
        .args(["--listen", &format!("tcp/127.0.0.1:{}", free_port()), "--no-http", "--db"])
        .arg(&c.db)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let o = wait_output(second, Duration::from_secs(60), "second coordinator");
    assert_eq!(o.code(), 2, "the second coordinator did not refuse: {}", o.stderr);
    assert!(o.stderr.contains("in use by another process"), "cause not named: {}", o.stderr);
    assert!(o.stderr.contains(&c.db.display().to_string()), "path not named: {}", o.stderr);
    assert!(corrupt_copies(&c.db).is_empty(), "the live database was moved aside");

    // The first coordinator still owns its database: reads and new jobs work, and survive a
    // restart.
    let again = c.path("b.json");
    let o = c.client(
        &[
            "submit",
            "example:box",
            "--seed",
            "1",
            "--grasps",
            "5",
            "--wait",
            "--out",
            again.to_str().unwrap(),
        ],
        T,
    );
    assert_eq!(o.code(), 0, "{}", o.stderr);
    assert!(o.stderr.contains("cached"), "the first coordinator lost its cache: {}", o.stderr);
    let o = c.client(&["submit", "example:box", "--seed", "2", "--grasps", "5", "--wait"], T);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    c.kill_coordinator();
    c.restart_coordinator();
    let after = c.path("c.json");
    let o = c.client(
        &[
            "submit",
            "example:box",
            "--seed",
            "1",
            "--grasps",
            "5",
            "--wait",
            "--out",
            after.to_str().unwrap(),
        ],
        T,
    );
    assert!(o.stderr.contains("cached"), "{}", o.stderr);
    assert_eq!(std::fs::read(&after).unwrap(), first);
}

#[test]
fn a_full_disk_is_refused_clearly_nothing_undurable_is_acknowledged_and_it_recovers() {
    let Some(fs) = Tmpfs::mount("8m") else { return };
    let mut c = Cluster::new();
    c.db = fs.path("db");
    let port = free_port();
    c.http_port = Some(port);
    c.start_coordinator(&["--workers", "1"]);
    let mesh = upload(port, &box_obj(1.0));
    let (st, body, _) = post_job(port, &mesh, 1);
    assert_eq!(st, 202, "{body}");
    let mut acked = vec![json(&body)["job_id"].as_str().unwrap().to_string()];
    wait_done(port, &acked[0]);

    fs.fill();
    // Submissions: each answered within 2 s; the first that cannot be made durable is a
    // clear 507, never a 503 "shutting down" or a hang; acknowledged ones are recorded.
    let mut refused = false;
    for seed in 100..140 {
        let (st, body, took) = post_job(port, &mesh, seed);
        assert!(took < Duration::from_secs(2), "a submission on a full disk took {took:?}");
        if st == 202 {
            acked.push(json(&body)["job_id"].as_str().unwrap().to_string());
            continue;
        }
        assert_clear_refusal(st, &body, "POST /api/v1/jobs");
        refused = true;
        break;
    }
    assert!(refused, "40 submissions on a full disk were all accepted");
    // An upload that cannot be stored: 507 too, with words, not a Rust debug string.
    let t = Instant::now();
    let (st, body) =
        http(port, "POST", "/api/v1/meshes?format=obj", sphere_obj(0.04, 40).as_bytes());
    assert!(t.elapsed() < Duration::from_secs(2), "the upload took {:?}", t.elapsed());
    assert_clear_refusal(st, &body, "POST /api/v1/meshes");
    // The CLI over zenoh: exit 1 with the same code.
    let o = c.client(&["submit", "example:box", "--seed", "77", "--grasps", "5"], T);
    assert_eq!(o.code(), 1, "{}", o.stderr);
    assert!(o.stderr.contains("storage_full"), "{}", o.stderr);
    // No job is reported done unless its grasp set can be read.
    for job in &acked {
        let (st, body) = http(port, "GET", &format!("/api/v1/jobs/{job}"), b"");
        if st == 200 && json(&body)["state"] == "done" {
            let (st, b) = http(port, "GET", &format!("/api/v1/jobs/{job}/grasps"), b"");
            assert_eq!(st, 200, "job {job} is done but its grasp set is not readable: {b}");
        }
    }

    // Space returns: the coordinator recovers by itself.
    fs.free();
    let deadline = Instant::now() + Duration::from_secs(30);
    let job = loop {
        let (st, body, _) = post_job(port, &mesh, 500);
        if st == 202 {
            break json(&body)["job_id"].as_str().unwrap().to_string();
        }
        assert!(Instant::now() < deadline, "no recovery after space returned: {st} {body}");
        std::thread::sleep(Duration::from_millis(200)); // ok: poll interval
    };
    acked.push(job);
    for job in &acked {
        wait_done(port, job);
        let (st, b) = http(port, "GET", &format!("/api/v1/jobs/{job}/grasps"), b"");
        assert_eq!(st, 200, "acknowledged job {job}: {b}");
    }
    // No ghosts: every job the coordinator knows was acknowledged to a client.
    let (_, body) = http(port, "GET", "/api/v1/jobs", b"");
    for j in json(&body)["jobs"].as_array().unwrap() {
        let id = j["job_id"].as_str().unwrap();
        assert!(acked.iter().any(|a| a == id), "job {id} runs but was never acknowledged: {body}");
    }
    assert!(corrupt_copies(&c.db).is_empty(), "the database was moved aside");
    let (st, _) = http(port, "POST", "/api/v1/meshes?format=obj", sphere_obj(0.04, 20).as_bytes());
    assert_eq!(st, 201, "uploads work again");
}

/// sled 0.34 wedges when a value large enough for its blob files cannot be written (every
/// later flush, also the one on closing, waits forever): the coordinator stored meshes,
/// grasp sets and sampling results that large, so one upload on a full disk made recovery
/// hang. The store now splits long values into small parts; this failed (the reopen never
/// returned) before.
#[test]
fn a_long_value_refused_by_a_full_disk_leaves_the_store_reopenable() {
    use coordinator::store::{FaultKind, SledStore, Storage, StoreConfig};
    use planner::mesh::MeshHash;

    let Some(fs) = Tmpfs::mount("16m") else { return };
    let cfg = StoreConfig::new(fs.path("db"));
    let (store, _) = SledStore::open(&cfg).expect("open");
    store.next_epoch().expect("epoch");
    let big: Vec<u8> =
        (0..1u32 << 20).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8).collect();
    fs.fill();
    let hash = MeshHash([7; 32]);
    let e = store.put_mesh(&hash, &big).and_then(|()| store.flush()).expect_err("a full disk");
    assert_eq!(e.kind(), FaultKind::Full, "{e}");
    fs.free();
    // The coordinator retries a failed reopen every 500 ms; CI once saw the first attempt
    // right after the space came back report "no space left" (not reproduced in 36 runs
    // here), so this retries the same way. What it guards against is a reopen that never
    // returns: every attempt must come back, and one must succeed within 10 s.
    let t = Instant::now();
    let mut attempts = 0;
    loop {
        attempts += 1;
        match store.reopen() {
            Ok(()) => break,
            Err(e) if t.elapsed() < Duration::from_secs(10) => {
                eprintln!("reopen attempt {attempts} after {:?}: {e}", t.elapsed());
                std::thread::sleep(Duration::from_millis(500)); // ok: the coordinator's retry interval
            }
            Err(e) => {
                panic!("no reopen within 10 s of the space returning ({attempts} tries): {e}")
            }
        }
    }
    store.put_mesh(&hash, &big).expect("the write after recovery");
    store.flush().expect("flush");
    assert_eq!(store.get_mesh(&hash).expect("read"), Some(big));
    let blobs = std::fs::read_dir(cfg.dir.join("blobs")).map(|r| r.count()).unwrap_or(0);
    assert_eq!(blobs, 0, "sled wrote blob files");
}

#[test]
fn a_restart_on_a_full_disk_keeps_the_database_and_comes_back_when_space_returns() {
    let Some(fs) = Tmpfs::mount("8m") else { return };
    let mut c = Cluster::new();
    c.db = fs.path("db");
    let port = free_port();
    c.http_port = Some(port);
    c.start_coordinator(&["--workers", "1"]);
    let mesh = upload(port, &box_obj(1.0));
    let job = plan_done(port, &mesh, 3);
    let (_, before) = http(port, "GET", &format!("/api/v1/jobs/{job}/grasps"), b"");
    c.kill_coordinator();

    fs.fill();
    let o = wait_output(
        Command::new(bin("dnaas-coordinator"))
            .args(["--listen", &format!("tcp/127.0.0.1:{}", free_port()), "--no-http", "--db"])
            .arg(&c.db)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
        Duration::from_secs(60),
        "coordinator on a full disk",
    );
    assert_eq!(o.code(), 2, "started on a full disk: {}", o.stderr);
    assert!(o.stderr.contains("no space left"), "cause not named: {}", o.stderr);
    assert!(o.stderr.contains(&c.db.display().to_string()), "path not named: {}", o.stderr);
    let last = o.stderr.lines().last().unwrap_or("");
    assert_eq!(last.matches("no space left").count(), 1, "the reason twice: {last}");
    assert!(corrupt_copies(&c.db).is_empty(), "the intact database was quarantined");

    fs.free();
    c.restart_coordinator();
    let (st, after) = http(port, "GET", &format!("/api/v1/jobs/{job}/grasps"), b"");
    assert_eq!(st, 200, "{after}");
    assert_eq!(json(&after), json(&before), "the grasp set changed");
    let (st, status) = http(port, "GET", &format!("/api/v1/jobs/{job}"), b"");
    assert_eq!(st, 200);
    let progress = json(&status)["progress"].clone();
    assert!(
        progress
            .as_array()
            .is_some_and(|a| a.iter().all(|p| p["done"] == p["total"] && p["total"] != 0)),
        "a finished job's progress after a restart: {progress}"
    );
}

/// Runs the coordinator on `db` and expects it to refuse with exit 2 naming `cause`.
fn expect_refusal(db: &Path, cause: &str, as_nobody: bool) {
    let mut cmd = Command::new(bin("dnaas-coordinator"));
    cmd.args(["--listen", &format!("tcp/127.0.0.1:{}", free_port()), "--no-http", "--db"])
        .arg(db)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    if as_nobody {
        use std::os::unix::process::CommandExt;
        cmd.uid(65534).gid(65534);
    }
    let o = wait_output(cmd.spawn().unwrap(), Duration::from_secs(60), "coordinator");
    assert_eq!(o.code(), 2, "expected a refusal ({cause}): {}", o.stderr);
    assert!(o.stderr.contains(cause), "cause {cause:?} not named: {}", o.stderr);
    assert!(o.stderr.contains(&db.display().to_string()), "path not named: {}", o.stderr);
}

fn is_root() -> bool {
    Command::new("id").arg("-u").output().is_ok_and(|o| o.stdout.starts_with(b"0\n"))
}

#[test]
fn an_unusable_directory_refuses_to_start_with_the_cause_and_the_path() {
    let dir = tempfile::tempdir().unwrap();
    // EACCES: a directory the coordinator's user may not enter.
    let locked = dir.path().join("private");
    std::fs::create_dir(&locked).unwrap();
    let db = locked.join("db");
    std::fs::create_dir(&db).unwrap();
    std::fs::write(db.join("keep"), b"data").unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&locked, std::fs::Permissions::from_mode(0o700)).unwrap();
    if is_root() {
        // Root passes permission checks: run the coordinator as nobody.
        std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
        expect_refusal(&db, "permission denied", true);
    } else {
        std::fs::set_permissions(&locked, std::fs::Permissions::from_mode(0o000)).unwrap();
        expect_refusal(&db, "permission denied", false);
        std::fs::set_permissions(&locked, std::fs::Permissions::from_mode(0o700)).unwrap();
    }
    assert_eq!(std::fs::read(db.join("keep")).unwrap(), b"data");
    assert!(corrupt_copies(&db).is_empty());
    // A missing parent directory, and a file where the directory should be.
    expect_refusal(&dir.path().join("no/such/db"), "does not exist", false);
    assert!(!dir.path().join("no").exists(), "a missing parent was created");
    let file = dir.path().join("file");
    std::fs::write(&file, b"x").unwrap();
    expect_refusal(&file, "not a directory", false);
    assert_eq!(std::fs::read(&file).unwrap(), b"x");
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let p = e.path();
        if p.is_dir() {
            copy_dir(&p, &to.join(e.file_name()));
        } else {
            std::fs::copy(&p, to.join(e.file_name())).unwrap();
        }
    }
}

/// Every regular file under `dir`, largest first.
fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(files(&p));
        } else {
            out.push(p);
        }
    }
    out.sort_by_key(|p| std::cmp::Reverse(std::fs::metadata(p).map(|m| m.len()).unwrap_or(0)));
    out
}

#[test]
fn only_a_really_corrupt_database_is_moved_aside_and_the_log_says_how_to_restore_it() {
    let mut c = Cluster::new();
    c.start_coordinator(&["--workers", "1"]);
    for seed in ["1", "2"] {
        let o = c.client(&["submit", "example:box", "--seed", seed, "--grasps", "5", "--wait"], T);
        assert_eq!(o.code(), 0, "{}", o.stderr);
    }
    // Stop it cleanly so the original is whole.
    signal_term_and_wait(&mut c);
    let original = files(&c.db)
        .into_iter()
        .map(|p| (p.clone(), std::fs::read(&p).unwrap()))
        .collect::<Vec<_>>();

    let mut quarantined = 0;
    // sled recovers from a torn or damaged log by itself (it opens, keeping what verifies):
    // those copies must not be moved aside. A garbled configuration is corruption it reports.
    for (name, damage) in
        [("truncated", 0u8), ("bit-flipped", 1u8), ("zeroed", 2u8), ("garbled-conf", 3u8)]
    {
        let copy = c.path(&format!("copy-{name}"));
        copy_dir(&c.db, &copy);
        if damage == 3 {
            std::fs::write(
                copy.join("conf"),
                b"segment_size: banana\nuse_compression: ?\n\0\0\0\0",
            )
            .unwrap();
        }
        for f in files(&copy).into_iter().filter(|_| damage < 3) {
            let mut bytes = std::fs::read(&f).unwrap();
            if bytes.len() < 16 || f.file_name().is_some_and(|n| n == "conf") {
                continue;
            }
            match damage {
                0 => bytes.truncate(bytes.len() / 3),
                1 => {
                    for i in (7..bytes.len()).step_by(97) {
                        bytes[i] ^= 0x10;
                    }
                }
                _ => bytes.iter_mut().skip(8).for_each(|b| *b = 0),
            }
            std::fs::write(&f, bytes).unwrap();
        }
        let log = c.path(&format!("{name}.log"));
        let mut child = Command::new(bin("dnaas-coordinator"))
            .args([
                "--listen",
                &format!("tcp/127.0.0.1:{}", free_port()),
                "--no-http",
                "--workers",
                "0",
                "--db",
            ])
            .arg(&copy)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap();
        // It starts (never a crash loop on a damaged cache) or refuses only with exit 2.
        let deadline = Instant::now() + Duration::from_secs(60);
        let started = loop {
            let text = std::fs::read_to_string(&log).unwrap_or_default();
            if text.contains("coordinator ready") {
                break true;
            }
            if let Some(st) = child.try_wait().unwrap() {
                panic!("{name}: the coordinator exited with {st}:\n{text}");
            }
            assert!(Instant::now() < deadline, "{name}: not ready:\n{text}");
            std::thread::sleep(Duration::from_millis(100)); // ok: poll interval
        };
        assert!(started);
        let _ = child.kill();
        let _ = child.wait();
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        let moved = corrupt_copies(&copy);
        if text.contains("corrupt") && text.contains("moved aside") {
            quarantined += 1;
            assert_eq!(moved.len(), 1, "{name}: {moved:?}");
            assert!(text.contains("To restore it"), "{name}: no restore hint:\n{text}");
        } else {
            assert!(moved.is_empty(), "{name}: moved aside without a corruption report:\n{text}");
        }
    }
    assert!(quarantined > 0, "no damaged copy was reported corrupt: the test proves nothing");
    // The original was never touched.
    for (p, bytes) in original {
        assert_eq!(std::fs::read(&p).unwrap(), bytes, "{} changed", p.display());
    }
}

/// A job record damaged on disk (a bad sector, a foreign write) does not stop the start: the
/// coordinator logs it, leaves that job out of the replay, answers its status naming the
/// damage, keeps the bytes as they were, and plans new jobs.
#[test]
fn a_damaged_job_record_is_reported_and_kept_and_the_coordinator_still_starts() {
    let mut c = Cluster::new();
    let port = free_port();
    c.http_port = Some(port);
    c.start_coordinator(&["--workers", "1"]);
    let mesh = upload(port, &box_obj(1.0));
    let kept = plan_done(port, &mesh, 1);
    let damaged = plan_done(port, &mesh, 2);
    signal_term_and_wait(&mut c);

    // Overwrite one job record, under sled's own key, with bytes that do not decode.
    let garbage = [1u8, 0xff, 0xfe, 0xfd, 0xfc];
    {
        let db = sled::open(&c.db).unwrap();
        let jobs = db.open_tree("jobs").unwrap();
        assert!(jobs.get(damaged.as_bytes()).unwrap().is_some(), "no record under the job's id");
        jobs.insert(damaged.as_bytes(), &garbage[..]).unwrap();
        db.flush().unwrap();
    }
    c.restart_coordinator();
    let log = c.coordinator_log();
    assert!(
        log.contains("a stored job record cannot be decoded") && log.contains(&damaged),
        "the damage is not in the log: {log}"
    );
    let (st, body) = http(port, "GET", &format!("/api/v1/jobs/{damaged}"), b"");
    assert_eq!(st, 500, "{body}");
    let msg = json(&body)["error"]["message"].as_str().unwrap_or_default().to_string();
    assert!(msg.contains("cannot be read") && msg.contains(&damaged), "{msg}");
    let (st, body) = http(port, "GET", &format!("/api/v1/jobs/{kept}"), b"");
    assert_eq!((st, json(&body)["state"].as_str()), (200, Some("done")), "{body}");
    plan_done(port, &mesh, 3);
    signal_term_and_wait(&mut c);
    let db = sled::open(&c.db).unwrap();
    let bytes = db.open_tree("jobs").unwrap().get(damaged.as_bytes()).unwrap().unwrap();
    assert_eq!(&bytes[..], &garbage[..], "the damaged record was rewritten");
    assert!(corrupt_copies(&c.db).is_empty(), "the database was moved aside");
}

fn signal_term_and_wait(c: &mut Cluster) {
    if let Some(mut ch) = c.coordinator.take() {
        dnaas_tests::signal(&ch, "TERM");
        let deadline = Instant::now() + Duration::from_secs(30);
        while ch.try_wait().unwrap().is_none() {
            assert!(Instant::now() < deadline, "the coordinator did not stop on SIGTERM");
            std::thread::sleep(Duration::from_millis(50)); // ok: poll interval
        }
    }
}

fn rss_kib(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .unwrap_or(0)
}

/// Bounded state: the coordinator's memory levels off over 10,000 one-task no-op jobs. With
/// sled's cache at 8 MiB its RSS went 50, 57, 63, 67 MiB after 1k, 4k, 7k and 10k jobs (sled's
/// cache filling to its bound; 58, 60, 60 when measured 2 s after each step); with the
/// retention made unbounded (`DNAAS_MEM_ARGS="--retention 86400 --retention-jobs 1000000"`,
/// which this test also takes, to measure) it went 50, 74, 93, 110 MiB. The check: less than
/// 20 MiB more between 4k and 10k jobs (unbounded: 36). About 15 s.
#[test]
fn memory_levels_off_over_10k_jobs() {
    use protocol::msg::{JobState, StatusReply, Submission, SubmitReply};
    use protocol::session::{Program, SessionSpec, resolve};
    use protocol::{KeySpace, rpc};

    let mut c = Cluster::new();
    let extra = std::env::var("DNAAS_MEM_ARGS").unwrap_or_default();
    let mut args = vec!["--workers", "2", "--worker-slots", "8", "--queue-capacity", "256"];
    args.extend(["--cache-capacity-bytes", "8388608"]);
    args.extend(extra.split_whitespace());
    c.start_coordinator(&args);
    let pid = c.coordinator.as_ref().unwrap().id();
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    let endpoint = c.endpoint();
    rt.block_on(async move {
        let spec = SessionSpec { connect: vec![endpoint], ..SessionSpec::default() };
        let cfg = resolve(Program::Client, &spec).unwrap().config;
        let session = zenoh::open(cfg).await.unwrap();
        let keys = KeySpace::new("dnaas").unwrap();
        let start = Instant::now();
        let mut submitted = 0u32;
        let mut rss = Vec::new();
        for target in [1_000u32, 4_000, 7_000, 10_000] {
            let mut last = None;
            while submitted < target {
                let batch: Vec<_> = (0..64.min(target - submitted))
                    .map(|_| {
                        let (s, k) = (session.clone(), keys.jobs_submit());
                        tokio::spawn(async move {
                            rpc::call::<_, SubmitReply>(&s, &k, &Submission::Noop { tasks: 1 }, T)
                                .await
                        })
                    })
                    .collect();
                for h in batch {
                    match h.await.unwrap() {
                        Ok(SubmitReply::Accepted { job, .. }) => {
                            submitted += 1;
                            last = Some(job);
                        }
                        Ok(SubmitReply::Refused(_)) => {
                            tokio::time::sleep(Duration::from_millis(20)).await // ok: poll interval
                        }
                        other => panic!("{other:?}"),
                    }
                }
            }
            let job = last.unwrap();
            loop {
                let r: StatusReply =
                    rpc::call(&session, &keys.job_status(&job), &(), T).await.unwrap();
                if matches!(r, StatusReply::Status(s) if s.state == JobState::Done) {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(50)).await; // ok: poll interval
            }
            let mib = rss_kib(pid) / 1024;
            println!(
                "after {target} no-op jobs ({:.0} s): coordinator RSS {mib} MiB",
                start.elapsed().as_secs_f64(),
            );
            rss.push(mib);
        }
        assert!(
            rss[3] < rss[1] + 20,
            "memory grows with the number of jobs: {rss:?} MiB after 1k, 4k, 7k, 10k"
        );
    });
}
