//! One stream's life: connect (DESCRIBE, SETUP, PLAY, each bounded by the timeout), take
//! frames until the stream stops or goes silent, wait the backoff, connect again.

use super::decode::{Clock, Decoder};
use super::error::StreamError;
use super::{BACKOFF_MAX, BACKOFF_START, Shared, StreamOptions, StreamState, Transport};
use futures::StreamExt;
use retina::client::{Credentials, Demuxed, PlayOptions, Session, SessionOptions, SetupOptions};
use retina::codec::{CodecItem, FrameFormat};
use rgs_frames::{Frame, Payload};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime};
use tokio::sync::watch;

/// Why a session ended.
enum Ended {
    /// The run stopped the stream, or it was idle for `stop_after_idle_s`.
    Stop,
    /// Lost (the words go to the status and the log).
    Lost(String),
}

/// Runs the stream until the run stops it or it is idle for `opts.idle`.
pub(super) async fn run(opts: StreamOptions, shared: Arc<Shared>, mut stop: watch::Receiver<bool>) {
    let started = Instant::now();
    let mut backoff = BACKOFF_START;
    let mut session = 0u64;
    loop {
        if *stop.borrow() || idle_over(&opts, &shared, started) {
            return;
        }
        shared.set_state(StreamState::Connecting, None);
        let connected = tokio::select! {
            _ = stop.changed() => return,
            c = tokio::time::timeout(opts.timeout, connect(&opts)) => c,
        };
        let why = match connected {
            Err(_) => format!(
                "no answer within {:.1} s while connecting",
                opts.timeout.as_secs_f64()
            ),
            Ok(Err(e)) => e.to_string(),
            Ok(Ok(demuxed)) => {
                session += 1;
                shared.set_state(StreamState::Playing, None);
                tracing::info!(camera = %opts.camera, url = %opts.shown, session, "camera stream playing");
                match play(&opts, &shared, demuxed, session, &mut stop, started).await {
                    Ended::Stop => return,
                    Ended::Lost(why) => {
                        // It played: the next attempt starts from the shortest wait.
                        backoff = BACKOFF_START;
                        why
                    }
                }
            }
        };
        tracing::warn!(camera = %opts.camera, url = %opts.shown, error = %why, retry_in_s = backoff.as_secs_f64(), "camera stream lost; connecting again");
        shared.set_state(StreamState::Reconnecting, Some(why));
        tokio::select! {
            _ = stop.changed() => return,
            _ = tokio::time::sleep(backoff) => {}
        }
        backoff = (backoff * 2).min(BACKOFF_MAX);
    }
}

/// Whether no frame came for `opts.idle` (counted from the start before the first frame).
fn idle_over(opts: &StreamOptions, shared: &Shared, started: Instant) -> bool {
    opts.idle.is_some_and(|idle| {
        let since = shared.last_frame_at().unwrap_or(started);
        since.elapsed() >= idle
    })
}

/// DESCRIBE, SETUP of the first H.264 video stream, PLAY.
async fn connect(opts: &StreamOptions) -> Result<Demuxed, StreamError> {
    let url = url::Url::parse(&opts.url)?;
    let creds = opts
        .credentials
        .clone()
        .map(|(username, password)| Credentials { username, password });
    let mut session = Session::describe(
        url,
        SessionOptions::default()
            .creds(creds)
            .user_agent(format!("rgs/{}", env!("CARGO_PKG_VERSION"))),
    )
    .await
    .map_err(|e| redact(&e.to_string(), opts))?;
    let index = session
        .streams()
        .iter()
        .position(|s| s.media() == "video" && s.encoding_name().eq_ignore_ascii_case("h264"))
        .ok_or_else(|| {
            let offered: Vec<String> = session
                .streams()
                .iter()
                .map(|s| format!("{}/{}", s.media(), s.encoding_name()))
                .collect();
            StreamError::NoH264(offered.join(", "))
        })?;
    let transport = match opts.transport {
        Transport::Tcp => retina::client::Transport::Tcp(Default::default()),
        Transport::Udp => retina::client::Transport::Udp(Default::default()),
    };
    session
        .setup(
            index,
            SetupOptions::default()
                .transport(transport)
                .frame_format(FrameFormat::SIMPLE),
        )
        .await
        .map_err(|e| redact(&e.to_string(), opts))?;
    let playing = session
        .play(PlayOptions::default())
        .await
        .map_err(|e| redact(&e.to_string(), opts))?;
    playing.demuxed().map_err(|e| redact(&e.to_string(), opts))
}

