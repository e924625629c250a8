//! Reading request bodies: at most `limit` bytes (413 past it, checked against
//! `Content-Length` first), each chunk within an idle timeout and the whole body within a
//! deadline (408), so a slow or stalled upload cannot hold a connection forever.

use std::time::{Duration, Instant};

use axum::body::Body;
use axum::http::{HeaderMap, header};
use http_body_util::BodyExt;

use crate::http::ApiError;

/// Reads `body` completely under the limits.
pub(crate) async fn read_body(
    headers: &HeaderMap,
    body: Body,
    limit: usize,
    idle: Duration,
    total: Duration,
) -> Result<Vec<u8>, ApiError> {
    let declared = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    if declared.is_some_and(|n| n > limit as u64) {
        return Err(ApiError::TooLarge { limit });
    }
    let deadline = Instant::now() + total;
    let mut out = Vec::with_capacity(declared.map_or(0, |n| n as usize));
    let mut body = body;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let wait = idle.min(left);
        let frame = match tokio::time::timeout(wait, body.frame()).await {
            Ok(f) => f,
            Err(_) => return Err(ApiError::Timeout { secs: wait.as_secs().max(1) }),
        };
        match frame {
            None => return Ok(out),
            Some(Err(e)) => return Err(ApiError::BadRequest(format!("reading the body: {e}"))),
            Some(Ok(frame)) => {
                if let Ok(data) = frame.into_data() {
                    if out.len() + data.len() > limit {
                        return Err(ApiError::TooLarge { limit });
                    }
                    out.extend_from_slice(&data);
                }
            }
        }
    }
}
