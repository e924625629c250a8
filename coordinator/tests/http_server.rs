//! The HTTP server on a real loopback socket (ephemeral port): a job through upload, submit
//! and its server-sent events, a grasp set equal to the in-process plan's; transport limits
//! (a slow-loris client is cut off at the header timeout; at the connection cap the oldest
//! idle connection makes room, and only when every connection is busy do further clients
//! wait; 300 slow sockets do not delay a normal request); graceful shutdown; and the latency of cached reads (printed,
//! not asserted).

mod common;

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use axum::body::Bytes;
use common::{Opts, SMALL_PARAMS, start};
use coordinator::http::HttpConfig;
use http_body_util::{BodyExt, Full};
use hyper::Request;
use hyper::client::conn::http1::SendRequest;
use hyper_util::rt::TokioIo;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::oneshot;

/// A running server and how to stop it.
struct Server {
    addr: SocketAddr,
    stop: oneshot::Sender<()>,
    task: tokio::task::JoinHandle<std::io::Result<()>>,
}

async fn serve(svc: &common::Service, cfg: HttpConfig) -> Server {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let router = svc.router_with(&cfg);
    let (stop, rx) = oneshot::channel::<()>();
    let task = tokio::spawn(coordinator::http::serve(listener, router, cfg, async move {
        let _ = rx.await;
    }));
    Server { addr, stop, task }
}

/// One keep-alive HTTP/1 client connection.
async fn connect(addr: SocketAddr) -> SendRequest<Full<Bytes>> {
    let stream = TcpStream::connect(addr).await.unwrap();
    stream.set_nodelay(true).unwrap();
    let (sender, conn) = hyper::client::conn::http1::handshake(TokioIo::new(stream)).await.unwrap();
    tokio::spawn(conn);
    sender
}

fn request(method: &str, path: &str, body: impl Into<Bytes>) -> Request<Full<Bytes>> {
    Request::builder()
        .method(method)
        .uri(path)
        .header("host", "localhost")
        .body(Full::new(body.into()))
        .unwrap()
}

async fn send(
    c: &mut SendRequest<Full<Bytes>>,
    method: &str,
    path: &str,
    body: impl Into<Bytes>,
) -> (u16, Vec<u8>) {
    c.ready().await.unwrap();
    let resp =
        tokio::time::timeout(Duration::from_secs(30), c.send_request(request(method, path, body)))
            .await
            .expect("response timed out")
            .unwrap();
    let status = resp.status().as_u16();
    let body = resp.into_body().collect().await.unwrap().to_bytes().to_vec();
    (status, body)
}

fn json(b: &[u8]) -> serde_json::Value {
    serde_json::from_slice(b).unwrap()
}

/// Parses `event: NAME\ndata: JSON\n\n` frames.
fn sse_events(text: &str) -> Vec<(String, serde_json::Value)> {
    let mut out = Vec::new();
    for frame in text.split("\n\n") {
        let mut name = String::from("message");
        let mut data = String::new();
        for line in frame.lines() {
            if let Some(n) = line.strip_prefix("event: ") {
                name = n.to_string();
            } else if let Some(d) = line.strip_prefix("data: ") {
                data.push_str(d);
            }
        }
        if !data.is_empty() {
            out.push((name, serde_json::from_str(&data).unwrap()));
        }
    }
    out
}

/// Splits a grasp set's JSON at its last field, `timings_ms` (the only one that varies).
fn without_timings(json: &str) -> (&str, &str) {
    let at = json.rfind(",\"timings_ms\":").expect("no timings_ms field");
    json.split_at(at)
}

