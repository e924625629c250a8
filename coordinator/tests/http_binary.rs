//! The `dnaas-coordinator` binary's HTTP flags: `--http ADDR` serves (the URL is logged at
//! start-up), SIGTERM drains and exits 0, and malformed flags exit 2.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_dnaas-coordinator"))
}

#[test]
fn http_flag_serves_logs_the_url_and_sigterm_exits_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = bin()
        .args(["--listen", "tcp/127.0.0.1:0", "--workers", "0", "--http", "127.0.0.1:0"])
        .arg("--db")
        .arg(dir.path().join("db"))
        .env("RUST_LOG", "info,zenoh=warn")
        .env("NO_COLOR", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(at) = line.find("http://127.0.0.1:") {
                let rest = &line[at + "http://".len()..];
                let addr: String = rest.chars().take_while(|c| *c != '/').collect();
                let _ = tx.send(addr);
            }
        }
    });
    let addr = match rx.recv_timeout(Duration::from_secs(60)) {
        Ok(a) => a,
        Err(e) => {
            let _ = child.kill();
            panic!("no URL logged within 60 s: {e}");
        }
    };

    let mut s = TcpStream::connect(&addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    s.write_all(b"GET /api/v1/workers HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").unwrap();
    let mut answer = String::new();
    s.read_to_string(&mut answer).unwrap();
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
    assert!(answer.contains("\"workers\""), "{answer}");

    let t = Instant::now();
    let ok = Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    assert!(ok.success());
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t.elapsed() > Duration::from_secs(20) {
            let _ = child.kill();
            panic!("still running 20 s after SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(status.code(), Some(0));
    assert!(TcpStream::connect(&addr).is_err(), "still listening after exit");
}

#[test]
fn malformed_http_flags_exit_2() {
    let o = bin().args(["--http", "localhost-8080", "--no-http"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "--http and --no-http together");
    let dir = tempfile::tempdir().unwrap();
    let o = bin()
        .args(["--listen", "tcp/127.0.0.1:0", "--workers", "0", "--http", "not-an-address"])
        .arg("--db")
        .arg(dir.path().join("db"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not-an-address"));
    let help = bin().arg("--help").output().unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    for flag in ["--http", "--no-http", "--max-upload-bytes", "--http-max-connections"] {
        assert!(help.contains(flag), "--help lacks {flag}");
    }
}
