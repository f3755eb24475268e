//! Frames, and how frames of several cameras become frame sets.
//!
//! The frame model ([`Frame`], [`Payload`]) that every source produces and every reader
//! analyses; the folder and list-file sources ([`files`]: what they accept and refuse,
//! sorted by EXIF time, then name); and frame-set matching: frames of several cameras are
//! matched by timestamp within a tolerance, and a camera without a frame in a set is
//! reported as missing. Sources that need more than the file system (a watched folder, a
//! ROS 2 bag) are in `rgs-sources`; they hand over frames whose pixels are read later
//! through [`Deferred`].

pub mod files;

pub use files::{FolderOptions, Refusal, Symlinks, folder, list, read_frame};

use std::path::PathBuf;
use std::sync::Arc;

/// Frame source errors.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// A folder, list or bag could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// An MCAP file could not be parsed.
    #[error("{path}: not a readable MCAP file: {message}")]
    Mcap {
        /// The bag.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// A bag has no such topic.
    #[error("{path}: no topic `{topic}` (topics: {available})")]
    NoTopic {
        /// The bag.
        path: PathBuf,
        /// The topic asked for.
        topic: String,
        /// The topics in the bag.
        available: String,
    },
    /// A message could not be decoded.
    #[error("{path}: topic {topic} message {index}: {message}")]
    Message {
        /// The bag.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Message index on the topic.
        index: usize,
        /// Why.
        message: String,
    },
}

/// A frame's pixels, before decoding.
#[derive(Debug, Clone, PartialEq)]
pub enum Payload {
    /// An image file on disk (JPEG/PNG/TIFF) that a file source accepted: read it with
    /// [`read_frame`] (the path is a link's resolved target where links are allowed).
    File(PathBuf),
    /// An encoded image in memory (`CompressedImage`): `format` is its ROS format string.
    Encoded {
        /// `jpeg`, `png`, ...
        format: String,
        /// The bytes.
        bytes: Vec<u8>,
    },
    /// A file entry refused before any byte of it was read (a symbolic link, not a
    /// regular file, over `max_bytes`, unreadable): the run records a fail-safe decision
    /// whose cause is `reason`, and goes on.
    Refused {
        /// Why.
        reason: Refusal,
    },
    /// Pixels listed by a source but not read yet (a ROS 2 bag's message: a bag's messages
    /// are never all in memory): read them with [`Deferred::read`] when the frame is
    /// analysed.
    Deferred(DeferredPayload),
    /// Raw pixels (`Image`).
    Raw {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
        /// ROS encoding (`rgb8`, `bgr8`, `mono8`, ...).
        encoding: String,
        /// Bytes per row.
        step: u32,
        /// The pixels.
        data: Vec<u8>,
    },
}

/// Pixels that a source listed and reads only when the frame is analysed.
pub trait Deferred: std::fmt::Debug + Send + Sync {
    /// Reads and decodes them: [`Payload::Encoded`] or [`Payload::Raw`], checked against the
    /// source's limits again before any byte is read.
    fn read(&self) -> Result<Payload, ReadError>;
    /// How many bytes reading them takes.
    fn len(&self) -> u64;
    /// Whether there is nothing to read.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The source's own type, for the source's tests.
    fn as_any(&self) -> &dyn std::any::Any;
}

/// Why a [`Deferred`] read failed (the source's words: which byte, which limit).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct ReadError(pub String);

/// A shared [`Deferred`] read; two are equal when they are the same read.
#[derive(Debug, Clone)]
pub struct DeferredPayload(pub Arc<dyn Deferred>);

impl DeferredPayload {
    /// Wraps a source's deferred read.
    pub fn new(d: impl Deferred + 'static) -> DeferredPayload {
        DeferredPayload(Arc::new(d))
    }

    /// Reads and decodes the pixels.
    pub fn read(&self) -> Result<Payload, ReadError> {
        self.0.read()
    }
}

impl PartialEq for DeferredPayload {
    fn eq(&self, other: &DeferredPayload) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// One camera frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Camera id.
    pub camera: String,
    /// Where it came from, for logs (`path`, or `bag.mcap#topic@index`).
    pub source: String,
    /// Capture time, ms since the Unix epoch.
    pub timestamp_ms: Option<i64>,
    /// GPS fix from EXIF.
    pub gps: Option<rgs_exif::Gps>,
    /// Where a stream frame's capture time comes from (`None`: a file's or a bag's own).
    pub capture_basis: Option<CaptureBasis>,
    /// The pixels.
    pub payload: Payload,
}

/// Where a stream frame's capture time comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CaptureBasis {
    /// The stream's RTCP sender reports (the camera's clock, mapped from its RTP time).
    Rtcp,
    /// This machine's clock when the frame arrived (no sender report yet).
    Arrival,
}

impl CaptureBasis {
    /// The log's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            CaptureBasis::Rtcp => "rtcp",
            CaptureBasis::Arrival => "arrival",
        }
    }
}

impl Frame {
    /// A refused file entry of `camera`.
    pub fn refused(camera: &str, path: &std::path::Path, reason: Refusal) -> Frame {
        Frame {
            camera: camera.to_string(),
            source: path.display().to_string(),
            timestamp_ms: None,
            gps: None,
            capture_basis: None,
            payload: Payload::Refused { reason },
        }
    }

    /// Whether the entry was refused ([`Payload::Refused`]).
    pub fn is_refused(&self) -> bool {
        matches!(self.payload, Payload::Refused { .. })
    }
}

/// Frames of several cameras that belong together (`F` is [`Frame`] for the frame sources;
/// `rgs-batch` matches frames that were analysed elsewhere with the same rule).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameSet<F = Frame> {
    /// The frames, in camera order, one per camera that had one.
    pub frames: Vec<F>,
    /// Cameras without a frame in this set.
    pub missing: Vec<String>,
}