fn percentile(sorted: &[Duration], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i].as_secs_f64() * 1e3
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn job_over_tcp_with_events_matches_the_local_plan() {
    let svc = start(Opts { workers: 1, ..Opts::default() }).await;
    let server = serve(&svc, HttpConfig::default()).await;
    let mut c = connect(server.addr).await;

    let obj = common::box_obj();
    let (status, body) = send(&mut c, "POST", "/api/v1/meshes", obj.clone()).await;
    assert_eq!(status, 201);
    let hash = json(&body)["mesh_hash"].as_str().unwrap().to_string();
    let req = format!(r#"{{"mesh_hash": "{hash}", "params": {SMALL_PARAMS}}}"#);
    let (status, body) = send(&mut c, "POST", "/api/v1/jobs", req.clone()).await;
    assert_eq!(status, 202, "{}", String::from_utf8_lossy(&body));
    let job = json(&body)["job_id"].as_str().unwrap().to_string();

    // The event stream on its own connection: progress events, then `done`, then the end.
    let mut events_conn = connect(server.addr).await;
    events_conn.ready().await.unwrap();
    let resp = events_conn
        .send_request(request("GET", &format!("/api/v1/jobs/{job}/events"), ""))
        .await
        .unwrap();
    assert_eq!(resp.status(), 200);
    assert!(resp.headers()["content-type"].to_str().unwrap().starts_with("text/event-stream"));
    let text = tokio::time::timeout(Duration::from_secs(300), resp.into_body().collect())
        .await
        .expect("the event stream did not end")
        .unwrap()
        .to_bytes();
    let events = sse_events(std::str::from_utf8(&text).unwrap());
    let (last, rest) = events.split_last().unwrap();
    assert_eq!(last.0, "done", "{events:?}");
    assert_eq!(last.1["params_hash"], json(&body)["params_hash"]);
    assert!(rest.iter().all(|(n, _)| n == "progress"), "{events:?}");
    // At least one progress event per stage showed that stage's work (done > 0).
    for stage in ["prepare", "sample", "collide", "robust"] {
        assert!(
            rest.iter().any(|(_, d)| d["progress"]
                .as_array()
                .unwrap()
                .iter()
                .any(|p| p["stage"] == stage && p["done"].as_u64().unwrap() > 0)),
            "no progress for {stage}: {events:?}"
        );
    }

    // The cluster's grasp set is the in-process plan's, byte for byte apart from the timings.
    let (status, body) = send(&mut c, "GET", &format!("/api/v1/jobs/{job}/grasps"), "").await;
    assert_eq!(status, 200);
    // (Compared as text: parsing JSON floats back is not exact without serde_json's
    // `float_roundtrip`, so the served bytes are compared with the local plan's bytes.)
    let local = common::local_plan(&obj, &common::small_params());
    let served = String::from_utf8(body).unwrap();
    let expected = serde_json::to_string(&local).unwrap();
    let (served_head, served_timings) = without_timings(&served);
    let (expected_head, _) = without_timings(&expected);
    if served_head != expected_head {
        let at = served_head.bytes().zip(expected_head.bytes()).take_while(|(a, b)| a == b).count();
        let lo = at.saturating_sub(80);
        panic!(
            "the served set differs from the local plan at byte {at}:\n served: ...{}\n local:  ...{}",
            &served_head[lo..(at + 80).min(served_head.len())],
            &expected_head[lo..(at + 80).min(expected_head.len())]
        );
    }
    assert!(served_timings.contains("\"total\""), "{served_timings}");

    // Cached reads on one keep-alive connection (figures printed, not asserted), also of a
    // 100-grasp set (the default target count).
    let big_req = format!(r#"{{"mesh_hash": "{hash}", "params": {{"seed": 3, "samples": 2}}}}"#);
    let (status, body) = send(&mut c, "POST", "/api/v1/jobs", big_req.clone()).await;
    assert_eq!(status, 202);
    let big = json(&body);
    let big_job = big["job_id"].as_str().unwrap().to_string();
    let deadline = Instant::now() + Duration::from_secs(300);
    loop {
        let (_, s) = send(&mut c, "GET", &format!("/api/v1/jobs/{big_job}"), "").await;
        match json(&s)["state"].as_str() {
            Some("done") => break,
            Some("queued" | "running") => {}
            other => panic!("the 100-grasp job ended {other:?}"),
        }
        assert!(Instant::now() < deadline, "the 100-grasp job did not finish");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let path = format!("/api/v1/meshes/{hash}/grasp-sets/{}", local.params_hash);
    let big_path =
        format!("/api/v1/meshes/{hash}/grasp-sets/{}", big["params_hash"].as_str().unwrap());
    for (name, method, path, body) in [
        ("GET grasp-set (4 grasps)", "GET", path.as_str(), String::new()),
        ("GET grasp-set (100 grasps)", "GET", big_path.as_str(), String::new()),
        ("POST jobs (cached, 4 grasps)", "POST", "/api/v1/jobs", req.clone()),
        ("POST jobs (cached, 100 grasps)", "POST", "/api/v1/jobs", big_req.clone()),
        ("GET job status", "GET", &format!("/api/v1/jobs/{job}") as &str, String::new()),
    ] {
        let mut times = Vec::new();
        let mut bytes = 0;
        for _ in 0..200 {
            let t = Instant::now();
            let (status, answer) = send(&mut c, method, path, body.clone()).await;
            times.push(t.elapsed());
            assert_eq!(status, 200);
            bytes = answer.len();
        }
        times.sort();
        println!(
            "latency {name}: p50 {:.3} ms, p99 {:.3} ms ({bytes} B body, 200 requests, keep-alive)",
            percentile(&times, 0.5),
            percentile(&times, 0.99),
        );
    }

    drop(c);
    drop(events_conn);
    let _ = server.stop.send(());
    tokio::time::timeout(Duration::from_secs(10), server.task).await.unwrap().unwrap().unwrap();
    svc.stop().await;
}

/// A client that sends half a request head is disconnected at the header timeout.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_loris_is_cut_off_at_the_header_timeout() {
    let svc = start(Opts::default()).await;
    let cfg = HttpConfig { header_timeout: Duration::from_secs(1), ..HttpConfig::default() };
    let server = serve(&svc, cfg).await;
    let mut s = TcpStream::connect(server.addr).await.unwrap();
    s.write_all(b"GET /api/v1/workers HTTP/1.1\r\nHost: localhost\r\nX-Slow: ").await.unwrap();
    let t = Instant::now();
    let mut buf = Vec::new();
    let r = tokio::time::timeout(Duration::from_secs(5), s.read_to_end(&mut buf)).await;
    let took = t.elapsed();
    assert!(r.is_ok(), "the server kept a half-sent request open for 5 s");
    assert!(took >= Duration::from_millis(800), "closed too early: {took:?}");
    assert!(took < Duration::from_secs(3), "closed late: {took:?}");
    // It answered nothing but (at most) an error status, never the route.
    let text = String::from_utf8_lossy(&buf);
    assert!(!text.contains("\"workers\""), "{text}");

    // A normal request on a fresh connection still works.
    let mut c = connect(server.addr).await;
    assert_eq!(send(&mut c, "GET", "/api/v1/workers", "").await.0, 200);
    drop(c);
    let _ = server.stop.send(());
    tokio::time::timeout(Duration::from_secs(10), server.task).await.unwrap().unwrap().unwrap();
    svc.stop().await;
}

/// An upload whose body stalls gets 408 at the idle timeout and the connection closes.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stalled_upload_body_times_out_with_408() {
    let svc = start(Opts::default()).await;
    let cfg = HttpConfig { header_timeout: Duration::from_secs(1), ..HttpConfig::default() };
    let server = serve(&svc, cfg).await;
    let mut s = TcpStream::connect(server.addr).await.unwrap();
    s.write_all(
        b"POST /api/v1/meshes HTTP/1.1\r\nHost: x\r\nContent-Length: 100000\r\n\r\nv 0 0 0\n",
    )
    .await
    .unwrap();
    let t = Instant::now();
    let mut buf = Vec::new();
    let r = tokio::time::timeout(Duration::from_secs(5), s.read_to_end(&mut buf)).await;
    assert!(r.is_ok(), "a stalled body held the connection for 5 s");
    let took = t.elapsed();
    assert!(took >= Duration::from_millis(800) && took < Duration::from_secs(3), "{took:?}");
    let text = String::from_utf8_lossy(&buf);
    assert!(text.starts_with("HTTP/1.1 408"), "{text}");
    assert!(text.contains("\"timeout\""), "{text}");
    let _ = server.stop.send(());
    tokio::time::timeout(Duration::from_secs(10), server.task).await.unwrap().unwrap().unwrap();
    svc.stop().await;
}

/// An open event stream of `job` on its own connection (the connection stays busy).
async fn open_stream(
    addr: SocketAddr,
    job: &str,
) -> (SendRequest<Full<Bytes>>, hyper::body::Incoming) {
    let mut c = connect(addr).await;
    c.ready().await.unwrap();
    let resp =
        c.send_request(request("GET", &format!("/api/v1/jobs/{job}/events"), "")).await.unwrap();
    assert_eq!(resp.status(), 200);
    let mut body = resp.into_body();
    let first = tokio::time::timeout(Duration::from_secs(5), body.frame()).await.unwrap();
    assert!(first.is_some(), "the stream ended at once");
    (c, body)
}

/// A queued job (no workers: its event stream stays open).
async fn queued_job(c: &mut SendRequest<Full<Bytes>>) -> String {
    let (status, body) = send(c, "POST", "/api/v1/meshes", common::box_obj()).await;
    assert_eq!(status, 201);
    let hash = json(&body)["mesh_hash"].as_str().unwrap().to_string();
    let (status, body) =
        send(c, "POST", "/api/v1/jobs", format!(r#"{{"mesh_hash": "{hash}"}}"#)).await;
    assert_eq!(status, 202);
    json(&body)["job_id"].as_str().unwrap().to_string()
}

/// With a cap of 2 and both connections busy (each holds an open event stream), a third
/// client is not served until one of the two disconnects.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connection_cap_holds_extra_clients_while_every_connection_is_busy() {
    let svc = start(Opts::default()).await;
    let cfg = HttpConfig { max_connections: 2, ..HttpConfig::default() };
    let server = serve(&svc, cfg).await;
    let job = {
        let mut setup = connect(server.addr).await;
        queued_job(&mut setup).await
    };
    let (a, a_body) = open_stream(server.addr, &job).await;
    let (b, b_body) = open_stream(server.addr, &job).await;

    let mut third = connect(server.addr).await;
    third.ready().await.unwrap();
    let pending = third.send_request(request("GET", "/api/v1/workers", ""));
    tokio::pin!(pending);
    let early = tokio::time::timeout(Duration::from_millis(700), &mut pending).await;
    assert!(early.is_err(), "a third connection was served over the cap of 2");
    drop((a, a_body)); // frees a slot
    let resp = tokio::time::timeout(Duration::from_secs(5), pending)
        .await
        .expect("the third client was not served after a slot freed")
        .unwrap();
    assert_eq!(resp.status(), 200);
    drop((b, b_body));
    let _ = server.stop.send(());
    tokio::time::timeout(Duration::from_secs(10), server.task).await.unwrap().unwrap().unwrap();
    svc.stop().await;
}

/// With a cap of 2 and both connections idle (keep-alive, no request in flight), a third
/// client is served at once and the connection idle the longest is closed to make room.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn at_the_cap_the_oldest_idle_connection_makes_room() {
    let svc = start(Opts::default()).await;
    let cfg = HttpConfig { max_connections: 2, ..HttpConfig::default() };
    let server = serve(&svc, cfg).await;
    let mut a = connect(server.addr).await;
    let mut b = connect(server.addr).await;
    assert_eq!(send(&mut a, "GET", "/api/v1/workers", "").await.0, 200);
    assert_eq!(send(&mut b, "GET", "/api/v1/workers", "").await.0, 200);
    let mut third = connect(server.addr).await;
    third.ready().await.unwrap();
    let resp = tokio::time::timeout(
        Duration::from_secs(1),
        third.send_request(request("GET", "/api/v1/workers", "")),
    )
    .await
    .expect("an idle connection held the third client off")
    .unwrap();
    assert_eq!(resp.status(), 200);
    // `a` (idle the longest) was closed; `b` still works.
    let deadline = Instant::now() + Duration::from_secs(5);
    while !a.is_closed() {
        assert!(Instant::now() < deadline, "the oldest idle connection was not closed");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(!b.is_closed());
    drop((b, third));
    let _ = server.stop.send(());
    tokio::time::timeout(Duration::from_secs(10), server.task).await.unwrap().unwrap().unwrap();
    svc.stop().await;
}

/// 300 slow-loris sockets (each sent half a request head and stalls), more than the
/// default cap of 256, do not delay a normal request past a second, and the cap holds: the
/// server closes the oldest of them rather than serving more than 256 connections.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_normal_request_is_answered_within_a_second_during_a_300_socket_slow_loris() {
    let svc = start(Opts::default()).await;
    let cfg = HttpConfig::default();
    let cap = cfg.max_connections;
    let server = serve(&svc, cfg).await;
    let mut slow = Vec::new();
    for _ in 0..300 {
        let mut s = TcpStream::connect(server.addr).await.unwrap();
        s.write_all(b"GET /api/v1/workers HTTP/1.1\r\nHost: localhost\r\nX-Slow: ").await.unwrap();
        slow.push(s);
    }
    let t = Instant::now();
    let mut c = connect(server.addr).await;
    let (status, _) = send(&mut c, "GET", "/api/v1/workers", "").await;
    let took = t.elapsed();
    println!("a normal request during a 300-socket slow loris took {took:?}");
    assert_eq!(status, 200);
    assert!(took < Duration::from_secs(1), "a normal request waited {took:?}");

    // At least 300 + 1 - cap slow sockets were closed by the server, well before the 10 s
    // header timeout.
    let mut closed = 0;
    for s in &mut slow {
        let mut buf = [0u8; 256];
        // EOF, or a reset (the server dropped unread bytes of the half-sent head).
        match tokio::time::timeout(Duration::from_millis(5), s.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) => closed += 1,
            _ => {}
        }
    }
    assert!(
        closed > 300 - cap,
        "only {closed} of 300 slow sockets were closed over a cap of {cap}"
    );
    drop(slow);
    drop(c);
    let _ = server.stop.send(());
    tokio::time::timeout(Duration::from_secs(10), server.task).await.unwrap().unwrap().unwrap();
    svc.stop().await;
}

