//! The console's own answers: JSON bodies, and errors as `{"error": "..."}`, never cached.

use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};

/// A JSON body with `status`.
pub(crate) fn json(status: StatusCode, body: String) -> Response {
    (
        status,
        [
            (header::CONTENT_TYPE, "application/json"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        body,
    )
        .into_response()
}

/// An error with `status`: `{"error": message}`.
pub(crate) fn error(status: StatusCode, message: &str) -> Response {
    json(status, serde_json::json!({ "error": message }).to_string())
}
