//! The review page's server: axum on a one-thread tokio runtime, as the live console's, with
//! the console's style sheet, answers and Host allow-list (`rgs_console::web`).
//!
//! - `GET /`, `/review.js`, `/review.css`, `/style.css`: the embedded page;
//! - `GET /api/state`: the survey's frame sets in review order and the labels in force;
//! - `GET /api/image/{seq}/{camera}?kind=overlay|frame`: a camera's overlay or its frame;
//! - `POST /api/label`: one label (`{"kind": "verdict" | "image" | "cells", ...}`, the
//!   journal's shape without `format`, `at_ms`, `reviewer`), journaled and synced before the
//!   answer: the set's labels in force.

use crate::ReviewError;
use crate::order::{self, Order};
use crate::store::{Label, Store};
use crate::survey::Survey;
use axum::Router;
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use rgs_console::web::{self, asset};
use serde::Deserialize;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};

const INDEX_HTML: &str = include_str!("../assets/index.html");
const REVIEW_JS: &str = include_str!("../assets/review.js");
const REVIEW_CSS: &str = include_str!("../assets/review.css");

/// What the server serves from.
#[derive(Debug)]
pub struct Review {
    /// The survey.
    pub survey: Survey,
    /// The order of the page.
    pub order: Order,
    /// The reviewer's store.
    pub store: Store,
    /// Notes the page shows (a torn journal line cut off, frames not found).
    pub notes: Vec<String>,
}

struct Shared {
    survey: Survey,
    order: Order,
    arranged: Vec<usize>,
    store: Mutex<Store>,
    notes: Vec<String>,
}

/// The review page's server, bound.
#[derive(Debug)]
pub struct Server {
    listener: std::net::TcpListener,
    addr: SocketAddr,
    shared: Arc<Shared>,
    hosts: Arc<rgs_console::AllowedHosts>,
}

impl std::fmt::Debug for Shared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Review").finish_non_exhaustive()
    }
}

impl Server {
    /// Binds `addr` (a taken port is an error here); `hosts`: names to answer to besides
    /// the address, `localhost`, `127.0.0.1` and `[::1]`.
    pub fn bind(addr: SocketAddr, hosts: &[String], review: Review) -> Result<Server, ReviewError> {
        let bind = |source| ReviewError::Bind { addr, source };
        let listener = std::net::TcpListener::bind(addr).map_err(bind)?;
        let addr = listener.local_addr().map_err(bind)?;
        listener.set_nonblocking(true).map_err(bind)?;
        let hosts = rgs_console::AllowedHosts::new(addr, hosts, "rgs review --host NAME")
            .map_err(|e| ReviewError::Server(e.to_string()))?;
        let arranged = order::arrange(&review.survey.items, review.order);
        Ok(Server {
            listener,
            addr,
            shared: Arc::new(Shared {
                survey: review.survey,
                order: review.order,
                arranged,
                store: Mutex::new(review.store),
                notes: review.notes,
            }),
            hosts: Arc::new(hosts),
        })
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Serves until the process ends.
    pub fn run(self) -> Result<(), ReviewError> {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| ReviewError::Server(e.to_string()))?;
        let app = router(self.shared, self.hosts);
        runtime.block_on(async move {
            let listener = tokio::net::TcpListener::from_std(self.listener)
                .map_err(|e| ReviewError::Server(e.to_string()))?;
            axum::serve(listener, app)
                .await
                .map_err(|e| ReviewError::Server(e.to_string()))
        })
    }
}

fn router(shared: Arc<Shared>, hosts: Arc<rgs_console::AllowedHosts>) -> Router {
    Router::new()
        .route(
            "/",
            get(|| async { asset(INDEX_HTML, "text/html; charset=utf-8") }),
        )
        .route(
            "/review.js",
            get(|| async { asset(REVIEW_JS, "text/javascript; charset=utf-8") }),
        )
        .route(
            "/review.css",
            get(|| async { asset(REVIEW_CSS, "text/css; charset=utf-8") }),
        )
        .route(
            "/style.css",
            get(|| async { asset(web::STYLE_CSS, "text/css; charset=utf-8") }),
        )
        .route("/api/state", get(state))
        .route("/api/image/{seq}/{camera}", get(image))
        .route("/api/label", post(label))
        .layer(DefaultBodyLimit::max(64 * 1024))
        .layer(axum::middleware::from_fn_with_state(hosts, web::check_host))
        .with_state(shared)
}

