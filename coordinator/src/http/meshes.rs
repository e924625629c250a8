//! Mesh routes: upload (parsed and validated by the planner behind its panic boundary,
//! stored by canonical hash), the canonical OBJ, the listing, and a mesh's cached grasp sets.

use axum::Json;
use axum::body::Body;
use axum::extract::rejection::QueryRejection;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use planner::display::excerpt;
use planner::export::Format;
use planner::mesh::{Declared, HintStyle, Limits, LoadOptions, MeshError, MeshHash, Units};
use protocol::ParamsHash;
use protocol::msg::Refusal;
use serde::{Deserialize, Serialize};

use crate::http::body::read_body;
use crate::http::{ApiError, AppState};
use crate::ops;
use crate::store::MAX_MESH_NAME;

/// Parses a mesh hash path segment.
pub(crate) fn parse_mesh(s: &str) -> Result<MeshHash, ApiError> {
    s.parse().map_err(|_| {
        let s = excerpt(s, 80);
        ApiError::BadRequest(format!("{s:?} is not a mesh hash (64 lowercase hex digits)"))
    })
}

fn parse_params_hash(s: &str) -> Result<ParamsHash, ApiError> {
    ParamsHash::new(s.to_string()).map_err(|e| {
        ApiError::BadRequest(format!("{:?} is not a params hash: {e}", excerpt(s, 80)))
    })
}

/// A JSON body with a long cache lifetime (content addressed by the hashes in its URL).
pub(crate) fn immutable_json(bytes: Vec<u8>) -> Response {
    immutable(bytes, "application/json")
}

/// A body of `media_type` with a long cache lifetime (see [`immutable_json`]).
fn immutable(bytes: Vec<u8>, media_type: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, HeaderValue::from_static(media_type)),
            (header::CACHE_CONTROL, HeaderValue::from_static("public, max-age=3600")),
        ],
        bytes,
    )
        .into_response()
}

/// Query of a grasp set's GET: `?format=json|csv|graspnet|ros` (default json).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SetQuery {
    format: Option<String>,
}

impl SetQuery {
    /// The export format asked for, or a 400 naming the value and the choices.
    pub(crate) fn parse(
        query: Result<Query<SetQuery>, QueryRejection>,
    ) -> Result<Format, ApiError> {
        let Query(q) = query.map_err(|e| ApiError::BadRequest(excerpt(&e.body_text(), 240)))?;
        match q.format.as_deref() {
            None => Ok(Format::Json),
            Some(f) => Format::parse(f).map_err(|e| {
                ApiError::BadRequest(format!("format: {}", excerpt(&e.to_string(), 240)))
            }),
        }
    }
}

/// A grasp set in `format`, cacheable like every stored set (a set never changes).
pub(crate) fn grasp_set_response(
    set: &planner::output::GraspSet,
    format: Format,
) -> Result<Response, ApiError> {
    let bytes = planner::export::encode(set, format, true)
        .map_err(|e| ApiError::Refused(ops::refused(Refusal::Internal, e.to_string())))?;
    Ok(immutable(bytes, format.media_type()))
}

/// Query of the upload.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct UploadQuery {
    /// `obj`, `stl` (binary or ASCII, detected) or absent (detected from the bytes).
    format: Option<String>,
    /// Units of the file's coordinates (default `m`); the stored mesh is in metres.
    units: Option<Units>,
    /// The file's name, for the mesh listing (at most 255 bytes, no control characters).
    name: Option<String>,
}

/// The upload's `name`, checked: trimmed, 1 to [`MAX_MESH_NAME`] bytes, no control
/// characters (it is shown in the viewer and logs).
fn mesh_name(name: Option<&str>) -> Result<Option<String>, ApiError> {
    let Some(raw) = name else { return Ok(None) };
    let name = raw.trim();
    if name.is_empty() || name.len() > MAX_MESH_NAME || name.chars().any(char::is_control) {
        return Err(ApiError::BadRequest(format!(
            "name {:?}: expected 1 to {MAX_MESH_NAME} bytes without control characters",
            excerpt(raw, 40)
        )));
    }
    Ok(Some(name.to_string()))
}

#[derive(Serialize)]
struct Uploaded {
    mesh_hash: String,
    vertices: usize,
    faces: usize,
    closed: bool,
    warnings: Vec<String>,
    bounds: [[f64; 3]; 2],
}

