//! `dnaas._native`: the planner for the `dnaas` Python package. Each function takes plain
//! data (a mesh source tuple, JSON text, bytes), releases the GIL for all of its work, and
//! returns JSON text or bytes; the Python layer (`dnaas/__init__.py`) builds the public API
//! on top. A refusal raises `NativeError(code, message)` with the HTTP API's error code.

mod error;
mod source;

use std::time::Instant;

use planner::export::Format;
use planner::mesh::{HintStyle, LoadOptions, Units};
use planner::params::{ParamOverrides, from_json};
use planner::pipeline::PreparedMesh;
use planner::pipeline::local::{Chunking, StageDone, plan as plan_prepared, stage_timings};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyTuple};

use crate::error::{Failure, NativeError};
use crate::source::Source;

/// Plans the mesh `source` describes with the params object `params_json` (the HTTP API's
/// `params`) on `threads` threads (0: one per core); returns the grasp set as compact JSON,
/// byte for byte what `dnaas plan --local --compact` writes but for `timings_ms`.
#[pyfunction]
fn plan(
    py: Python<'_>,
    source: &Bound<'_, PyTuple>,
    params_json: String,
    threads: usize,
) -> PyResult<String> {
    let source = Source::extract(source)?;
    py.detach(move || plan_detached(&source, &params_json, threads)).map_err(PyErr::from)
}

fn plan_detached(source: &Source, params_json: &str, threads: usize) -> Result<String, Failure> {
    let start = Instant::now();
    let overrides: ParamOverrides = from_json(params_json.as_bytes()).map_err(Failure::keywords)?;
    let params = overrides.apply();
    params.validate().map_err(Failure::params)?;
    let loaded = source.load(&load_options(params.units))?;
    let prepared = PreparedMesh::new(loaded).map_err(Failure::plan)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("dnaas-plan-{i}"))
        .build()
        .map_err(|e| Failure::internal(format!("cannot start the planning threads: {e}")))?;
    let mut marks = Vec::with_capacity(4);
    let mut set = pool
        .install(|| {
            plan_prepared(&prepared, &params, Chunking::default(), |s: StageDone| {
                marks.push((s, Instant::now()))
            })
        })
        .map_err(Failure::plan)?;
    set.timings_ms = stage_timings(start, &marks, Instant::now());
    serde_json::to_string(&set).map_err(|e| Failure::internal(e.to_string()))
}

/// The canonical mesh hash (hex BLAKE3) of `source` read in `units`.
#[pyfunction]
fn mesh_hash(py: Python<'_>, source: &Bound<'_, PyTuple>, units: String) -> PyResult<String> {
    let source = Source::extract(source)?;
    py.detach(move || -> Result<String, Failure> {
        let units = parse_units(&units)?;
        Ok(source.load(&load_options(units))?.mesh.hash().to_string())
    })
    .map_err(PyErr::from)
}

/// The grasp set `set_json` in `format` (json, csv, graspnet, ros), as the CLI's
/// `--format` writes it (JSON pretty-printed unless `compact`).
#[pyfunction]
fn encode<'py>(
    py: Python<'py>,
    set_json: String,
    format: String,
    compact: bool,
) -> PyResult<Bound<'py, PyBytes>> {
    let bytes = py.detach(move || -> Result<Vec<u8>, Failure> {
        let format = Format::parse(&format).map_err(|e| Failure::bad_request(e.to_string()))?;
        let set: planner::output::GraspSet = from_json(set_json.as_bytes())
            .map_err(|e| Failure::bad_request(format!("not a grasp set: {e}")))?;
        planner::export::encode(&set, format, compact).map_err(|e| Failure::internal(e.to_string()))
    })?;
    Ok(PyBytes::new(py, &bytes))
}

/// The gripper presets as JSON (what `dnaas grippers --json` prints).
#[pyfunction]
fn grippers() -> String {
    planner::gripper_presets::catalogue().to_string()
}

fn load_options(units: Units) -> LoadOptions {
    LoadOptions { units, hints: HintStyle::Keyword, ..Default::default() }
}

fn parse_units(s: &str) -> Result<Units, Failure> {
    serde_json::from_value(serde_json::Value::String(s.to_string()))
        .map_err(|_| Failure::params(format!("units = {s:?}: expected \"m\", \"cm\" or \"mm\"")))
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("NativeError", m.py().get_type::<NativeError>())?;
    m.add("MAX_BYTES", planner::mesh::Limits::default().max_bytes)?;
    m.add_function(wrap_pyfunction!(plan, m)?)?;
    m.add_function(wrap_pyfunction!(mesh_hash, m)?)?;
    m.add_function(wrap_pyfunction!(encode, m)?)?;
    m.add_function(wrap_pyfunction!(grippers, m)?)?;
    Ok(())
}
