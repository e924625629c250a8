//! Failures of the native functions: a refusal with the HTTP API's error code (raised as
//! `NativeError(code, message)`, which the Python layer turns into `dnaas.DnaasError`), or
//! an OS error reading a file (raised as the matching `OSError`, e.g. `FileNotFoundError`).

use pyo3::PyErr;
use pyo3::exceptions::PyException;

pyo3::create_exception!(_native, NativeError, PyException, "A refusal: args (code, message).");

/// Why a native call failed.
#[derive(Debug)]
pub(crate) enum Failure {
    /// Refused, with the HTTP API's code (`invalid_mesh`, `invalid_params`...).
    Refused { code: &'static str, message: String },
    /// The file could not be read (the message names it).
    Io(std::io::Error),
}

impl Failure {
    pub(crate) fn mesh(e: impl std::fmt::Display) -> Failure {
        Failure::Refused { code: "invalid_mesh", message: e.to_string() }
    }

    pub(crate) fn params(e: impl std::fmt::Display) -> Failure {
        Failure::Refused { code: "invalid_params", message: e.to_string() }
    }

    /// Keywords the params object refused: the field and serde's words, without the
    /// position in the JSON text (the package wrote that text, not the caller).
    pub(crate) fn keywords(e: planner::params::JsonError) -> Failure {
        let message = match e.message.rsplit_once(" at line ") {
            Some((words, at)) if at.split(" column ").all(|n| n.parse::<u64>().is_ok()) => words,
            _ => e.message.as_str(),
        };
        let field = if e.path.is_empty() { String::new() } else { format!("{}: ", e.path) };
        Failure::params(format!("{field}{message}"))
    }

    pub(crate) fn bad_request(message: String) -> Failure {
        Failure::Refused { code: "bad_request", message }
    }

    pub(crate) fn internal(message: String) -> Failure {
        Failure::Refused { code: "internal", message }
    }

    /// A planning failure: a bad parameter or a mesh the planner cannot use.
    pub(crate) fn plan(e: planner::pipeline::PlanError) -> Failure {
        match e {
            planner::pipeline::PlanError::Params(p) => Failure::params(p),
            other => Failure::mesh(other),
        }
    }
}

impl From<Failure> for PyErr {
    fn from(f: Failure) -> PyErr {
        match f {
            Failure::Refused { code, message } => NativeError::new_err((code, message)),
            Failure::Io(e) => PyErr::from(e),
        }
    }
}
