//! Frame sets from cameras' RTSP streams: one thread per stream decodes into a single slot
//! (the newest frame wins), and a set thread makes a frame set of each camera's newest
//! frame as soon as one camera has a new one, giving the other cameras that are playing
//! `frame_sync.tolerance_ms` to have theirs; a camera without one (lost, reconnecting, or
//! silent) is missing from the set, as a camera without a frame always is.

use super::RunError;
use rgs_engine::plan::RunPlan;
use rgs_frames::FrameSet;
use rgs_profile::{RtspTransport, Source};
use rgs_sources::rtsp::{Bell, StatusHandle, Stream, StreamOptions, Transport};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Default for `rtsp.timeout_s`.
const DEFAULT_TIMEOUT: Duration = Duration::from_secs(5);
/// The longest wait between looks at whether the run asked the streams to stop.
const WAKE: Duration = Duration::from_millis(100);

/// Where the set thread hands its frame sets.
pub trait SetSink: Send + Sync + 'static {
    /// A new set (the newest wins).
    fn put(&self, set: FrameSet);
    /// No more sets.
    fn close(&self);
    /// Whether the run stopped taking sets.
    fn is_closed(&self) -> bool;
}

/// Whether the profile's cameras are streams (all of them: the check refuses a mix).
pub fn is_stream_survey(plan: &RunPlan) -> bool {
    plan.profile
        .cameras
        .iter()
        .any(|c| matches!(c.source, Source::Rtsp(_)))
}

/// Starts every camera's stream and the thread that makes frame sets of them.
pub fn start(
    plan: &RunPlan,
    sink: Arc<dyn SetSink>,
) -> Result<(std::thread::JoinHandle<()>, Vec<StatusHandle>), RunError> {
    let bell = Arc::new(Bell::default());
    let mut streams = Vec::new();
    for cam in &plan.profile.cameras {
        let id = cam.id.to_string();
        let Source::Rtsp(r) = &cam.source else {
            return Err(RunError::Frames {
                camera: id,
                source: rgs_frames::SourceError::Io {
                    path: plan.base.clone(),
                    source: std::io::Error::other(
                        "a survey on streams takes every camera from an `rtsp` stream (or every camera from --frames)",
                    ),
                },
            });
        };
        let opts = StreamOptions {
            camera: id.clone(),
            url: r.url.as_str().to_string(),
            shown: r.url.redacted(),
            credentials: r.url.credentials(),
            transport: match r.transport {
                RtspTransport::Tcp => Transport::Tcp,
                RtspTransport::Udp => Transport::Udp,
            },
            timeout: r
                .timeout_s
                .map_or(DEFAULT_TIMEOUT, |s| Duration::from_secs_f64(s.get())),
            idle: r
                .stop_after_idle_s
                .map(|s| Duration::from_secs_f64(s.get())),
            max_pixels: plan.profile.classifier.frame_limits.max_pixels.get(),
        };
        let stream = Stream::start(opts, bell.clone()).map_err(|e| RunError::Output {
            what: "camera stream thread",
            path: r.url.redacted(),
            message: e.to_string(),
        })?;
        streams.push(stream);
    }
    let handles = streams.iter().map(Stream::status_handle).collect();
    let tolerance = Duration::from_secs_f64(plan.profile.frame_sync.tolerance_ms.get() / 1e3);
    let thread = std::thread::Builder::new()
        .name("rgs-stream-sets".into())
        .spawn(move || {
            make_sets(&streams, &bell, tolerance, sink.as_ref());
            sink.close();
            // Dropping the streams stops them.
            drop(streams);
        })
        .map_err(|e| RunError::Output {
            what: "live frame thread",
            path: String::new(),
            message: e.to_string(),
        })?;
    Ok((thread, handles))
}

/// Makes frame sets until the run stops taking them or every stream has ended.
fn make_sets(streams: &[Stream], bell: &Bell, tolerance: Duration, sink: &dyn SetSink) {
    let mut rung = bell.count();
    while !sink.is_closed() {
        if streams.iter().all(Stream::ended) {
            return;
        }
        if !streams.iter().any(Stream::has_frame) {
            rung = bell.wait_past(rung, Instant::now() + WAKE);
            continue;
        }
        // One camera has a new frame: the others that play get the tolerance to have theirs.
        let until = Instant::now() + tolerance;
        while Instant::now() < until
            && !streams.iter().all(|s| s.has_frame() || !s.playing())
            && !sink.is_closed()
        {
            rung = bell.wait_past(rung, until.min(Instant::now() + WAKE));
        }
        let mut set = FrameSet {
            frames: Vec::new(),
            missing: Vec::new(),
        };
        for s in streams {
            match s.take() {
                Some(f) => set.frames.push(f),
                None => set.missing.push(s.camera().to_string()),
            }
        }
        if !set.frames.is_empty() {
            sink.put(set);
        }
    }
}
