//! Where frames come from, and how frames of several cameras become frame sets.
//!
//! Sources: a folder (sorted by EXIF time, then name), a list file, a watched folder (live
//! mode), and recorded ROS 2 bags in MCAP (`sensor_msgs/msg/CompressedImage` and
//! `sensor_msgs/msg/Image`, CDR-encoded). Frames of several cameras are matched by
//! timestamp within a tolerance; a camera without a frame in a set is reported as missing.

use crate::record::Gps;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Frame source errors.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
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
    /// An image file on disk (JPEG/PNG/TIFF).
    File(PathBuf),
    /// An encoded image in memory (`CompressedImage`): `format` is its ROS format string.
    Encoded {
        /// `jpeg`, `png`, ...
        format: String,
        /// The bytes.
        bytes: Vec<u8>,
    },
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
    pub gps: Option<Gps>,
    /// The pixels.
    pub payload: Payload,
}

const IMAGE_EXTENSIONS: [&str; 5] = ["jpg", "jpeg", "png", "tif", "tiff"];

fn is_image(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .map(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
        .unwrap_or(false)
}

/// Time and GPS from a file's EXIF, when it has them.
pub fn exif_info(path: &Path) -> (Option<i64>, Option<Gps>) {
    let Ok(file) = std::fs::File::open(path) else {
        return (None, None);
    };
    let mut r = std::io::BufReader::new(file);
    let Ok(ex) = exif::Reader::new().read_from_container(&mut r) else {
        return (None, None);
    };
    let time = [exif::Tag::DateTimeOriginal, exif::Tag::DateTime]
        .iter()
        .find_map(|t| ex.get_field(*t, exif::In::PRIMARY))
        .and_then(|f| match &f.value {
            exif::Value::Ascii(v) => v.first().and_then(|s| exif::DateTime::from_ascii(s).ok()),
            _ => None,
        })
        .map(|dt| {
            let days = days_from_civil(i64::from(dt.year), u32::from(dt.month), u32::from(dt.day));
            let secs = days * 86_400
                + i64::from(dt.hour) * 3600
                + i64::from(dt.minute) * 60
                + i64::from(dt.second);
            let sub_ms = ex
                .get_field(exif::Tag::SubSecTimeOriginal, exif::In::PRIMARY)
                .and_then(|f| match &f.value {
                    exif::Value::Ascii(v) => v.first().and_then(|s| {
                        let s = std::str::from_utf8(s).ok()?.trim();
                        let digits: String = s.chars().take(3).collect();
                        let n: i64 = digits.parse().ok()?;
                        Some(n * 10_i64.pow(3 - digits.len() as u32))
                    }),
                    _ => None,
                })
                .unwrap_or(0);
            secs * 1000 + sub_ms
        });
    let coord = |tag, reftag, neg: u8| -> Option<f64> {
        let f = ex.get_field(tag, exif::In::PRIMARY)?;
        let exif::Value::Rational(v) = &f.value else {
            return None;
        };
        if v.len() < 3 {
            return None;
        }
        let deg = v[0].to_f64() + v[1].to_f64() / 60.0 + v[2].to_f64() / 3600.0;
        let sign = match ex.get_field(reftag, exif::In::PRIMARY).map(|r| &r.value) {
            Some(exif::Value::Ascii(s)) if s.first().and_then(|x| x.first()) == Some(&neg) => -1.0,
            _ => 1.0,
        };
        Some(sign * deg)
    };
    let gps = match (
        coord(exif::Tag::GPSLatitude, exif::Tag::GPSLatitudeRef, b'S'),
        coord(exif::Tag::GPSLongitude, exif::Tag::GPSLongitudeRef, b'W'),
    ) {
        (Some(lat), Some(lon)) if lat.is_finite() && lon.is_finite() => Some(Gps { lat, lon }),
        _ => None,
    };
    (time, gps)
}

/// Days since 1970-01-01 of a civil date (proleptic Gregorian).
fn days_from_civil(y: i64, m: u32, d: u32) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let m = i64::from(m);
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + i64::from(d) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

fn file_frame(camera: &str, path: PathBuf) -> Frame {
    let (timestamp_ms, gps) = exif_info(&path);
    Frame {
        camera: camera.to_string(),
        source: path.display().to_string(),
        timestamp_ms,
        gps,
        payload: Payload::File(path),
    }
}

/// Sorts frames by EXIF time (frames without one last), then by name.
fn sort_frames(frames: &mut [Frame]) {
    frames.sort_by(|a, b| {
        (a.timestamp_ms.is_none(), a.timestamp_ms, &a.source).cmp(&(
            b.timestamp_ms.is_none(),
            b.timestamp_ms,
            &b.source,
        ))
    });
}

/// Every image in a folder (not recursive), sorted by EXIF time, then name.
pub fn folder(camera: &str, dir: &Path) -> Result<Vec<Frame>, FrameError> {
    let io = |source| FrameError::Io {
        path: dir.to_path_buf(),
        source,
    };
    let mut frames = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let p = entry.map_err(io)?.path();
        if p.is_file() && is_image(&p) {
            frames.push(file_frame(camera, p));
        }
    }
    sort_frames(&mut frames);
    Ok(frames)
}

