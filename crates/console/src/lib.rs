//! The live console of `rgs run --serve`: a web page served by the runtime itself for the
//! crew on the boat, with no network beyond the boat's own (every asset is embedded).
//!
//! - [`Console::start`] binds the address and serves, on a one-thread tokio runtime of its
//!   own, the page, the live state as Server-Sent Events, each camera's latest frame with its
//!   patch overlay, `/metrics` (Prometheus text format) and `/healthz`.
//! - The survey loop calls [`Console::publish`] after each record is written. It never waits
//!   on a client: it updates the state under a lock no client holds across I/O and puts one
//!   message on a broadcast channel. A client that falls behind the channel, or whose socket
//!   does not take a write for [`ConsoleConfig::stall_timeout`], is dropped.
//! - Frames are kept decoded, one per camera, and drawn and JPEG-encoded only when a page
//!   asks for them: at most at the page's own rate, on the console's thread pool.
//! - Every route answers only requests addressed to the console by a name it knows (the
//!   bound address, `localhost`, `127.0.0.1`, `[::1]`, [`ConsoleConfig::hosts`]); any other
//!   `Host` gets 421 Misdirected Request, so a page elsewhere cannot read the console
//!   through DNS rebinding.
//! - The crew can pause and resume actuation, and nothing else, through [`Controls`]; both
//!   need the run's token (`Authorization: Bearer …`). Without it the page is read-only.

mod frames;
mod host;
pub mod metrics;
mod nice;
mod reply;
mod server;
mod stall;
mod view;
pub mod web;

pub use frames::LiveFrame;
pub use host::{AllowedHosts, host_name};
pub use view::{GpsView, StreamView, TrackPoint};

use rgs_log::{ControlAction, ControlRecord, DecisionRecord, LogError};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Console errors.
#[derive(Debug, thiserror::Error)]
pub enum ConsoleError {
    /// The address could not be bound.
    #[error("console: cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The console's thread or runtime could not start.
    #[error("console: cannot start its server: {0}")]
    Start(String),
    /// A host name to answer to is not a name or an address.
    #[error("console: {0}")]
    Host(String),
    /// The control token is unusable.
    #[error(
        "console: the control token must be 16 to 128 visible ASCII characters (got {len} characters)"
    )]
    Token {
        /// Its length.
        len: usize,
    },
}

/// What a crew control did.
#[derive(Debug, Clone, PartialEq)]
pub enum ControlOutcome {
    /// The control was written to the decision log and applies from its `from_seq`.
    Applied(ControlRecord),
    /// Nothing to do: actuation was already in that state (the pause in force, if any).
    Unchanged(Option<ControlRecord>),
}

/// The run's side of the crew controls: writes a control to the decision log (durably,
/// before it returns) and applies it from the next frame set.
pub trait Controls: Send + Sync + 'static {
    /// Pause or resume actuation, asked by `client`. An error is the decision log's: the
    /// control was not written, and is not in force.
    fn control(&self, action: ControlAction, client: &str) -> Result<ControlOutcome, LogError>;
}

/// How the console is set up.
#[derive(Debug, Clone)]
pub struct ConsoleConfig {
    /// Where to listen.
    pub addr: SocketAddr,
    /// The control token (16 to 128 visible ASCII characters).
    pub token: String,
    /// The profile's name.
    pub profile_name: String,
    /// The classifier's classes, in output order.
    pub classes: Vec<String>,
    /// The cameras, in profile order.
    pub cameras: Vec<String>,
    /// The decision policy's α, when it has one.
    pub alpha: Option<f64>,
    /// The latency budget per frame set (ms), when the profile sets one.
    pub budget_ms: Option<f64>,
    /// Track points kept for the page.
    pub track_points: usize,
    /// A client whose socket takes no write for this long is dropped.
    pub stall_timeout: Duration,
    /// Host names the console answers to besides its address, `localhost`, `127.0.0.1`
    /// and `[::1]` (`rgs run --serve-host NAME`; `NAME` or `NAME:PORT`, the port is not
    /// compared).
    pub hosts: Vec<String>,
}

impl ConsoleConfig {
    /// The defaults for a profile: 500 track points, clients dropped after a 5 s stall.
    pub fn new(addr: SocketAddr, token: String) -> ConsoleConfig {
        ConsoleConfig {
            addr,
            token,
            profile_name: String::new(),
            classes: Vec::new(),
            cameras: Vec::new(),
            alpha: None,
            budget_ms: None,
            track_points: 500,
            stall_timeout: Duration::from_secs(5),
            hosts: Vec::new(),
        }
    }
}

/// What the loop hands over with each record.
#[derive(Debug, Default)]
pub struct Published {
    /// Each camera's frame as analysed (moved, not copied), when frames were kept.
    pub frames: Vec<LiveFrame>,
    /// Each dispenser's devices left.
    pub inventories: Vec<(String, u32)>,
    /// The boat's GPS, when the profile names a position source.
    pub gps: Option<GpsView>,
}

/// State shared by the loop and the server.
struct Shared {
    cfg: ConsoleConfig,
    hosts: Arc<AllowedHosts>,
    view: Mutex<view::Live>,
    frames: Mutex<frames::Latest>,
    metrics: metrics::Metrics,
    events: tokio::sync::broadcast::Sender<Arc<str>>,
    controls: Arc<dyn Controls>,
}

