//! A camera's RTSP stream (H.264): RTSP/RTP by `retina` on a one-thread tokio runtime of
//! the stream's own, frames decoded in-process by Cisco's OpenH264 (built from source),
//! the newest frame kept in a single slot (the newest frame wins, as for a watched folder).
//!
//! A frame's capture time comes from the stream's RTCP sender reports once one came (the
//! camera's clock, mapped from the frame's RTP time), else from this machine's clock when
//! it arrived; the frame says which ([`CaptureBasis`]). A stream that fails to connect,
//! stops, or sends nothing for the timeout is dropped and connected again with backoff
//! (0.5 s, doubling to 8 s); its [`StreamStatus`] says where it is, for the console.

mod decode;
mod error;
mod session;

use rgs_frames::{CaptureBasis, Frame};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// First wait before connecting again.
const BACKOFF_START: Duration = Duration::from_millis(500);
/// Longest wait before connecting again.
const BACKOFF_MAX: Duration = Duration::from_secs(8);

/// How RTP comes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transport {
    /// Interleaved on the RTSP connection.
    Tcp,
    /// UDP.
    Udp,
}

/// What a stream needs.
#[derive(Clone)]
pub struct StreamOptions {
    /// The camera.
    pub camera: String,
    /// The URL, with credentials if any.
    pub url: String,
    /// The URL as logs show it (no credentials).
    pub shown: String,
    /// `(user, password)`.
    pub credentials: Option<(String, String)>,
    /// TCP or UDP.
    pub transport: Transport,
    /// A connection silent for this long is dropped and made again.
    pub timeout: Duration,
    /// End when no frame came for this long (`None`: never).
    pub idle: Option<Duration>,
    /// Largest frame accepted, in pixels.
    pub max_pixels: u64,
}

impl std::fmt::Debug for StreamOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StreamOptions")
            .field("camera", &self.camera)
            .field("url", &self.shown)
            .field("transport", &self.transport)
            .field("timeout", &self.timeout)
            .field("idle", &self.idle)
            .finish_non_exhaustive()
    }
}

/// Where a stream is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StreamState {
    /// Connecting (DESCRIBE, SETUP, PLAY).
    Connecting,
    /// Playing: frames come.
    Playing,
    /// Lost; connecting again after the backoff.
    Reconnecting,
    /// Ended (idle for `stop_after_idle_s`, or the run stopped it).
    Ended,
}

impl StreamState {
    /// The word the console and `/metrics` use.
    pub fn as_str(self) -> &'static str {
        match self {
            StreamState::Connecting => "connecting",
            StreamState::Playing => "playing",
            StreamState::Reconnecting => "reconnecting",
            StreamState::Ended => "ended",
        }
    }
}

/// A stream's state, for the console.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamStatus {
    /// The camera.
    pub camera: String,
    /// The URL without credentials.
    pub url: String,
    /// Where it is.
    pub state: StreamState,
    /// Sessions started (PLAY answered).
    pub sessions: u64,
    /// Times it was lost, or could not connect, and was tried again.
    pub reconnects: u64,
    /// Frames decoded.
    pub frames: u64,
    /// Frames replaced by newer ones before the loop took them.
    pub replaced: u64,
    /// How long ago the newest frame came.
    pub last_frame_age: Option<Duration>,
    /// The newest frame's time basis.
    pub capture_basis: Option<CaptureBasis>,
    /// Why it was last lost, or could not connect.
    pub last_error: Option<String>,
}

/// Wakes whoever waits for a frame of any of several streams.
#[derive(Debug, Default)]
pub struct Bell {
    rung: Mutex<u64>,
    cv: Condvar,
}

impl Bell {
    fn ring(&self) {
        let mut g = self.rung.lock().unwrap_or_else(|e| e.into_inner());
        *g += 1;
        self.cv.notify_all();
    }

    /// How often it has rung so far.
    pub fn count(&self) -> u64 {
        *self.rung.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Waits until it has rung more than `seen` times, or `until`; the count now.
    pub fn wait_past(&self, seen: u64, until: Instant) -> u64 {
        let mut g = self.rung.lock().unwrap_or_else(|e| e.into_inner());
        while *g <= seen {
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            g = self
                .cv
                .wait_timeout(g, left)
                .map(|(g, _)| g)
                .unwrap_or_else(|e| e.into_inner().0);
        }
        *g
    }
}

struct Slot {
    /// The newest frame not taken yet.
    frame: Option<Frame>,
    status: StreamStatus,
    last_frame_at: Option<Instant>,
}

/// What the stream's thread and its readers share.
struct Shared {
    slot: Mutex<Slot>,
    bell: Arc<Bell>,
}

impl Shared {
    fn lock(&self) -> std::sync::MutexGuard<'_, Slot> {
        self.slot.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn set_state(&self, state: StreamState, error: Option<String>) {
        {
            let mut g = self.lock();
            if state == StreamState::Reconnecting {
                g.status.reconnects += 1;
            }
            if state == StreamState::Playing && g.status.state != StreamState::Playing {
                g.status.sessions += 1;
            }
            g.status.state = state;
            if error.is_some() {
                g.status.last_error = error;
            }
        }
        self.bell.ring();
    }