/// The frames listed in a text file, one path per line (relative to the list's folder;
/// blank lines and `#` comments ignored), in the order listed.
pub fn list(camera: &str, file: &Path) -> Result<Vec<Frame>, FrameError> {
    let text = std::fs::read_to_string(file).map_err(|source| FrameError::Io {
        path: file.to_path_buf(),
        source,
    })?;
    let base = file.parent().unwrap_or(Path::new("."));
    Ok(text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| {
            let p = Path::new(l);
            file_frame(
                camera,
                if p.is_absolute() {
                    p.to_path_buf()
                } else {
                    base.join(p)
                },
            )
        })
        .collect())
}

/// A folder that a camera writes frames into while the run goes on.
///
/// A new file is taken once its size has stayed the same for one poll (the camera has
/// finished writing it). The watch ends when no new frame arrived for `idle`, or when a file
/// named `STOP` appears in the folder.
#[derive(Debug)]
pub struct Watch {
    camera: String,
    dir: PathBuf,
    idle: Duration,
    poll: Duration,
    seen: BTreeSet<PathBuf>,
    pending: Vec<(PathBuf, u64)>,
    last_new: Instant,
}

impl Watch {
    /// Watches `dir`; ends after `idle` without a new frame.
    pub fn new(camera: &str, dir: &Path, idle: Duration) -> Watch {
        Watch {
            camera: camera.to_string(),
            dir: dir.to_path_buf(),
            idle,
            poll: Duration::from_millis(100),
            seen: BTreeSet::new(),
            pending: Vec::new(),
            last_new: Instant::now(),
        }
    }

    /// The next complete frame, waiting for it; `None` when the watch has ended.
    pub fn next_frame(&mut self) -> Result<Option<Frame>, FrameError> {
        loop {
            if self.dir.join("STOP").exists() && self.pending.is_empty() {
                return Ok(None);
            }
            let mut sizes = Vec::new();
            let rd = std::fs::read_dir(&self.dir).map_err(|source| FrameError::Io {
                path: self.dir.clone(),
                source,
            })?;
            for e in rd.flatten() {
                let p = e.path();
                if is_image(&p) && !self.seen.contains(&p) {
                    let len = e.metadata().map(|m| m.len()).unwrap_or(0);
                    sizes.push((p, len));
                }
            }
            sizes.sort();
            // A file whose size did not change since the last poll is complete.
            let mut ready = None;
            for (p, len) in &sizes {
                if *len > 0 && self.pending.iter().any(|(q, l)| q == p && l == len) {
                    ready = Some(p.clone());
                    break;
                }
            }
            self.pending = sizes;
            if let Some(p) = ready {
                self.seen.insert(p.clone());
                self.pending.retain(|(q, _)| q != &p);
                self.last_new = Instant::now();
                return Ok(Some(file_frame(&self.camera, p)));
            }
            if self.last_new.elapsed() >= self.idle {
                return Ok(None);
            }
            std::thread::sleep(self.poll);
        }
    }
}

