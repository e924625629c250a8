//! [`ApiError`]: every failure of the HTTP API, rendered as `{"error": {"code", "message"}}`
//! with a 4xx status for the client's mistakes. Only storage failures are 5xx: a full disk
//! is 507 `storage_full`, another storage failure 503 `storage_failed` (both with
//! `Retry-After`: the coordinator recovers by itself), as are a full queue and a coordinator
//! shutting down (503).

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use protocol::msg::{Refusal, Refused};
use serde_json::json;

/// An HTTP API failure.
#[derive(Debug, thiserror::Error)]
pub(crate) enum ApiError {
    /// A refusal of a coordinator operation (shared with the zenoh surface).
    #[error("{}", .0.message)]
    Refused(Refused),
    /// The request is malformed: bad JSON, an unknown field, a bad path or query.
    #[error("{0}")]
    BadRequest(String),
    /// No such route or file.
    #[error("{0}")]
    NotFound(String),
    /// The route exists but not with this method.
    #[error("method not allowed")]
    MethodNotAllowed,
    /// The job has no grasp set (yet, or ever).
    #[error("job {job} is {state}: its grasp set is not available")]
    NotDone {
        /// The job.
        job: String,
        /// Its state.
        state: &'static str,
    },
    /// The body is over the upload limit.
    #[error("the request body is over the limit of {limit} bytes")]
    TooLarge {
        /// The limit.
        limit: usize,
    },
    /// The body did not arrive in time.
    #[error("the request body did not arrive within {secs} s")]
    Timeout {
        /// The deadline.
        secs: u64,
    },
}

impl From<Refused> for ApiError {
    fn from(r: Refused) -> Self {
        ApiError::Refused(r)
    }
}

impl ApiError {
    fn status_and_code(&self) -> (StatusCode, &'static str) {
        match self {
            ApiError::Refused(r) => {
                let status = match r.code {
                    Refusal::InvalidMesh => StatusCode::UNPROCESSABLE_ENTITY,
                    Refusal::InvalidParams | Refusal::BadRequest => StatusCode::BAD_REQUEST,
                    Refusal::UnknownMesh | Refusal::UnknownJob | Refusal::UnknownGraspSet => {
                        StatusCode::NOT_FOUND
                    }
                    Refusal::QueueFull | Refusal::StorageFailed => StatusCode::SERVICE_UNAVAILABLE,
                    Refusal::StorageFull => StatusCode::INSUFFICIENT_STORAGE,
                    Refusal::Internal if r.retry_after_ms.is_some() => {
                        StatusCode::SERVICE_UNAVAILABLE
                    }
                    Refusal::Internal => StatusCode::INTERNAL_SERVER_ERROR,
                };
                (status, r.code.code())
            }
            ApiError::BadRequest(_) => (StatusCode::BAD_REQUEST, "bad_request"),
            ApiError::NotFound(_) => (StatusCode::NOT_FOUND, "not_found"),
            ApiError::MethodNotAllowed => (StatusCode::METHOD_NOT_ALLOWED, "method_not_allowed"),
            ApiError::NotDone { .. } => (StatusCode::CONFLICT, "not_done"),
            ApiError::TooLarge { .. } => (StatusCode::PAYLOAD_TOO_LARGE, "too_large"),
            ApiError::Timeout { .. } => (StatusCode::REQUEST_TIMEOUT, "timeout"),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let (status, code) = self.status_and_code();
        if status.is_server_error() {
            tracing::warn!(%status, code, message = %self, "HTTP request failed");
        } else {
            tracing::debug!(%status, code, message = %self, "HTTP request refused");
        }
        let retry = match &self {
            ApiError::Refused(r) => r.retry_after_ms.map(|ms| ms.div_ceil(1000).max(1)),
            _ => None,
        };
        let body = json!({ "error": { "code": code, "message": self.to_string() } });
        let mut resp = (status, axum::Json(body)).into_response();
        if let Some(secs) = retry {
            resp.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(secs));
        }
        if matches!(self, ApiError::TooLarge { .. } | ApiError::Timeout { .. }) {
            // The rest of the body is not read: the connection cannot be reused.
            resp.headers_mut().insert(header::CONNECTION, HeaderValue::from_static("close"));
        }
        resp
    }
}