/// `POST /api/v1/meshes`: body = the mesh file.
pub(crate) async fn upload(
    State(st): State<AppState>,
    query: Result<Query<UploadQuery>, QueryRejection>,
    headers: HeaderMap,
    body: Body,
) -> Result<Response, ApiError> {
    let Query(q) = query.map_err(|e| ApiError::BadRequest(excerpt(&e.body_text(), 240)))?;
    let name = mesh_name(q.name.as_deref())?;
    let declared = match q.format.as_deref() {
        None => None,
        Some("obj") => Some(Declared::Obj),
        Some("stl") => Some(Declared::Stl),
        Some(other) => {
            return Err(ApiError::BadRequest(format!(
                "format {:?} is not one of \"obj\", \"stl\"",
                excerpt(other, 40)
            )));
        }
    };
    let bytes =
        read_body(&headers, body, st.max_upload_bytes, st.body_idle, st.body_timeout).await?;
    if bytes.is_empty() {
        return Err(ApiError::Refused(ops::refused(
            Refusal::InvalidMesh,
            "the body is empty: send the mesh file (OBJ or STL) as the request body",
        )));
    }
    // A declared format must match the body (`format=stl` with an OBJ body is refused).
    // The check reads the whole body (the text check): on the blocking pool.
    let (bytes, resolved) = ops::blocking(move || {
        let resolved = declared.map(|d| d.resolve(&bytes)).transpose();
        Ok((bytes, resolved))
    })
    .await
    .map_err(ApiError::Refused)?;
    let format = match resolved {
        Ok(f) => f,
        Err(e @ MeshError::FormatMismatch { .. }) => {
            let name = q.format.as_deref().unwrap_or_default();
            return Err(ApiError::Refused(ops::refused(
                Refusal::InvalidMesh,
                format!("format={name} does not match the body: {e}"),
            )));
        }
        Err(e) => return Err(ApiError::Refused(ops::refused(Refusal::InvalidMesh, e.to_string()))),
    };
    let limits = Limits { max_bytes: st.max_upload_bytes, ..Limits::default() };
    let units = q.units.unwrap_or_default();
    let opts = LoadOptions { format, declared: None, units, limits, hints: HintStyle::Query };
    let s = ops::upload_mesh(&st.ctx, bytes, opts, name).await?;
    tracing::info!(mesh = %s.hash, faces = s.faces, "mesh uploaded");
    let location = format!("/api/v1/meshes/{}", s.hash);
    let body = Uploaded {
        mesh_hash: s.hash.to_string(),
        vertices: s.vertices,
        faces: s.faces,
        closed: s.closed,
        warnings: s.warnings,
        bounds: s.bounds,
    };
    let mut resp = (StatusCode::CREATED, Json(body)).into_response();
    if let Ok(v) = HeaderValue::from_str(&location) {
        resp.headers_mut().insert(header::LOCATION, v);
    }
    Ok(resp)
}

#[derive(Serialize)]
struct MeshEntry {
    hash: String,
    /// The file name of the latest upload that gave one.
    name: Option<String>,
    vertices: usize,
    faces: usize,
    closed: bool,
    bounds: [[f64; 3]; 2],
    created_ms: u64,
}

/// `GET /api/v1/meshes`: `{meshes: [{hash, name, vertices, faces, closed, bounds,
/// created_ms}]}`, newest first.
pub(crate) async fn list(State(st): State<AppState>) -> Result<Response, ApiError> {
    let mut meshes: Vec<MeshEntry> = ops::list_meshes(&st.ctx)
        .await?
        .into_iter()
        .map(|(h, m, name)| MeshEntry {
            hash: h.to_string(),
            name,
            vertices: m.vertices,
            faces: m.faces,
            closed: m.closed,
            bounds: m.bounds,
            created_ms: m.created_ms,
        })
        .collect();
    meshes.sort_by(|a, b| b.created_ms.cmp(&a.created_ms).then_with(|| a.hash.cmp(&b.hash)));
    Ok(Json(serde_json::json!({ "meshes": meshes })).into_response())
}

/// `GET /api/v1/meshes/{hash}`: the canonical mesh as OBJ.
pub(crate) async fn obj(
    State(st): State<AppState>,
    Path(hash): Path<String>,
) -> Result<Response, ApiError> {
    let hash = parse_mesh(&hash)?;
    let text = ops::mesh_obj(&st.ctx, hash).await?;
    let disposition = format!("attachment; filename=\"{hash}.obj\"");
    let mut resp = (
        [
            (header::CONTENT_TYPE, HeaderValue::from_static("model/obj")),
            (header::CACHE_CONTROL, HeaderValue::from_static("public, max-age=3600")),
        ],
        text,
    )
        .into_response();
    if let Ok(v) = HeaderValue::from_str(&disposition) {
        resp.headers_mut().insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(resp)
}

#[derive(Serialize)]
struct SetEntry {
    params_hash: String,
    job_id: String,
    /// Milliseconds since the Unix epoch at completion.
    created: u64,
}

/// `GET /api/v1/meshes/{hash}/grasp-sets`: `[{params_hash, job_id, created}]`.
pub(crate) async fn grasp_sets(
    State(st): State<AppState>,
    Path(hash): Path<String>,
) -> Result<Response, ApiError> {
    let hash = parse_mesh(&hash)?;
    let sets = ops::grasp_sets(&st.ctx, hash).await?;
    if sets.is_empty() && !ops::has_mesh(&st.ctx, hash).await? {
        return Err(ApiError::Refused(ops::refused(
            Refusal::UnknownMesh,
            format!("no mesh {hash} is stored"),
        )));
    }
    let out: Vec<SetEntry> = sets
        .into_iter()
        .map(|e| SetEntry {
            params_hash: e.params_hash.as_str().to_string(),
            job_id: e.job.as_str().to_string(),
            created: e.created_ms,
        })
        .collect();
    Ok(Json(out).into_response())
}

/// `GET /api/v1/meshes/{hash}/grasp-sets/{params_hash}[?format=F]`: the grasp set.
pub(crate) async fn grasp_set(
    State(st): State<AppState>,
    Path((hash, params)): Path<(String, String)>,
    query: Result<Query<SetQuery>, QueryRejection>,
) -> Result<Response, ApiError> {
    let hash = parse_mesh(&hash)?;
    let params = parse_params_hash(&params)?;
    let format = SetQuery::parse(query)?;
    let set = ops::grasp_set(&st.ctx, hash, params).await?;
    grasp_set_response(&set, format)
}