fn lock(m: &Mutex<Store>) -> std::sync::MutexGuard<'_, Store> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

async fn state(State(s): State<Arc<Shared>>) -> Response {
    let store = lock(&s.store);
    let items: Vec<serde_json::Value> = s
        .arranged
        .iter()
        .map(|&i| {
            let item = &s.survey.items[i];
            let mut v = serde_json::to_value(item).unwrap_or_default();
            v["key"] = serde_json::json!(order::key(s.order, item));
            v
        })
        .collect();
    let labels: serde_json::Map<String, serde_json::Value> = s
        .survey
        .items
        .iter()
        .map(|i| (i.seq.to_string(), store.labels().of_set(i.seq)))
        .collect();
    let body = serde_json::json!({
        "reviewer": store.reviewer(),
        "survey": s.survey.dir,
        "order": s.order,
        "classes": s.survey.classes,
        "images": s.survey.images_root,
        "notes": s.notes,
        "entries": store.entries(),
        "items": items,
        "labels": labels,
    });
    web::json(StatusCode::OK, body.to_string())
}

#[derive(Deserialize)]
struct ImageQuery {
    #[serde(default)]
    kind: Option<String>,
}

async fn image(
    State(s): State<Arc<Shared>>,
    Path((seq, camera)): Path<(u64, String)>,
    Query(q): Query<ImageQuery>,
) -> Response {
    let Some(cam) = s.survey.item(seq).and_then(|i| i.camera(&camera)) else {
        return web::error(
            StatusCode::NOT_FOUND,
            &format!("frame set {seq} has no camera `{camera}`"),
        );
    };
    let path = match q.kind.as_deref() {
        Some("frame") => cam.frame.as_ref(),
        _ => cam.overlay.as_ref().or(cam.frame.as_ref()),
    };
    let Some(path) = path.cloned() else {
        return web::error(
            StatusCode::NOT_FOUND,
            &format!("frame set {seq}, camera `{camera}`: no overlay and no frame file"),
        );
    };
    let mime = match path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .as_deref()
    {
        Some("png") => "image/png",
        Some("tif" | "tiff") => "image/tiff",
        _ => "image/jpeg",
    };
    match tokio::task::spawn_blocking(move || std::fs::read(&path)).await {
        Ok(Ok(bytes)) => (
            [
                (header::CONTENT_TYPE, mime),
                (header::CACHE_CONTROL, "no-cache"),
            ],
            Bytes::from(bytes),
        )
            .into_response(),
        Ok(Err(e)) => web::error(StatusCode::INTERNAL_SERVER_ERROR, &e.to_string()),
        Err(e) => web::error(StatusCode::INTERNAL_SERVER_ERROR, &e.to_string()),
    }
}

async fn label(State(s): State<Arc<Shared>>, body: Bytes) -> Response {
    let shared = s.clone();
    let label: Label = match serde_json::from_slice(&body) {
        Ok(l) => l,
        Err(e) => {
            return web::error(
                StatusCode::BAD_REQUEST,
                &format!(
                    "label: {e} (expected {{\"kind\": \"verdict\", \"seq\": N, \"verdict\": \"agree\"}}, {{\"kind\": \"image\", ...}} or {{\"kind\": \"cells\", ...}})"
                ),
            );
        }
    };
    // The journal's write and sync, and the label files' rewrite: off the server's thread.
    let done = tokio::task::spawn_blocking(move || {
        let s = &shared;
        let seq = label.seq();
        let mut store = lock(&s.store);
        store.give(&s.survey, label).map(|()| {
            serde_json::json!({
                "labels": store.labels().of_set(seq),
                "entries": store.entries(),
            })
        })
    })
    .await;
    match done {
        Ok(Ok(v)) => web::json(StatusCode::OK, v.to_string()),
        Ok(Err(e @ ReviewError::Invalid(_))) => web::error(StatusCode::BAD_REQUEST, &e.to_string()),
        Ok(Err(e)) => {
            tracing::error!(error = %e, "review: a label was not saved");
            web::error(StatusCode::INTERNAL_SERVER_ERROR, &e.to_string())
        }
        Err(e) => web::error(StatusCode::INTERNAL_SERVER_ERROR, &e.to_string()),
    }
}
