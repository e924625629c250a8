//! `GET /api/openapi.json`: the OpenAPI 3.1 description of the API, written by hand. A test
//! checks that its paths and methods are exactly the router's
//! ([`crate::http::routes`](mod@crate::http::routes)).

use axum::Json;
use axum::response::{IntoResponse, Response};
use serde_json::{Value, json};

fn err(description: &str) -> Value {
    json!({ "description": description, "content": { "application/json": {
        "schema": { "$ref": "#/components/schemas/Error" } } } })
}

fn ok_json(description: &str, schema: Value) -> Value {
    json!({ "description": description, "content": { "application/json": { "schema": schema } } })
}

fn path_param(name: &str, description: &str) -> Value {
    json!({ "name": name, "in": "path", "required": true, "description": description,
            "schema": { "type": "string" } })
}

fn query_number(name: &str, description: &str) -> Value {
    json!({ "name": name, "in": "query", "required": false, "description": description,
            "schema": { "type": "number" } })
}

/// The gripper preset names (planner::gripper_presets).
fn preset_names() -> Value {
    json!(planner::gripper_presets::PRESETS.iter().map(|p| p.name()).collect::<Vec<_>>())
}

/// `?format=`: the export formats (planner::export).
fn format_param() -> Value {
    let names: Vec<&str> = planner::export::Format::ALL.iter().map(|f| f.name()).collect();
    json!({ "name": "format", "in": "query", "required": false,
            "description": "json (default), csv (one row per grasp), graspnet (GraspNet's (N, 17) float64 .npy), ros (geometry_msgs/PoseArray YAML with qualities)",
            "schema": { "type": "string", "enum": names } })
}

/// A grasp set's 200: JSON, or the export format asked for.
fn set_formats(schema: Value) -> Value {
    json!({ "description": "the grasp set (in ?format=)", "content": {
        "application/json": { "schema": schema },
        "text/csv": { "schema": { "type": "string" } },
        "application/octet-stream": { "schema": { "type": "string", "format": "binary" } },
        "application/yaml": { "schema": { "type": "string" } } } })
}

fn obj_text(description: &str) -> Value {
    json!({ "description": description, "content": { "model/obj": { "schema": { "type": "string" } } } })
}