/// The image messages of one topic in a ROS 2 bag (MCAP, CDR), in log-time order.
pub fn mcap(camera: &str, path: &Path, topic: &str) -> Result<Vec<Frame>, FrameError> {
    let bytes = std::fs::read(path).map_err(|source| FrameError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |e: mcap::McapError| FrameError::Mcap {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let mut topics = BTreeSet::new();
    let mut frames = Vec::new();
    for msg in mcap::MessageStream::new(&bytes).map_err(bad)? {
        let msg = msg.map_err(bad)?;
        topics.insert(msg.channel.topic.clone());
        if msg.channel.topic != topic {
            continue;
        }
        let index = frames.len();
        let schema = msg
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default();
        let err = |message: String| FrameError::Message {
            path: path.to_path_buf(),
            topic: topic.to_string(),
            index,
            message,
        };
        if msg.channel.message_encoding != "cdr" {
            return Err(err(format!(
                "message encoding `{}`; only ROS 2 `cdr` is read",
                msg.channel.message_encoding
            )));
        }
        let (stamp_ms, payload) = match schema.as_str() {
            "sensor_msgs/msg/CompressedImage" => decode_compressed(&msg.data).map_err(err)?,
            "sensor_msgs/msg/Image" => decode_raw(&msg.data).map_err(err)?,
            other => {
                return Err(err(format!(
                    "schema `{other}`; expected sensor_msgs/msg/CompressedImage or sensor_msgs/msg/Image"
                )));
            }
        };
        let timestamp_ms = if stamp_ms > 0 {
            Some(stamp_ms)
        } else {
            Some((msg.log_time / 1_000_000) as i64)
        };
        frames.push(Frame {
            camera: camera.to_string(),
            source: format!("{}#{topic}@{index}", path.display()),
            timestamp_ms,
            gps: None,
            payload,
        });
    }
    if frames.is_empty() && !topics.contains(topic) {
        return Err(FrameError::NoTopic {
            path: path.to_path_buf(),
            topic: topic.to_string(),
            available: topics.into_iter().collect::<Vec<_>>().join(", "),
        });
    }
    Ok(frames)
}

/// A little-endian or big-endian CDR reader (alignment relative to the payload start).
struct Cdr<'a> {
    buf: &'a [u8],
    pos: usize,
    le: bool,
}

impl<'a> Cdr<'a> {
    fn new(data: &'a [u8]) -> Result<Cdr<'a>, String> {
        if data.len() < 4 {
            return Err("message shorter than its CDR header".into());
        }
        let le = match data[1] {
            0x01 | 0x03 => true,
            0x00 | 0x02 => false,
            k => return Err(format!("unknown CDR encapsulation kind {k}")),
        };
        Ok(Cdr {
            buf: &data[4..],
            pos: 0,
            le,
        })
    }
    fn align(&mut self, n: usize) {
        self.pos = self.pos.div_ceil(n) * n;
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self.pos.checked_add(n).filter(|e| *e <= self.buf.len());
        match end {
            Some(e) => {
                let s = &self.buf[self.pos..e];
                self.pos = e;
                Ok(s)
            }
            None => Err(format!("message truncated at byte {}", self.pos + 4)),
        }
    }
    fn u32(&mut self) -> Result<u32, String> {
        self.align(4);
        let b: [u8; 4] = self
            .take(4)?
            .try_into()
            .map_err(|_| "short read".to_string())?;
        Ok(if self.le {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }
    fn i32(&mut self) -> Result<i32, String> {
        Ok(self.u32()? as i32)
    }
    fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }
    fn string(&mut self) -> Result<String, String> {
        let n = self.u32()? as usize;
        let b = self.take(n)?;
        let b = b.strip_suffix(&[0]).unwrap_or(b);
        String::from_utf8(b.to_vec()).map_err(|_| "string is not UTF-8".to_string())
    }
    fn bytes(&mut self) -> Result<Vec<u8>, String> {
        let n = self.u32()? as usize;
        Ok(self.take(n)?.to_vec())
    }
    fn header_ms(&mut self) -> Result<i64, String> {
        let sec = self.i32()?;
        let nsec = self.u32()?;
        let _frame_id = self.string()?;
        Ok(i64::from(sec) * 1000 + i64::from(nsec / 1_000_000))
    }
}

fn decode_compressed(data: &[u8]) -> Result<(i64, Payload), String> {
    let mut c = Cdr::new(data)?;
    let t = c.header_ms()?;
    let format = c.string()?;
    let bytes = c.bytes()?;
    Ok((t, Payload::Encoded { format, bytes }))
}

fn decode_raw(data: &[u8]) -> Result<(i64, Payload), String> {
    let mut c = Cdr::new(data)?;
    let t = c.header_ms()?;
    let height = c.u32()?;
    let width = c.u32()?;
    let encoding = c.string()?;
    let _big_endian = c.u8()?;
    let step = c.u32()?;
    let data = c.bytes()?;
    if u64::from(step) * u64::from(height) > data.len() as u64 {
        return Err(format!(
            "{width}x{height} image with step {step} needs {} bytes, has {}",
            u64::from(step) * u64::from(height),
            data.len()
        ));
    }
    Ok((
        t,
        Payload::Raw {
            width,
            height,
            encoding,
            step,
            data,
        },
    ))
}

/// Encodes a ROS 2 message header + CompressedImage in little-endian CDR (for tools and
/// tests that write bags).
pub fn encode_compressed_image(
    stamp_ms: i64,
    frame_id: &str,
    format: &str,
    bytes: &[u8],
) -> Vec<u8> {
    let mut w = CdrWriter::default();
    w.header(stamp_ms, frame_id);
    w.string(format);
    w.bytes(bytes);
    w.finish()
}

/// Encodes a ROS 2 `sensor_msgs/msg/Image` in little-endian CDR.
pub fn encode_image(
    stamp_ms: i64,
    frame_id: &str,
    width: u32,
    height: u32,
    encoding: &str,
    data: &[u8],
) -> Vec<u8> {
    let mut w = CdrWriter::default();
    w.header(stamp_ms, frame_id);
    w.u32(height);
    w.u32(width);
    w.string(encoding);
    w.buf.push(0);
    let channels = if encoding.starts_with("mono") { 1 } else { 3 };
    w.u32(width * channels);
    w.bytes(data);
    w.finish()
}

#[derive(Default)]
struct CdrWriter {
    buf: Vec<u8>,
}

impl CdrWriter {
    fn align(&mut self, n: usize) {
        while !self.buf.len().is_multiple_of(n) {
            self.buf.push(0);
        }
    }
    fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    fn bytes(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.buf.extend_from_slice(b);
    }
    fn header(&mut self, stamp_ms: i64, frame_id: &str) {
        self.u32((stamp_ms.div_euclid(1000)) as u32);
        self.u32((stamp_ms.rem_euclid(1000) * 1_000_000) as u32);
        self.string(frame_id);
    }
    fn finish(self) -> Vec<u8> {
        let mut out = vec![0x00, 0x01, 0x00, 0x00];
        out.extend(self.buf);
        out
    }
}

/// Frames of several cameras that belong together.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameSet {
    /// The frames, in camera order, one per camera that had one.
    pub frames: Vec<Frame>,
    /// Cameras without a frame in this set.
    pub missing: Vec<String>,
}

impl FrameSet {
    /// The set's time: the earliest frame time.
    pub fn timestamp_ms(&self) -> Option<i64> {
        self.frames.iter().filter_map(|f| f.timestamp_ms).min()
    }
    /// The first GPS fix among the frames.
    pub fn gps(&self) -> Option<Gps> {
        self.frames.iter().find_map(|f| f.gps)
    }
}

/// Matches the frames of several cameras into frame sets: the earliest pending frame opens
/// a set and each other camera contributes its next frame when it is within `tolerance_ms`,
/// else it is missing from that set. Frames without timestamps are matched by position.
pub fn match_frame_sets(
    cameras: &[String],
    per_camera: Vec<Vec<Frame>>,
    tolerance_ms: f64,
) -> Vec<FrameSet> {
    let timed = per_camera
        .iter()
        .all(|fs| fs.iter().all(|f| f.timestamp_ms.is_some()));
    let mut queues: Vec<std::collections::VecDeque<Frame>> =
        per_camera.into_iter().map(Into::into).collect();
    let mut sets = Vec::new();
    loop {
        let heads: Vec<Option<i64>> = queues
            .iter()
            .map(|q| q.front().map(|f| f.timestamp_ms.unwrap_or(0)))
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
    fn cdr_round_trip() {
        let msg = encode_compressed_image(1_700_000_000_123, "cam", "jpeg", &[1, 2, 3]);
        let (t, p) = decode_compressed(&msg).expect("decodes");
        assert_eq!(t, 1_700_000_000_123);
        assert_eq!(
            p,
            Payload::Encoded {
                format: "jpeg".into(),
                bytes: vec![1, 2, 3]
            }
        );
        let raw = encode_image(5, "c", 2, 1, "rgb8", &[1, 2, 3, 4, 5, 6]);
        let (_, p) = decode_raw(&raw).expect("decodes");
        assert!(matches!(
            p,
            Payload::Raw {
                width: 2,
                height: 1,
                step: 6,
                ..
            }
        ));
        assert!(decode_raw(&raw[..raw.len() - 2]).is_err());
    }

    #[test]
    fn civil_days() {
        assert_eq!(days_from_civil(1970, 1, 1), 0);
        assert_eq!(days_from_civil(2008, 3, 1), 13939);
    }
}