    fn put(&self, frame: Frame) {
        {
            let mut g = self.lock();
            g.status.frames += 1;
            g.status.capture_basis = frame.capture_basis;
            g.last_frame_at = Some(Instant::now());
            if g.frame.replace(frame).is_some() {
                g.status.replaced += 1;
            }
        }
        self.bell.ring();
    }

    fn last_frame_at(&self) -> Option<Instant> {
        self.lock().last_frame_at
    }
}

/// A camera's RTSP stream, read on a thread of its own from [`Stream::start`] until it is
/// dropped (or idle for [`StreamOptions::idle`]).
pub struct Stream {
    camera: String,
    shared: Arc<Shared>,
    stop: Option<tokio::sync::watch::Sender<bool>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl std::fmt::Debug for Stream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Stream")
            .field("camera", &self.camera)
            .field("status", &self.status())
            .finish_non_exhaustive()
    }
}

impl Stream {
    /// Starts reading the stream; `bell` rings on each new frame and change of state.
    pub fn start(opts: StreamOptions, bell: Arc<Bell>) -> std::io::Result<Stream> {
        let shared = Arc::new(Shared {
            slot: Mutex::new(Slot {
                frame: None,
                status: StreamStatus {
                    camera: opts.camera.clone(),
                    url: opts.shown.clone(),
                    state: StreamState::Connecting,
                    sessions: 0,
                    reconnects: 0,
                    frames: 0,
                    replaced: 0,
                    last_frame_age: None,
                    capture_basis: None,
                    last_error: None,
                },
                last_frame_at: None,
            }),
            bell,
        });
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        let (stop, stopped) = tokio::sync::watch::channel(false);
        let s = shared.clone();
        let camera = opts.camera.clone();
        let thread = std::thread::Builder::new()
            .name(format!("rgs-rtsp-{}", opts.camera))
            .spawn(move || {
                runtime.block_on(session::run(opts, s.clone(), stopped));
                s.set_state(StreamState::Ended, None);
            })?;
        Ok(Stream {
            camera,
            shared,
            stop: Some(stop),
            thread: Some(thread),
        })
    }

    /// The camera.
    pub fn camera(&self) -> &str {
        &self.camera
    }

    /// The newest frame not taken yet.
    pub fn take(&self) -> Option<Frame> {
        self.shared.lock().frame.take()
    }

    /// Whether a frame waits to be taken.
    pub fn has_frame(&self) -> bool {
        self.shared.lock().frame.is_some()
    }

    /// Whether the stream has ended (and holds no frame).
    pub fn ended(&self) -> bool {
        let g = self.shared.lock();
        g.status.state == StreamState::Ended && g.frame.is_none()
    }

    /// Where the stream is.
    pub fn status(&self) -> StreamStatus {
        status_of(&self.shared)
    }

    /// A handle on its state for others (the console) to read.
    pub fn status_handle(&self) -> StatusHandle {
        StatusHandle(self.shared.clone())
    }

    /// Whether it is playing (a frame may come soon).
    pub fn playing(&self) -> bool {
        self.shared.lock().status.state == StreamState::Playing
    }

    /// Stops the stream and waits for its thread.
    pub fn stop(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(true);
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Stream {
    fn drop(&mut self) {
        self.stop();
    }
}

/// A stream's state, readable while the stream's owner runs it elsewhere.
#[derive(Clone)]
pub struct StatusHandle(Arc<Shared>);

impl std::fmt::Debug for StatusHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_tuple("StatusHandle").field(&self.status()).finish()
    }
}

impl StatusHandle {
    /// Where the stream is now.
    pub fn status(&self) -> StreamStatus {
        status_of(&self.0)
    }
}

fn status_of(shared: &Shared) -> StreamStatus {
    let g = shared.lock();
    let mut s = g.status.clone();
    s.last_frame_age = g.last_frame_at.map(|t| t.elapsed());
    s
}