/// The document.
pub(crate) fn openapi() -> Value {
    let hash = path_param("hash", "canonical mesh hash (64 hex digits)");
    let job = path_param("job", "job id");
    let params_hash = path_param("params_hash", "params hash");
    let set = || json!({ "$ref": "#/components/schemas/GraspSet" });
    let status = || json!({ "$ref": "#/components/schemas/JobStatus" });
    json!({
      "openapi": "3.1.0",
      "info": { "title": "dnaas-rs", "version": env!("CARGO_PKG_VERSION"),
                "description": "Robust parallel-jaw grasp planning as a service: upload a mesh, submit a job, read its grasp set." },
      "paths": {
        "/api/v1/meshes": {
          "post": { "summary": "Upload a mesh file (OBJ or STL); stored by canonical hash",
            "parameters": [
              { "name": "format", "in": "query", "required": false,
                "schema": { "enum": ["obj", "stl"] }, "description": "default: detected; one the body contradicts is refused (422)" },
              { "name": "units", "in": "query", "required": false,
                "schema": { "enum": ["m", "cm", "mm"] }, "description": "units of the file" },
              { "name": "name", "in": "query", "required": false,
                "schema": { "type": "string", "minLength": 1, "maxLength": 255 },
                "description": "the file's name, shown in the mesh listing (no control characters)" } ],
            "requestBody": { "required": true, "content": {
              "application/octet-stream": { "schema": { "type": "string", "format": "binary" } } } },
            "responses": {
              "201": ok_json("stored", json!({ "$ref": "#/components/schemas/MeshUploaded" })),
              "400": err("bad query"), "408": err("the body was too slow"),
              "413": err("over the upload limit"), "422": err("the mesh was refused"),
              "503": err("storage failed (see Retry-After)"),
              "507": err("the coordinator's disk is full: nothing was stored (see Retry-After)") } },
          "get": { "summary": "The stored meshes, newest first",
            "responses": { "200": ok_json("the meshes", json!({ "type": "object",
              "properties": { "meshes": { "type": "array", "items": {
                "$ref": "#/components/schemas/MeshEntry" } } } })) } }
        },
        "/api/v1/meshes/{hash}": {
          "get": { "summary": "The canonical mesh as OBJ", "parameters": [hash.clone()],
            "responses": { "200": obj_text("the mesh"), "400": err("malformed hash"),
                           "404": err("no such mesh") } }
        },
        "/api/v1/meshes/{hash}/grasp-sets": {
          "get": { "summary": "The grasp sets cached for a mesh", "parameters": [hash.clone()],
            "responses": { "200": ok_json("the sets", json!({ "type": "array", "items": {
                "type": "object", "properties": { "params_hash": { "type": "string" },
                "job_id": { "type": "string" },
                "created": { "type": "integer", "description": "ms since the Unix epoch" } } } })),
              "400": err("malformed hash"), "404": err("no such mesh") } }
        },
        "/api/v1/meshes/{hash}/grasp-sets/{params_hash}": {
          "get": { "summary": "A cached grasp set",
            "parameters": [hash.clone(), params_hash, format_param()],
            "responses": { "200": set_formats(set()),
                           "400": err("malformed mesh or params hash, or unknown format"),
                           "404": err("not cached") } }
        },
        "/api/v1/jobs": {
          "post": { "summary": "Plan grasps for a stored mesh",
            "requestBody": { "required": true, "content": { "application/json": {
              "schema": { "$ref": "#/components/schemas/JobRequest" } } } },
            "responses": {
              "202": ok_json("queued", json!({ "type": "object", "properties": {
                "job_id": { "type": "string" }, "mesh_hash": { "type": "string" },
                "params_hash": { "type": "string" },
                "warnings": { "type": "array", "items": { "type": "string" } } } })),
              "200": ok_json("cached: the grasp set itself", set()),
              "400": err("malformed request, unknown field or parameter out of range"),
              "404": err("no such mesh"),
              "503": err("queue full or storage failed (see Retry-After)"),
              "507": err("the coordinator's disk is full: nothing was queued (see Retry-After)") } },
          "get": { "summary": "Recent jobs, newest first",
            "responses": { "200": ok_json("the jobs", json!({ "type": "object", "properties": {
              "jobs": { "type": "array", "items": status() } } })) } }
        },
        "/api/v1/jobs/{job}": {
          "get": { "summary": "A job's state and progress", "parameters": [job.clone()],
            "responses": { "200": ok_json("the status", status()),
                           "400": err("malformed job id"), "404": err("no such job") } }
        },
        "/api/v1/jobs/{job}/events": {
          "get": { "summary": "Server-sent events: progress per stage, then done, failed or cancelled",
            "parameters": [job.clone()],
            "responses": { "200": { "description": "an event stream", "content": {
              "text/event-stream": { "schema": { "type": "string" } } } },
              "400": err("malformed job id"), "404": err("no such job") } }
        },
        "/api/v1/jobs/{job}/grasps": {
          "get": { "summary": "The grasp set of a done job",
            "parameters": [job.clone(), format_param()],
            "responses": { "200": set_formats(set()),
                           "400": err("malformed job id or unknown format"),
                           "404": err("no such job"), "409": err("the job is not done") } }
        },
        "/api/v1/jobs/{job}/cancel": {
          "post": { "summary": "Cancel a job", "parameters": [job.clone()],
            "responses": { "200": ok_json("the status after cancelling", status()),
                           "400": err("malformed job id"), "404": err("no such job") } }
        },
        "/api/v1/gripper": {
          "get": { "summary": "The gripper geometry as OBJ (grasp frame)",
            "parameters": [
              { "name": "preset", "in": "query", "required": false,
                "description": "a named gripper; the numbers given override it",
                "schema": { "enum": preset_names() } },
              query_number("width", "maximum opening, m"),
              query_number("finger_length", "m"),
              query_number("fingertip_thickness", "along the closing axis, m"),
              query_number("fingertip_width", "across the closing axis, m"),
              query_number("offset", "fingertip reach past the grasp axis, m") ],
            "responses": { "200": obj_text("the gripper"),
                           "400": err("unknown or out-of-range parameter") } }
        },
        "/api/v1/grippers": {
          "get": { "summary": "The gripper presets: name, title, numbers (m) and the source of each",
            "responses": { "200": ok_json("the presets", json!({ "type": "object",
              "required": ["grippers"], "properties": { "grippers": { "type": "array",
                "items": { "type": "object", "required": ["name", "title", "gripper", "sources"] } } } })) } }
        },
        "/api/v1/workers": {
          "get": { "summary": "Live workers, their slots and load",
            "responses": { "200": ok_json("the workers", json!({ "type": "object" })) } }
        },
        "/metrics": {
          "get": { "summary": "Prometheus metrics (text format 0.0.4): jobs, tasks, queue, leases, workers, store size, HTTP requests and latency",
            "responses": { "200": { "description": "the metrics", "content": {
              "text/plain": { "schema": { "type": "string" } } } } } }
        },
        "/api/openapi.json": {
          "get": { "summary": "This document",
            "responses": { "200": ok_json("OpenAPI 3.1", json!({ "type": "object" })) } }
        },
        "/": {
          "get": { "summary": "The web viewer (/?mesh={hash}[&params={params_hash}] opens a set)",
            "responses": { "200": { "description": "HTML", "content": {
              "text/html": { "schema": { "type": "string" } } } } } }
        }
      },
      "components": { "schemas": {
        "Error": { "type": "object", "required": ["error"], "properties": { "error": {
          "type": "object", "required": ["code", "message"], "properties": {
            "code": { "type": "string" }, "message": { "type": "string" } } } } },
        "MeshUploaded": { "type": "object", "properties": {
          "mesh_hash": { "type": "string" }, "vertices": { "type": "integer" },
          "faces": { "type": "integer" }, "closed": { "type": "boolean" },
          "warnings": { "type": "array", "items": { "type": "string" } },
          "bounds": { "type": "array", "description": "[min, max], m" } } },
        "MeshEntry": { "type": "object", "properties": {
          "hash": { "type": "string" },
          "name": { "type": ["string", "null"], "description": "file name of the latest upload that gave one" },
          "vertices": { "type": "integer" },
          "faces": { "type": "integer" }, "closed": { "type": "boolean" },
          "bounds": { "type": "array" }, "created_ms": { "type": "integer" } } },
        "JobRequest": { "type": "object", "required": ["mesh_hash"], "additionalProperties": false,
          "properties": { "mesh_hash": { "type": "string" },
            "params": { "$ref": "#/components/schemas/Params" } } },
        "Params": { "type": "object", "additionalProperties": false,
          "description": "every field optional; metres and radians; unknown fields are refused",
          "properties": {
            "profile": { "enum": ["dnaas", "default"] }, "seed": { "type": "integer" },
            "units": { "enum": ["m", "cm", "mm"] },
            "gripper": { "type": "object", "additionalProperties": false,
              "description": "a preset's numbers (or the defaults), each field given overriding them",
              "properties": {
              "preset": { "enum": preset_names() },
              "width": { "type": "number" }, "finger_length": { "type": "number" },
              "fingertip_thickness": { "type": "number" },
              "fingertip_width": { "type": "number" }, "offset": { "type": "number" } } },
            "friction": { "type": "number" },
            "metric": { "enum": ["force-closure", "epsilon"] },
            "grasps": { "type": "integer" }, "samples": { "type": "integer" },
            "com": { "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3 } } },
        "JobStatus": { "type": "object", "properties": {
          "job_id": { "type": "string" },
          "state": { "enum": ["queued", "running", "done", "failed", "cancelled"] },
          "progress": { "type": "array", "items": { "type": "object", "properties": {
            "stage": { "type": "string" }, "done": { "type": "integer" },
            "total": { "type": "integer" } } } },
          "error": { "type": ["string", "null"] }, "mesh_hash": { "type": "string" },
          "params_hash": { "type": "string" }, "created_ms": { "type": "integer" } } },
        "GraspSet": { "type": "object", "description": "dnaas.grasp_set/1: mesh facts, every effective parameter and its hash, stable poses with their crane grasps, and grasps sorted by robust quality with contacts, normals, approach and 4x4 gripper pose" }
      } }
    })
}

/// `GET /api/openapi.json`.
pub(crate) async fn document() -> Response {
    Json(openapi()).into_response()
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeSet;

    use super::*;

    /// The document lists exactly the router's routes, both ways.
    #[test]
    fn document_and_router_list_the_same_routes() {
        let doc = openapi();
        let mut documented = BTreeSet::new();
        for (path, item) in doc["paths"].as_object().unwrap() {
            for method in item.as_object().unwrap().keys() {
                documented.insert((method.to_uppercase(), path.clone()));
            }
        }
        let routed: BTreeSet<(String, String)> = crate::http::routes()
            .into_iter()
            .map(|(m, p)| (m.to_string(), p.to_string()))
            .collect();
        let undocumented: Vec<_> = routed.difference(&documented).collect();
        let unrouted: Vec<_> = documented.difference(&routed).collect();
        assert!(undocumented.is_empty(), "routes missing from openapi.json: {undocumented:?}");
        assert!(unrouted.is_empty(), "openapi.json documents unrouted paths: {unrouted:?}");
        assert_eq!(doc["openapi"], "3.1.0");
    }

    /// Every path parameter is parsed and a malformed one refused with 400, so every
    /// operation with one documents 400 (schemathesis found five that did not).
    #[test]
    fn every_operation_with_a_path_parameter_documents_400() {
        let doc = openapi();
        for (path, item) in doc["paths"].as_object().unwrap() {
            if !path.contains('{') {
                continue;
            }
            for (method, op) in item.as_object().unwrap() {
                assert!(
                    op["responses"].get("400").is_some(),
                    "{} {path} does not document 400",
                    method.to_uppercase()
                );
            }
        }
    }
}
