//! Shared fixtures of the HTTP tests: a real coordinator (temporary sled database, real
//! engine, optional in-process workers) on a real in-process zenoh session with scouting
//! off and no listeners, and small helpers for requests and responses.

#![allow(dead_code, unreachable_pub)]

use std::time::Duration;

use axum::Router;
use axum::body::Body;
use axum::http::{Request, Response};
use coordinator::engine::EngineConfig;
use coordinator::http::HttpConfig;
use coordinator::{Coordinator, CoordinatorConfig};
use http_body_util::BodyExt;
use protocol::KeySpace;
use protocol::session::{Program, SessionSpec, resolve};
use tower::ServiceExt;

/// A running coordinator and what it needs to stay alive.
pub struct Service {
    pub coordinator: Coordinator,
    pub session: zenoh::Session,
    pub dir: tempfile::TempDir,
}

/// Options of [`start`].
#[derive(Clone)]
pub struct Opts {
    pub workers: u32,
    pub max_active_jobs: usize,
}

impl Default for Opts {
    fn default() -> Self {
        Opts { workers: 0, max_active_jobs: 64 }
    }
}

/// Starts a coordinator on its own zenoh session.
pub async fn start(opts: Opts) -> Service {
    let mut config = resolve(Program::Coordinator, &SessionSpec::default()).unwrap().config;
    config.insert_json5("listen/endpoints", "[]").unwrap();
    let session = zenoh::open(config).await.unwrap();
    let dir = tempfile::tempdir().unwrap();
    let cfg = CoordinatorConfig {
        keys: KeySpace::new("dnaas").unwrap(),
        db: dir.path().join("db"),
        cache_capacity_bytes: 16 << 20,
        engine: EngineConfig { max_active_jobs: opts.max_active_jobs, ..EngineConfig::default() },
        claim_wait_ms: 500,
        workers: opts.workers,
        worker_slots: 2,
        worker_threads: 1,
    };
    let coordinator = Coordinator::start(session.clone(), cfg).await.unwrap();
    Service { coordinator, session, dir }
}

impl Service {
    pub fn router(&self) -> Router {
        self.coordinator.http_router(&HttpConfig::default())
    }

    pub fn router_with(&self, cfg: &HttpConfig) -> Router {
        self.coordinator.http_router(cfg)
    }

    pub async fn stop(self) {
        tokio::time::timeout(Duration::from_secs(20), self.coordinator.stop()).await.unwrap();
        let _ = tokio::time::timeout(Duration::from_secs(3), self.session.close()).await;
    }
}

/// A small closed box, well inside the default gripper's opening, as OBJ.
pub fn box_obj() -> String {
    planner::shapes::cuboid(0.03, 0.02, 0.015).to_obj()
}

/// The params of the test jobs: few grasps and samples, so a job takes seconds.
pub const SMALL_PARAMS: &str = r#"{"seed": 3, "grasps": 4, "samples": 2}"#;

/// A response with its whole body.
pub struct Answer {
    pub status: u16,
    pub headers: axum::http::HeaderMap,
    pub body: Vec<u8>,
}

impl Answer {
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&self.body)))
    }

    pub fn text(&self) -> String {
        String::from_utf8(self.body.clone()).unwrap()
    }

    /// `error.code` of an error body.
    pub fn code(&self) -> String {
        self.json()["error"]["code"].as_str().unwrap_or("").to_string()
    }

    pub fn message(&self) -> String {
        self.json()["error"]["message"].as_str().unwrap_or("").to_string()
    }

    pub fn header(&self, name: &str) -> String {
        self.headers.get(name).map(|v| v.to_str().unwrap().to_string()).unwrap_or_default()
    }
}

pub async fn collect(resp: Response<Body>) -> Answer {
    let status = resp.status().as_u16();
    let headers = resp.headers().clone();
    let body = resp.into_body().collect().await.unwrap().to_bytes().to_vec();
    Answer { status, headers, body }
}

/// Sends one request to the router in process (no socket).
pub async fn call(router: &Router, method: &str, uri: &str, body: impl Into<Body>) -> Answer {
    let req = Request::builder().method(method).uri(uri).body(body.into()).unwrap();
    let resp = tokio::time::timeout(Duration::from_secs(30), router.clone().oneshot(req))
        .await
        .expect("request timed out")
        .unwrap();
    collect(resp).await
}

pub async fn get(router: &Router, uri: &str) -> Answer {
    call(router, "GET", uri, Body::empty()).await
}

pub async fn post(router: &Router, uri: &str, body: impl Into<Body>) -> Answer {
    call(router, "POST", uri, body).await
}

/// Uploads the test box; returns its hash.
pub async fn upload_box(router: &Router) -> String {
    let a = post(router, "/api/v1/meshes", box_obj()).await;
    assert_eq!(a.status, 201, "{}", a.text());
    a.json()["mesh_hash"].as_str().unwrap().to_string()
}

/// Polls a job until it is terminal (at most `secs`); returns its last status.
pub async fn wait_job(router: &Router, job: &str, secs: u64) -> serde_json::Value {
    let deadline = std::time::Instant::now() + Duration::from_secs(secs);
    loop {
        let s = get(router, &format!("/api/v1/jobs/{job}")).await.json();
        let state = s["state"].as_str().unwrap_or("").to_string();
        if ["done", "failed", "cancelled"].contains(&state.as_str()) {
            return s;
        }
        assert!(std::time::Instant::now() < deadline, "job {job} still {state} after {secs} s");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// The grasp set of planning `obj` in this process, as the cluster must reproduce it
/// (timings zeroed: they are the only non-deterministic field).
pub fn local_plan(obj: &str, params: &planner::params::PlanParams) -> planner::output::GraspSet {
    use planner::mesh::{LoadOptions, MeshFormat, load};
    use planner::pipeline::PreparedMesh;
    use planner::pipeline::local::{Chunking, plan};
    let opts = LoadOptions { format: Some(MeshFormat::Obj), ..LoadOptions::default() };
    let loaded = load(obj.as_bytes(), &opts).unwrap();
    let prepared = PreparedMesh::new(loaded).unwrap();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let mut set = pool.install(|| plan(&prepared, params, Chunking::default(), |_| {})).unwrap();
    set.timings_ms = Default::default();
    set
}

/// The params of [`SMALL_PARAMS`].
pub fn small_params() -> planner::params::PlanParams {
    planner::params::PlanParams { seed: 3, grasps: 4, samples: 2, ..Default::default() }
}
