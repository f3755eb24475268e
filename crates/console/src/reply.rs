//! The console's own answers: embedded assets, JSON bodies, and errors as
//! `{"error": "..."}`, never cached.

use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};

/// An embedded asset (the page, its script, its style), revalidated on each load; the page
/// may load nothing from anywhere but this server.
pub fn asset(body: &'static str, mime: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, mime),
            (header::CACHE_CONTROL, "no-cache"),
            (
                header::CONTENT_SECURITY_POLICY,
                "default-src 'self'; img-src 'self' blob:; style-src 'self'; script-src 'self'; connect-src 'self'",
            ),
        ],
        body,
    )
        .into_response()
}

/// A JSON body with `status`.
pub fn json(status: StatusCode, body: String) -> Response {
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
pub fn error(status: StatusCode, message: &str) -> Response {
    json(status, serde_json::json!({ "error": message }).to_string())
}
