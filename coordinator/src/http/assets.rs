//! The web viewer's files, embedded at compile time by `build.rs` (or a fallback page that
//! says how to get the viewer). Served with their content type, an ETag (so a revalidation
//! is a 304) and cache headers: the viewer's own files are revalidated on every load
//! (`no-cache`), three.js is cached for a day. Unknown paths get a JSON 404.

use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, Uri, header};
use axum::response::{IntoResponse, Response};

use crate::http::ApiError;

mod embedded {
    include!(concat!(env!("OUT_DIR"), "/web_assets.rs"));
}

/// Whether the real viewer is embedded (else `/` is a page explaining how to get it).
pub fn viewer_embedded() -> bool {
    embedded::VIEWER
}

fn content_type(path: &str) -> &'static str {
    let ext = path.rsplit_once('.').map(|(_, e)| e).unwrap_or("");
    match ext {
        "html" => "text/html; charset=utf-8",
        "js" | "mjs" => "text/javascript; charset=utf-8",
        "css" => "text/css; charset=utf-8",
        "svg" => "image/svg+xml",
        "json" | "map" => "application/json",
        "png" => "image/png",
        "ico" => "image/x-icon",
        "txt" => "text/plain; charset=utf-8",
        "woff2" => "font/woff2",
        _ => "application/octet-stream",
    }
}

fn find(path: &str) -> Option<(&'static [u8], &'static str)> {
    embedded::ASSETS.iter().find(|(p, _, _)| *p == path).map(|(_, b, e)| (*b, *e))
}

fn serve(path: &str, headers: &HeaderMap) -> Option<Response> {
    let (bytes, etag) = find(path)?;
    let cache = if path.starts_with("/assets/") { "public, max-age=86400" } else { "no-cache" };
    let fresh = headers
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(',').any(|t| t.trim() == etag));
    let hdrs = [
        (header::CONTENT_TYPE, HeaderValue::from_static(content_type(path))),
        (header::CACHE_CONTROL, HeaderValue::from_static(cache)),
        (header::ETAG, HeaderValue::from_static(etag)),
    ];
    Some(if fresh {
        (StatusCode::NOT_MODIFIED, hdrs).into_response()
    } else {
        (hdrs, bytes).into_response()
    })
}

/// `GET /` (and `/?mesh=..&params=..`: the viewer reads its query itself).
pub(crate) async fn index(headers: HeaderMap) -> Response {
    match serve("/index.html", &headers) {
        Some(r) => r,
        None => ApiError::NotFound("no viewer is embedded".into()).into_response(),
    }
}

/// Every other path: an embedded file, or a JSON 404.
pub(crate) async fn file(method: Method, uri: Uri, headers: HeaderMap) -> Response {
    let path = uri.path();
    if (method == Method::GET || method == Method::HEAD)
        && !path.starts_with("/api/")
        && let Some(r) = serve(path, &headers)
    {
        return r;
    }
    ApiError::NotFound(format!("no route {method} {path}")).into_response()
}

/// A known path with the wrong method.
pub(crate) async fn method_not_allowed() -> Response {
    ApiError::MethodNotAllowed.into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn there_is_always_an_index_page() {
        let (bytes, etag) = find("/index.html").unwrap();
        assert!(std::str::from_utf8(bytes).unwrap().contains("<html"));
        assert!(etag.starts_with('"') && etag.ends_with('"'));
        if viewer_embedded() {
            assert!(find("/assets/three.module.js").is_some());
            assert!(find("/assets/three.core.js").is_some());
            assert!(find("/assets/OrbitControls.js").is_some());
        }
    }

    #[test]
    fn content_types_follow_the_extension() {
        assert_eq!(content_type("/index.html"), "text/html; charset=utf-8");
        assert_eq!(content_type("/assets/three.module.js"), "text/javascript; charset=utf-8");
        assert_eq!(content_type("/style.css"), "text/css; charset=utf-8");
        assert_eq!(content_type("/icon.svg"), "image/svg+xml");
    }
}