/// Shutdown ends open event streams and returns once connections drained.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_ends_event_streams_and_drains() {
    let svc = start(Opts::default()).await;
    let server = serve(&svc, HttpConfig::default()).await;
    let mut c = connect(server.addr).await;
    let (status, body) = send(&mut c, "POST", "/api/v1/meshes", common::box_obj()).await;
    assert_eq!(status, 201);
    let hash = json(&body)["mesh_hash"].as_str().unwrap().to_string();
    let (status, body) =
        send(&mut c, "POST", "/api/v1/jobs", format!(r#"{{"mesh_hash": "{hash}"}}"#)).await;
    assert_eq!(status, 202);
    let job = json(&body)["job_id"].as_str().unwrap().to_string();
    // No workers: the job stays queued and its stream stays open.
    let mut ev = connect(server.addr).await;
    ev.ready().await.unwrap();
    let resp =
        ev.send_request(request("GET", &format!("/api/v1/jobs/{job}/events"), "")).await.unwrap();
    let mut body = resp.into_body();
    let first =
        tokio::time::timeout(Duration::from_secs(5), body.frame()).await.unwrap().unwrap().unwrap();
    let first = String::from_utf8(first.into_data().unwrap().to_vec()).unwrap();
    assert!(first.contains("event: progress") && first.contains("queued"), "{first}");

    let t = Instant::now();
    let _ = server.stop.send(());
    // The router's stop signal is the coordinator's: stopping the coordinator ends streams.
    let stopping = tokio::spawn(async move { svc.stop().await });
    let rest = tokio::time::timeout(Duration::from_secs(10), body.collect()).await;
    assert!(rest.is_ok(), "the event stream did not end at shutdown");
    tokio::time::timeout(Duration::from_secs(10), server.task).await.unwrap().unwrap().unwrap();
    assert!(t.elapsed() < Duration::from_secs(10));
    stopping.await.unwrap();
}
