//! The console's HTTP server: the embedded page, the event stream, frames, the crew
//! controls, `/metrics` and `/healthz`.

use crate::reply::{asset, error, json};
use crate::stall::{Peer, StallListener};
use crate::{ControlOutcome, Shared, lock};
use axum::Router;
use axum::body::Bytes;
use axum::extract::{ConnectInfo, DefaultBodyLimit, Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use rgs_log::{ControlAction, ControlRecord};
use serde::Deserialize;
use std::convert::Infallible;
use std::future::IntoFuture;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;
use tokio_stream::Stream;
use tokio_stream::wrappers::BroadcastStream;
use tokio_stream::wrappers::errors::BroadcastStreamRecvError;

const INDEX_HTML: &str = include_str!("../assets/index.html");
const APP_JS: &str = include_str!("../assets/app.js");
use crate::web::STYLE_CSS;

/// Serves until `stopped` fires (or its sender is dropped).
pub(crate) async fn serve(
    listener: std::net::TcpListener,
    shared: Arc<Shared>,
    stopped: tokio::sync::oneshot::Receiver<()>,
) {
    let listener = match tokio::net::TcpListener::from_std(listener) {
        Ok(l) => l,
        Err(e) => {
            tracing::error!(error = %e, "console: cannot serve");
            return;
        }
    };
    let listener = StallListener {
        inner: listener,
        timeout: shared.cfg.stall_timeout,
        dropped: shared.metrics.clients_dropped.clone(),
    };
    let app = router(shared).into_make_service_with_connect_info::<Peer>();
    tokio::select! {
        r = axum::serve(listener, app).into_future() => {
            if let Err(e) = r {
                tracing::error!(error = %e, "console: the server stopped");
            }
        }
        _ = stopped => {}
    }
}

fn router(shared: Arc<Shared>) -> Router {
    Router::new()
        .route(
            "/",
            get(|| async { asset(INDEX_HTML, "text/html; charset=utf-8") }),
        )
        .route(
            "/app.js",
            get(|| async { asset(APP_JS, "text/javascript; charset=utf-8") }),
        )
        .route(
            "/style.css",
            get(|| async { asset(STYLE_CSS, "text/css; charset=utf-8") }),
        )
        .route("/api/state", get(state))
        .route("/api/events", get(events))
        .route("/api/frame/{camera}", get(frame))
        .route("/api/control", post(control))
        .route("/metrics", get(metrics))
        .route("/healthz", get(healthz))
        .layer(DefaultBodyLimit::max(4096))
        // Outermost: no route (nor the 404 of no route) answers a foreign Host.
        .layer(axum::middleware::from_fn_with_state(
            shared.hosts.clone(),
            crate::host::check,
        ))
        .with_state(shared)
}

async fn state(State(s): State<Arc<Shared>>) -> Response {
    let msg = lock(&s.view).state_message();
    json(StatusCode::OK, msg.to_string())
}

/// One page's event stream: the whole state first, then an update per record. A page that
/// falls `CHANNEL_DEPTH` messages behind is dropped (it reconnects and gets the state again).
struct ClientStream {
    first: Option<Arc<str>>,
    rx: BroadcastStream<Arc<str>>,
    shared: Arc<Shared>,
}

impl Stream for ClientStream {
    type Item = Result<Event, Infallible>;

    fn poll_next(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        if let Some(first) = self.first.take() {
            return Poll::Ready(Some(Ok(Event::default().event("state").data(&*first))));
        }
        match Pin::new(&mut self.rx).poll_next(cx) {
            Poll::Ready(Some(Ok(msg))) => {
                Poll::Ready(Some(Ok(Event::default().event("update").data(&*msg))))
            }
            Poll::Ready(Some(Err(BroadcastStreamRecvError::Lagged(n)))) => {
                tracing::warn!(missed = n, "console: a page fell behind the run: dropped");
                self.shared.metrics.clients_dropped.inc();
                Poll::Ready(None)
            }
            Poll::Ready(None) => Poll::Ready(None),
            Poll::Pending => Poll::Pending,
        }
    }
}

impl Drop for ClientStream {
    fn drop(&mut self) {
        self.shared.metrics.clients.dec();
    }
}

async fn events(State(s): State<Arc<Shared>>) -> impl IntoResponse {
    // Subscribe before taking the state: an update in between arrives twice, never not at
    // all (the page keeps track points by seq).
    let rx = BroadcastStream::new(s.events.subscribe());
    let first = lock(&s.view).state_message();
    s.metrics.clients.inc();
    let stream = ClientStream {
        first: Some(first),
        rx,
        shared: s.clone(),
    };
    (
        [(header::CACHE_CONTROL, "no-store")],
        Sse::new(stream).keep_alive(KeepAlive::new().interval(Duration::from_secs(5))),
    )
}

async fn frame(State(s): State<Arc<Shared>>, Path(camera): Path<String>) -> Response {
    let Some(entry) = lock(&s.frames).get(&camera) else {
        return error(
            StatusCode::NOT_FOUND,
            &format!("camera `{camera}` has no frame yet"),
        );
    };
    let seq = entry.seq;
    // Drawing and encoding run on the blocking pool, once per frame however many pages ask.
    let jpeg = tokio::task::spawn_blocking(move || entry.jpeg()).await;
    match jpeg {
        Ok(Ok(bytes)) => {
            let mut headers = HeaderMap::new();
            headers.insert(header::CONTENT_TYPE, HeaderValue::from_static("image/jpeg"));
            headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
            if let Ok(v) = HeaderValue::from_str(&seq.to_string()) {
                headers.insert("x-rgs-seq", v);
            }
            (headers, Bytes::from(bytes.as_ref().clone())).into_response()
        }
        Ok(Err(e)) => error(
            StatusCode::INTERNAL_SERVER_ERROR,
            &format!("frame {seq} of `{camera}`: {e}"),
        ),
        Err(e) => error(StatusCode::INTERNAL_SERVER_ERROR, &e.to_string()),
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ControlRequest {
    action: ControlAction,
    #[serde(default)]
    client: Option<String>,
}

/// Compares in time independent of where the strings differ.
fn same_token(given: &[u8], token: &[u8]) -> bool {
    given.len() == token.len()
        && given
            .iter()
            .zip(token)
            .fold(0u8, |acc, (a, b)| acc | (a ^ b))
            == 0
}

/// The name a client gave, cut to 64 visible characters.
fn client_name(addr: SocketAddr, name: Option<&str>) -> String {
    let name: String = name
        .unwrap_or("")
        .chars()
        .filter(|c| c.is_ascii_graphic() || *c == ' ')
        .take(64)
        .collect();
    let name = name.trim();
    if name.is_empty() {
        addr.to_string()
    } else {
        format!("{addr} {name}")
    }
}

async fn control(
    State(s): State<Arc<Shared>>,
    ConnectInfo(Peer(addr)): ConnectInfo<Peer>,
    headers: HeaderMap,
    body: Bytes,
) -> Response {
    let given = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .unwrap_or("");
    if !same_token(given.as_bytes(), s.cfg.token.as_bytes()) {
        s.metrics.controls_refused.inc();
        tracing::warn!(client = %addr, "console: a control without the run's token was refused");
        return error(
            StatusCode::UNAUTHORIZED,
            "controls need the token `rgs run --serve` printed at start (or RGS_CONSOLE_TOKEN): the page is read-only without it",
        );
    }
    let req: ControlRequest = match serde_json::from_slice(&body) {
        Ok(r) => r,
        Err(e) => {
            return error(
                StatusCode::BAD_REQUEST,
                &format!(
                    "control request: {e} (expected {{\"action\": \"pause\" | \"resume\", \"client\": \"name\"}})"
                ),
            );
        }
    };
    let client = client_name(addr, req.client.as_deref());
    let controls = s.controls.clone();
    let action = req.action;
    let asked = client.clone();
    // The run writes and syncs the control record: off the server's thread.
    let outcome = tokio::task::spawn_blocking(move || controls.control(action, &asked)).await;
    match outcome {
        Ok(Ok(ControlOutcome::Applied(rec))) => {
            tracing::warn!(control = action.as_str(), client = %client, from_seq = rec.from_seq, "crew control");
            let paused = (action == ControlAction::Pause).then(|| rec.clone());
            publish_control(&s, paused);
            json(
                StatusCode::OK,
                serde_json::json!({ "applied": true, "control": rec }).to_string(),
            )
        }
        Ok(Ok(ControlOutcome::Unchanged(paused))) => {
            let msg = match (&paused, action) {
                (Some(p), _) => format!(
                    "actuation is already paused, from frame set {} (asked by {})",
                    p.from_seq, p.client
                ),
                (None, _) => "actuation is not paused".to_string(),
            };
            error(StatusCode::CONFLICT, &msg)
        }
        Ok(Err(e)) => error(StatusCode::INTERNAL_SERVER_ERROR, &e.to_string()),
        Err(e) => error(StatusCode::INTERNAL_SERVER_ERROR, &e.to_string()),
    }
}

/// Every page learns the crew's control at once.
pub(crate) fn publish_control(s: &Shared, paused: Option<ControlRecord>) {
    s.metrics.set_paused(paused.is_some());
    let msg = {
        let mut v = lock(&s.view);
        v.paused = paused;
        v.update_message(None)
    };
    let _ = s.events.send(msg);
}

async fn metrics(State(s): State<Arc<Shared>>) -> Response {
    (
        [(
            header::CONTENT_TYPE,
            "application/openmetrics-text; version=1.0.0; charset=utf-8",
        )],
        s.metrics.encode(),
    )
        .into_response()
}

async fn healthz(State(s): State<Arc<Shared>>) -> Response {
    let v = lock(&s.view);
    json(StatusCode::OK, v.health().to_string())
}