/// A running console. Dropping it stops the server.
pub struct Console {
    shared: Arc<Shared>,
    addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl std::fmt::Debug for Console {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Console").field("addr", &self.addr).finish()
    }
}

/// Messages a client may fall behind by before it is dropped.
const CHANNEL_DEPTH: usize = 64;

impl Console {
    /// Binds `cfg.addr` (before returning, so a taken port is an error at start) and serves
    /// on a thread of its own.
    pub fn start(cfg: ConsoleConfig, controls: Arc<dyn Controls>) -> Result<Console, ConsoleError> {
        let len = cfg.token.chars().count();
        if !(16..=128).contains(&len) || !cfg.token.chars().all(|c| c.is_ascii_graphic()) {
            return Err(ConsoleError::Token { len });
        }
        let listener =
            std::net::TcpListener::bind(cfg.addr).map_err(|source| ConsoleError::Bind {
                addr: cfg.addr,
                source,
            })?;
        let addr = listener.local_addr().map_err(|source| ConsoleError::Bind {
            addr: cfg.addr,
            source,
        })?;
        listener
            .set_nonblocking(true)
            .map_err(|e| ConsoleError::Start(e.to_string()))?;
        let metrics = metrics::Metrics::new();
        let hosts = AllowedHosts::new(addr, &cfg.hosts, "rgs run --serve-host NAME")?
            .counted(metrics.hosts_refused.clone());
        let (events, _) = tokio::sync::broadcast::channel(CHANNEL_DEPTH);
        let shared = Arc::new(Shared {
            view: Mutex::new(view::Live::new(&cfg)),
            frames: Mutex::new(frames::Latest::default()),
            metrics,
            events,
            controls,
            hosts: Arc::new(hosts),
            cfg,
        });
        let (stop, stopped) = tokio::sync::oneshot::channel();
        // The console's threads (the server, and the pool that draws and encodes frames)
        // run at a lower priority than the survey loop: on a busy core the loop goes first.
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .max_blocking_threads(2)
            .on_thread_start(nice::lower_this_thread)
            .build()
            .map_err(|e| ConsoleError::Start(e.to_string()))?;
        let s = shared.clone();
        let thread = std::thread::Builder::new()
            .name("rgs-console".into())
            .spawn(move || {
                nice::lower_this_thread();
                runtime.block_on(server::serve(listener, s, stopped))
            })
            .map_err(|e| ConsoleError::Start(e.to_string()))?;
        Ok(Console {
            shared,
            addr,
            stop: Some(stop),
            thread: Some(thread),
        })
    }

    /// The address it listens on (the port chosen when `:0` was asked for).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Seeds the state with the records already in a resumed log (counters, track).
    pub fn seed(&self, earlier: &[DecisionRecord], paused: Option<ControlRecord>) {
        let mut v = lock(&self.shared.view);
        for rec in earlier {
            v.apply(rec, &[]);
            self.shared.metrics.record(rec);
        }
        v.paused = paused;
        self.shared.metrics.set_paused(v.paused.is_some());
    }

    /// Publishes a record just written to the decision log: never blocks on a client.
    pub fn publish(&self, rec: &DecisionRecord, published: Published) {
        self.shared.metrics.record(rec);
        let msg = {
            let mut v = lock(&self.shared.view);
            if let Some(g) = published.gps {
                self.shared.metrics.set_gps(&g);
                v.gps = Some(g);
            }
            let point = v.apply(rec, &published.inventories);
            v.update_message(Some(point))
        };
        if !published.frames.is_empty() {
            lock(&self.shared.frames).replace(rec, published.frames);
        }
        // No receiver (no page open) is not an error.
        let _ = self.shared.events.send(msg);
    }

    /// Publishes a crew control written by the run (the console's own control handler
    /// publishes those it applies).
    pub fn publish_control(&self, paused: Option<ControlRecord>) {
        server::publish_control(&self.shared, paused);
    }

    /// The cameras' streams as they are now: `/metrics` at once, and the pages when a
    /// stream's state or reconnect count changed (a stream that is down yields no record).
    pub fn set_streams(&self, streams: Vec<StreamView>) {
        self.shared.metrics.set_streams(&streams);
        let msg = {
            let mut v = lock(&self.shared.view);
            let changed = v.streams.len() != streams.len()
                || v.streams
                    .iter()
                    .zip(&streams)
                    .any(|(a, b)| a.state != b.state || a.reconnects != b.reconnects);
            v.streams = streams;
            changed.then(|| v.update_message(None))
        };
        if let Some(msg) = msg {
            let _ = self.shared.events.send(msg);
        }
    }

    /// Publishes the end of the run (the page says the survey has ended, and why).
    pub fn publish_end(&self, why: &str) {
        let msg = {
            let mut v = lock(&self.shared.view);
            v.ended = Some(why.to_string());
            v.update_message(None)
        };
        let _ = self.shared.events.send(msg);
    }
}

impl Drop for Console {
    fn drop(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Locks a mutex, taking over a poisoned one (a panicked client handler must not stop the
/// console, let alone the run).
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}