/// An RTSP error with the URL's credentials taken out of its words.
fn redact(message: &str, opts: &StreamOptions) -> StreamError {
    StreamError::Rtsp(redacted(message, opts))
}

/// Words without the URL's credentials.
fn redacted(message: &str, opts: &StreamOptions) -> String {
    if opts.url == opts.shown {
        return message.to_string();
    }
    message.replace(&opts.url, &opts.shown)
}

/// Takes the session's frames into the slot until it ends.
async fn play(
    opts: &StreamOptions,
    shared: &Shared,
    mut demuxed: Demuxed,
    session: u64,
    stop: &mut watch::Receiver<bool>,
    started: Instant,
) -> Ended {
    let mut decoder = match Decoder::new(opts.max_pixels) {
        Ok(d) => d,
        Err(e) => return Ended::Lost(format!("the H.264 decoder did not start: {e}")),
    };
    let mut clock = Clock::default();
    let mut failures = 0u32;
    // How often the idle limit is looked at while frames do not come.
    let tick = opts.timeout.min(Duration::from_millis(500));
    let mut last_item = Instant::now();
    loop {
        let item = tokio::select! {
            _ = stop.changed() => return Ended::Stop,
            item = tokio::time::timeout(tick, demuxed.next()) => item,
        };
        let item = match item {
            Err(_) => {
                if idle_over(opts, shared, started) {
                    return Ended::Stop;
                }
                if last_item.elapsed() >= opts.timeout {
                    return Ended::Lost(format!(
                        "nothing came for {:.1} s",
                        opts.timeout.as_secs_f64()
                    ));
                }
                continue;
            }
            Ok(None) => return Ended::Lost("the server ended the stream".to_string()),
            Ok(Some(Err(e))) => return Ended::Lost(redacted(&e.to_string(), opts)),
            Ok(Some(Ok(item))) => item,
        };
        last_item = Instant::now();
        match item {
            CodecItem::Rtcp(pkt) => clock.rtcp(&pkt),
            CodecItem::VideoFrame(f) => {
                let arrival_ms = SystemTime::now()
                    .duration_since(SystemTime::UNIX_EPOCH)
                    .map_or(0, |d| d.as_millis() as i64);
                let ts = f.timestamp();
                match decoder.decode(f.data()) {
                    Ok(Some(pic)) => {
                        failures = 0;
                        let (timestamp_ms, basis) = clock.capture(ts, arrival_ms);
                        shared.put(Frame {
                            camera: opts.camera.clone(),
                            source: format!(
                                "{}#session={session}&t={:.3}",
                                opts.shown,
                                ts.elapsed_secs()
                            ),
                            timestamp_ms: Some(timestamp_ms),
                            gps: None,
                            capture_basis: Some(basis),
                            payload: Payload::Raw {
                                width: pic.width,
                                height: pic.height,
                                encoding: "rgb8".to_string(),
                                step: pic.width * 3,
                                data: pic.rgb,
                            },
                        });
                    }
                    Ok(None) => {}
                    Err(e) => {
                        failures += 1;
                        tracing::warn!(camera = %opts.camera, error = %e, "a stream frame could not be decoded; skipped");
                        if failures >= 30 {
                            return Ended::Lost(format!(
                                "30 frames in a row could not be decoded ({e})"
                            ));
                        }
                    }
                }
            }
            _ => {}
        }
        if idle_over(opts, shared, started) {
            return Ended::Stop;
        }
    }
}
