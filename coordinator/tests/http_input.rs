//! HTTP messages about bad input, in process over a real coordinator: a declared `format`
//! that disagrees with the body is refused naming both, unit hints speak of the `units`
//! query parameter (never of a CLI flag) and never suggest the unit in use, and echoed
//! input and numbers stay short.

mod common;

use common::{Opts, get, post, start};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_format_that_disagrees_with_the_body_is_refused() {
    let svc = start(Opts::default()).await;
    let r = svc.router();
    let a = post(&r, "/api/v1/meshes?format=stl", common::box_obj()).await;
    assert_eq!((a.status, a.code().as_str()), (422, "invalid_mesh"), "{}", a.text());
    let m = a.message();
    assert!(m.contains("format=stl") && m.contains("OBJ"), "{m}");

    // A binary STL (of the box) sent as `format=obj`.
    let tri = planner::shapes::cuboid(0.03, 0.02, 0.015);
    let mut stl = vec![0u8; 80];
    stl.extend((tri.faces.len() as u32).to_le_bytes());
    for f in 0..tri.faces.len() {
        stl.extend([0u8; 12]);
        for p in tri.triangle(f) {
            for c in [p.x, p.y, p.z] {
                stl.extend((c as f32).to_le_bytes());
            }
        }
        stl.extend([0u8; 2]);
    }
    let a = post(&r, "/api/v1/meshes?format=obj", stl.clone()).await;
    assert_eq!((a.status, a.code().as_str()), (422, "invalid_mesh"), "{}", a.text());
    let m = a.message();
    assert!(m.contains("format=obj") && m.contains("binary STL"), "{m}");
    // Agreeing formats are accepted.
    assert_eq!(post(&r, "/api/v1/meshes?format=stl", stl).await.status, 201);
    assert_eq!(post(&r, "/api/v1/meshes?format=obj", common::box_obj()).await.status, 201);
    svc.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unit_hints_name_the_query_parameter() {
    let svc = start(Opts::default()).await;
    let r = svc.router();
    let huge = planner::shapes::cuboid(500.0, 500.0, 500.0).to_obj();
    let tiny = planner::shapes::cuboid(1e-5, 1e-5, 1e-5).to_obj();
    for (uri, body) in [
        ("/api/v1/meshes", huge.clone()),
        ("/api/v1/meshes?units=m", tiny.clone()),
        ("/api/v1/meshes?units=mm", huge.clone()),
    ] {
        let a = post(&r, uri, body).await;
        assert_eq!(a.status, 201, "{uri}: {}", a.text());
        let w: Vec<String> = a.json()["warnings"]
            .as_array()
            .unwrap()
            .iter()
            .map(|w| w.as_str().unwrap().to_string())
            .collect();
        assert!(w.iter().any(|w| w.contains("huge") || w.contains("tiny")), "{uri}: {w:?}");
        for w in &w {
            assert!(!w.contains("--units"), "{uri}: a CLI flag in an HTTP reply: {w}");
        }
        if uri.ends_with("units=m") {
            assert!(!w.iter().any(|w| w.contains("units=m?")), "{uri}: {w:?}");
        }
        if uri == "/api/v1/meshes" {
            assert!(w.iter().any(|w| w.contains("?units=mm")), "{uri}: {w:?}");
        }
    }
    svc.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn echoed_input_and_numbers_stay_short() {
    let svc = start(Opts::default()).await;
    let r = svc.router();
    let long = "x".repeat(5000);
    for uri in [
        format!("/api/v1/meshes/{long}"),
        format!("/api/v1/jobs/{long}"),
        format!("/api/v1/meshes?format={long}"),
    ] {
        let a = if uri.contains("format=") {
            post(&r, &uri, common::box_obj()).await
        } else {
            get(&r, &uri).await
        };
        assert!(a.status >= 400 && a.status < 500, "{}", a.status);
        assert!(a.message().len() < 300, "{} chars echoed: {}", a.message().len(), a.message());
    }
    let hash = common::upload_box(&r).await;
    let body = format!(r#"{{"mesh_hash": "{hash}", "params": {{"gripper": {{"width": 1e300}}}}}}"#);
    let a = post(&r, "/api/v1/jobs", body).await;
    assert_eq!((a.status, a.code().as_str()), (400, "invalid_params"), "{}", a.text());
    let m = a.message();
    assert!(m.contains("1e300") && m.len() < 200, "{} chars: {m}", m.len());
    let body = format!(r#"{{"mesh_hash": "{hash}", "params": {{"{long}": 1}}}}"#);
    let a = post(&r, "/api/v1/jobs", body).await;
    assert_eq!(a.status, 400, "{}", a.text());
    assert!(a.message().len() < 300, "{} chars echoed", a.message().len());
    svc.stop().await;
}