/// What frame-set matching needs to know of a frame.
pub trait Timed {
    /// Capture time, ms since the Unix epoch.
    fn time_ms(&self) -> Option<i64>;
    /// The name it is logged under (the order of frames with the same time).
    fn source(&self) -> &str;
    /// A refused file entry (see [`match_frame_sets`]).
    fn refused(&self) -> bool {
        false
    }
}

impl Timed for Frame {
    fn time_ms(&self) -> Option<i64> {
        self.timestamp_ms
    }
    fn source(&self) -> &str {
        &self.source
    }
    fn refused(&self) -> bool {
        self.is_refused()
    }
}

/// Sorts one camera's frames as a folder source does: by time (frames without one last),
/// then by name.
pub fn sort_frames<F: Timed>(frames: &mut [F]) {
    frames.sort_by(|a, b| {
        (a.time_ms().is_none(), a.time_ms(), a.source()).cmp(&(
            b.time_ms().is_none(),
            b.time_ms(),
            b.source(),
        ))
    });
}

impl FrameSet {
    /// The set's time: the earliest frame time.
    pub fn timestamp_ms(&self) -> Option<i64> {
        self.frames.iter().filter_map(|f| f.timestamp_ms).min()
    }
    /// The first EXIF GPS fix among the frames.
    pub fn gps(&self) -> Option<rgs_exif::Gps> {
        self.frames.iter().find_map(|f| f.gps)
    }
}

/// Matches the frames of several cameras into frame sets: the earliest pending frame opens
/// a set and each other camera contributes its next frame when it is within `tolerance_ms`,
/// else it is missing from that set. Frames without timestamps are matched by position.
///
/// A refused frame ([`Payload::Refused`]) has no time: when the other frames are timed it
/// makes a set of its own when it reaches the head of its camera's queue (so that its
/// record names it), and it does not turn the matching into matching by position.
pub fn match_frame_sets<F: Timed>(
    cameras: &[String],
    per_camera: Vec<Vec<F>>,
    tolerance_ms: f64,
) -> Vec<FrameSet<F>> {
    let timed = per_camera
        .iter()
        .all(|fs| fs.iter().all(|f| f.time_ms().is_some() || f.refused()));
    let mut queues: Vec<std::collections::VecDeque<F>> =
        per_camera.into_iter().map(Into::into).collect();
    let mut sets = Vec::new();
    loop {
        if timed
            && let Some(q) = queues
                .iter_mut()
                .find(|q| q.front().is_some_and(|f| f.time_ms().is_none()))
            && let Some(f) = q.pop_front()
        {
            sets.push(FrameSet {
                frames: vec![f],
                missing: Vec::new(),
            });
            continue;
        }
        let heads: Vec<Option<i64>> = queues
            .iter()
            .map(|q| q.front().map(|f| f.time_ms().unwrap_or(0)))
            .collect();
        if heads.iter().all(Option::is_none) {
            break;
        }
        let earliest = heads.iter().flatten().copied().min().unwrap_or(0);
        let mut frames = Vec::new();
        let mut missing = Vec::new();
        for (i, q) in queues.iter_mut().enumerate() {
            let take = match (timed, heads[i]) {
                (_, None) => false,
                (true, Some(t)) => (t - earliest) as f64 <= tolerance_ms,
                (false, Some(_)) => true,
            };
            match (take, q.pop_front()) {
                (true, Some(f)) => frames.push(f),
                (false, Some(f)) => {
                    q.push_front(f);
                    missing.push(cameras.get(i).cloned().unwrap_or_default());
                }
                (_, None) => missing.push(cameras.get(i).cloned().unwrap_or_default()),
            }
        }
        sets.push(FrameSet { frames, missing });
    }
    sets
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f(cam: &str, t: i64) -> Frame {
        Frame {
            camera: cam.into(),
            source: format!("{cam}-{t}"),
            timestamp_ms: Some(t),
            gps: None,
            capture_basis: None,
            payload: Payload::File(PathBuf::from("x.jpg")),
        }
    }

    #[test]
    fn matching_with_a_missing_camera() {
        let cams = vec!["port".to_string(), "starboard".to_string()];
        let sets = match_frame_sets(
            &cams,
            vec![
                vec![f("port", 0), f("port", 200), f("port", 400)],
                vec![f("starboard", 10), f("starboard", 420)],
            ],
            50.0,
        );
        assert_eq!(sets.len(), 3);
        assert_eq!(sets[0].frames.len(), 2);
        assert_eq!(sets[1].missing, vec!["starboard".to_string()]);
        assert_eq!(sets[1].frames[0].source, "port-200");
        assert_eq!(sets[2].frames.len(), 2);
    }

    #[test]
    fn a_refused_frame_is_a_set_of_its_own() {
        let cams = vec!["port".to_string(), "starboard".to_string()];
        let refused = Frame::refused(
            "starboard",
            std::path::Path::new("z.jpg"),
            Refusal::NotRegular { kind: "directory" },
        );
        let sets = match_frame_sets(
            &cams,
            vec![
                vec![f("port", 0), f("port", 200)],
                vec![f("starboard", 10), refused.clone(), f("starboard", 210)],
            ],
            50.0,
        );
        // still matched by time: (0, 10), (z.jpg), (200, 210)
        assert_eq!(sets.len(), 3, "{sets:?}");
        assert_eq!(sets[0].frames.len(), 2);
        assert_eq!(sets[1].frames, vec![refused]);
        assert!(sets[1].missing.is_empty());
        assert_eq!(sets[2].frames.len(), 2);
        assert_eq!(sets[2].frames[1].source, "starboard-210");
    }
}
