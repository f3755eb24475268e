//! Recorded ROS 2 bags in MCAP: `sensor_msgs/msg/CompressedImage` and `sensor_msgs/msg/Image`
//! messages, CDR-encoded, as frames; and the encoders tools and tests use to write them.
//!
//! A bag is read message by message, never whole: where its summary indexes its chunks, only
//! the chunks that hold the topic's messages are read (one at a time, in log-time order, by
//! mcap's indexed reader); a bag without a usable index (no summary, unchunked messages, or
//! statistics that the index does not account for) is streamed through once, from start to
//! end. Either way only the chosen topic's messages become frames; the others are skipped
//! where they lie. The CDR is decoded by `cdr-encoding` (the CDR of RustDDS and ros2-client).

use super::{Frame, FrameError, Payload};
use mcap::records::Record;
use mcap::sans_io::indexed_reader::ReadOrder;
use mcap::sans_io::{
    IndexedReadEvent, IndexedReader, IndexedReaderOptions, LinearReadEvent, LinearReader,
    LinearReaderOptions, SummaryReadEvent, SummaryReader, SummaryReaderOptions,
};
use std::collections::{BTreeSet, HashMap};
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// The largest record or chunk (compressed or not) read from a bag: a corrupt length is an
/// error, not an allocation of that size.
const RECORD_LIMIT: usize = 1 << 30;

/// The image messages of one topic in a ROS 2 bag (MCAP, CDR), in log-time order (messages
/// with the same log time in file order); `bag.mcap#topic@index` counts in that order.
pub fn mcap(camera: &str, path: &Path, topic: &str) -> Result<Vec<Frame>, FrameError> {
    let io = |source| FrameError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    let mut file = std::io::BufReader::with_capacity(1 << 16, file);
    read_bag(camera, path, topic, &mut file, len)
}

/// What a channel says about its messages.
struct ChannelInfo {
    topic: String,
    encoding: String,
    schema: String,
}

/// One message of the topic, decoded (or why not).
struct Decoded {
    log_time: u64,
    result: Result<(i64, Payload), String>,
}

/// The bag at `path`, read from `file` (of `len` bytes).
fn read_bag<R: Read + Seek>(
    camera: &str,
    path: &Path,
    topic: &str,
    file: &mut R,
    len: u64,
) -> Result<Vec<Frame>, FrameError> {
    let bag = Bag { path, topic };
    // A bag whose summary cannot be read is streamed through, which reports what is wrong
    // with it (or reads it, when only its summary is damaged).
    let summary = read_summary(file, len).ok().flatten();
    let (topics, decoded) = match summary.as_ref().and_then(|s| bag.indexed(s, file, len)) {
        Some(read) => read?,
        None => bag.linear(file)?,
    };
    bag.frames(camera, topics, decoded)
}

/// The bag's summary section, when it has one.
fn read_summary<R: Read + Seek>(file: &mut R, len: u64) -> Result<Option<mcap::Summary>, String> {
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default()
            .with_file_size(len)
            .with_record_length_limit(RECORD_LIMIT),
    );
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| e.to_string())? {
            SummaryReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need)).map_err(|e| e.to_string())?;
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let at = file.seek(to).map_err(|e| e.to_string())?;
                reader.notify_seeked(at);
            }
        }
    }
    Ok(reader.finish())
}

struct Bag<'a> {
    path: &'a Path,
    topic: &'a str,
}

impl Bag<'_> {
    fn bad(&self, e: impl std::fmt::Display) -> FrameError {
        FrameError::Mcap {
            path: self.path.to_path_buf(),
            message: e.to_string(),
        }
    }

    fn io(&self, source: std::io::Error) -> FrameError {
        FrameError::Io {
            path: self.path.to_path_buf(),
            source,
        }
    }

    /// The topic's messages through the summary's chunk index, in log-time order: `None`
    /// when the index cannot be trusted to hold every message of the topic (no statistics,
    /// no chunks, messages outside chunks, channels the summary does not name).
    #[allow(clippy::type_complexity)]
    fn indexed<R: Read + Seek>(
        &self,
        summary: &mcap::Summary,
        file: &mut R,
        len: u64,
    ) -> Option<Result<(BTreeSet<String>, Vec<Decoded>), FrameError>> {
        let stats = summary.stats.as_ref()?;
        if summary.chunk_indexes.is_empty() {
            return None;
        }
        let count = |id: &u16| stats.channel_message_counts.get(id).copied().unwrap_or(0);
        // Every channel with messages must be named, and every message counted per channel.
        let counted: u64 = stats.channel_message_counts.values().sum();
        if counted != stats.message_count
            || stats
                .channel_message_counts
                .iter()
                .any(|(id, n)| *n > 0 && !summary.channels.contains_key(id))
        {
            return None;
        }
        let topics: BTreeSet<String> = summary
            .channels
            .iter()
            .filter(|(id, _)| count(id) > 0)
            .map(|(_, c)| c.topic.clone())
            .collect();
        let ours: Vec<u16> = summary
            .channels
            .iter()
            .filter(|(_, c)| c.topic == self.topic)
            .map(|(id, _)| *id)
            .collect();
        let expected: u64 = ours.iter().map(count).sum();
        if expected == 0 {
            return Some(Ok((topics, Vec::new())));
        }
        let info: HashMap<u16, ChannelInfo> = ours
            .iter()
            .filter_map(|id| summary.channels.get(id).map(|c| (*id, channel_info(c))))
            .collect();
        let options = IndexedReaderOptions::new()
            .with_order(ReadOrder::LogTime)
            .include_topics([self.topic])
            .with_record_length_limit(RECORD_LIMIT);
        let mut reader = match IndexedReader::new_with_options(summary, options) {
            Ok(r) => r,
            Err(_) => return None,
        };
        let mut decoded = Vec::new();
        let mut chunk = Vec::new();
        while let Some(event) = reader.next_event() {
            match event {
                Err(e) => return Some(Err(self.bad(e))),
                Ok(IndexedReadEvent::ReadChunkRequest { offset, length }) => {
                    if offset
                        .checked_add(length as u64)
                        .is_none_or(|end| end > len)
                    {
                        return Some(Err(self.bad(format!(
                            "a chunk of {length} bytes at byte {offset} runs past the end of the file ({len} bytes)"
                        ))));
                    }
                    chunk.clear();
                    chunk.resize(length, 0);
                    if let Err(e) = file
                        .seek(SeekFrom::Start(offset))
                        .and_then(|_| file.read_exact(&mut chunk))
                    {
                        return Some(Err(self.io(e)));
                    }
                    if let Err(e) = reader.insert_chunk_record_data(offset, &chunk) {
                        return Some(Err(self.bad(e)));
                    }
                }
                Ok(IndexedReadEvent::Message { header, data }) => {
                    let Some(channel) = info.get(&header.channel_id) else {
                        continue;
                    };
                    let result = decode(channel, data);
                    // In log-time order already: the first message that does not decode is
                    // the one to report.
                    let failed = result.is_err();
                    decoded.push(Decoded {
                        log_time: header.log_time,
                        result,
                    });
                    if failed {
                        return Some(Ok((topics, decoded)));
                    }
                }
            }
        }
        if decoded.len() as u64 != expected {
            // Some of the topic's messages are not in the indexed chunks.
            return None;
        }
        Some(Ok((topics, decoded)))
    }

    /// The topic's messages, streaming the bag from start to end (one record, or one
    /// decompressed chunk, in memory at a time), then put in log-time order.
    fn linear<R: Read + Seek>(
        &self,
        file: &mut R,
    ) -> Result<(BTreeSet<String>, Vec<Decoded>), FrameError> {
        file.seek(SeekFrom::Start(0)).map_err(|e| self.io(e))?;
        let mut reader = LinearReader::new_with_options(
            LinearReaderOptions::default().with_record_length_limit(RECORD_LIMIT),
        );
        let mut schemas: HashMap<u16, String> = HashMap::new();
        let mut channels: HashMap<u16, ChannelInfo> = HashMap::new();
        let mut topics = BTreeSet::new();
        let mut decoded = Vec::new();
        let mut data_end = false;
        while let Some(event) = reader.next_event() {
            match event.map_err(|e| self.bad(e))? {
                LinearReadEvent::ReadRequest(need) => {
                    let n = file.read(reader.insert(need)).map_err(|e| self.io(e))?;
                    reader.notify_read(n);
                }
                // The summary repeats schemas and channels: nothing after the data end counts.
                LinearReadEvent::Record { .. } if data_end => {}
                LinearReadEvent::Record { opcode, data } => {
                    match mcap::parse_record(opcode, data).map_err(|e| self.bad(e))? {
                        Record::DataEnd(_) => data_end = true,
                        Record::Schema { header, .. } => {
                            schemas.insert(header.id, header.name);
                        }
                        Record::Channel(c) => {
                            let schema = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                            channels.insert(
                                c.id,
                                ChannelInfo {
                                    topic: c.topic,
                                    encoding: c.message_encoding,
                                    schema,
                                },
                            );
                        }
                        Record::Message { header, data } => {
                            let Some(channel) = channels.get(&header.channel_id) else {
                                return Err(self.bad(mcap::McapError::UnknownChannel(
                                    header.sequence,
                                    header.channel_id,
                                )));
                            };
                            if !topics.contains(&channel.topic) {
                                topics.insert(channel.topic.clone());
                            }
                            if channel.topic == self.topic {
                                decoded.push(Decoded {
                                    log_time: header.log_time,
                                    result: decode(channel, &data),
                                });
                            }
                        }
                        _ => {}
                    }
                }
            }
        }
        // Stable: messages with the same log time stay in file order.
        decoded.sort_by_key(|d| d.log_time);
        Ok((topics, decoded))
    }

    /// The frames of the decoded messages, in their order; the first that did not decode is
    /// the error.
    fn frames(
        &self,
        camera: &str,
        topics: BTreeSet<String>,
        decoded: Vec<Decoded>,
    ) -> Result<Vec<Frame>, FrameError> {
        if decoded.is_empty() {
            return Err(FrameError::NoTopic {
                path: self.path.to_path_buf(),
                topic: self.topic.to_string(),
                available: topics.into_iter().collect::<Vec<_>>().join(", "),
            });
        }
        let mut frames = Vec::with_capacity(decoded.len());
        for (index, d) in decoded.into_iter().enumerate() {
            let (stamp_ms, payload) = d.result.map_err(|message| FrameError::Message {
                path: self.path.to_path_buf(),
                topic: self.topic.to_string(),
                index,
                message,
            })?;
            let timestamp_ms = if stamp_ms > 0 {
                Some(stamp_ms)
            } else {
                Some((d.log_time / 1_000_000) as i64)
            };
            frames.push(Frame {
                camera: camera.to_string(),
                source: format!("{}#{}@{index}", self.path.display(), self.topic),
                timestamp_ms,
                gps: None,
                payload,
            });
        }
        Ok(frames)
    }
}

fn channel_info(c: &mcap::Channel<'_>) -> ChannelInfo {
    ChannelInfo {
        topic: c.topic.clone(),
        encoding: c.message_encoding.clone(),
        schema: c
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default(),
    }
}

/// A message of `channel`: its header stamp (ms) and payload.
fn decode(channel: &ChannelInfo, data: &[u8]) -> Result<(i64, Payload), String> {
    if channel.encoding != "cdr" {
        return Err(format!(
            "message encoding `{}`; only ROS 2 `cdr` is read",
            channel.encoding
        ));
    }
    match channel.schema.as_str() {
        "sensor_msgs/msg/CompressedImage" => decode_compressed(data),
        "sensor_msgs/msg/Image" => decode_raw(data),
        other => Err(format!(
            "schema `{other}`; expected sensor_msgs/msg/CompressedImage or sensor_msgs/msg/Image"
        )),
    }
}

/// ROS 2 `builtin_interfaces/msg/Time`.
#[derive(serde::Deserialize)]
struct Time {
    sec: i32,
    nanosec: u32,
}

/// ROS 2 `std_msgs/msg/Header`.
#[derive(serde::Deserialize)]
struct Header {
    stamp: Time,
    _frame_id: String,
}

impl Header {
    fn ms(&self) -> i64 {
        i64::from(self.stamp.sec) * 1000 + i64::from(self.stamp.nanosec / 1_000_000)
    }
}

/// A CDR `sequence<uint8>`, read in one piece.
struct Bytes(Vec<u8>);

impl<'de> serde::Deserialize<'de> for Bytes {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Bytes, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = Bytes;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a byte sequence")
            }
            fn visit_bytes<E: serde::de::Error>(self, v: &[u8]) -> Result<Bytes, E> {
                Ok(Bytes(v.to_vec()))
            }
            fn visit_byte_buf<E: serde::de::Error>(self, v: Vec<u8>) -> Result<Bytes, E> {
                Ok(Bytes(v))
            }
        }
        d.deserialize_byte_buf(V)
    }
}

/// `sensor_msgs/msg/CompressedImage`.
#[derive(serde::Deserialize)]
struct CompressedImage {
    header: Header,
    format: String,
    data: Bytes,
}

/// `sensor_msgs/msg/Image`.
#[derive(serde::Deserialize)]
struct Image {
    header: Header,
    height: u32,
    width: u32,
    encoding: String,
    _is_bigendian: u8,
    step: u32,
    data: Bytes,
}

/// A ROS 2 CDR message: the 4-byte encapsulation header (CDR or PL_CDR, either byte order),
/// then the message, aligned from the end of that header.
fn from_cdr<T: serde::de::DeserializeOwned>(data: &[u8]) -> Result<T, String> {
    if data.len() < 4 {
        return Err("message shorter than its CDR header".into());
    }
    let body = &data[4..];
    let read = match data[1] {
        0x01 | 0x03 => cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body),
        0x00 | 0x02 => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body),
        k => return Err(format!("unknown CDR encapsulation kind {k}")),
    };
    read.map(|(msg, _)| msg)
        .map_err(|e| format!("malformed CDR: {e}"))
}

fn decode_compressed(data: &[u8]) -> Result<(i64, Payload), String> {
    let m: CompressedImage = from_cdr(data)?;
    Ok((
        m.header.ms(),
        Payload::Encoded {
            format: m.format,
            bytes: m.data.0,
        },
    ))
}

fn decode_raw(data: &[u8]) -> Result<(i64, Payload), String> {
    let m: Image = from_cdr(data)?;
    let (width, height, step) = (m.width, m.height, m.step);
    if u64::from(step) * u64::from(height) > m.data.0.len() as u64 {
        return Err(format!(
            "{width}x{height} image with step {step} needs {} bytes, has {}",
            u64::from(step) * u64::from(height),
            m.data.0.len()
        ));
    }
    Ok((
        m.header.ms(),
        Payload::Raw {
            width,
            height,
            encoding: m.encoding,
            step,
            data: m.data.0,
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A reader that counts the bytes read through it.
    struct Counting<R> {
        inner: R,
        read: u64,
    }

    impl<R: Read> Read for Counting<R> {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            let n = self.inner.read(buf)?;
            self.read += n as u64;
            Ok(n)
        }
    }

    impl<R: Seek> Seek for Counting<R> {
        fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
            self.inner.seek(to)
        }
    }

    /// A bag of `/lidar` chunks (`big` messages of 1 MiB each, between flushes) with the
    /// camera's three messages in chunks of their own between them.
    fn mixed_bag(big: usize, opts: mcap::WriteOptions) -> Vec<u8> {
        let mut w =
            mcap::Writer::with_options(std::io::Cursor::new(Vec::new()), opts).expect("writer");
        let img = w
            .add_schema("sensor_msgs/msg/CompressedImage", "ros2msg", b"")
            .expect("schema");
        let cloud = w
            .add_schema("sensor_msgs/msg/PointCloud2", "ros2msg", b"")
            .expect("schema");
        let cam = w
            .add_channel(img, "/cam", "cdr", &Default::default())
            .expect("channel");
        let lidar = w
            .add_channel(cloud, "/lidar", "cdr", &Default::default())
            .expect("channel");
        let mut seq = 0;
        let mut put = |w: &mut mcap::Writer<_>, channel_id, t: u64, data: &[u8]| {
            seq += 1;
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id,
                    sequence: seq,
                    log_time: t * 1_000_000,
                    publish_time: t * 1_000_000,
                },
                data,
            )
            .expect("write");
        };
        let noise: Vec<u8> = (0..1u32 << 20)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect();
        for i in 0..3u64 {
            for j in 0..big as u64 {
                put(&mut w, lidar, 1000 * i + j, &noise);
            }
            w.flush().expect("flush");
            let t = 1000 * i + 500;
            let msg = encode_compressed_image(t as i64, "cam", "jpeg", &[0xff, 0xd8, i as u8]);
            put(&mut w, cam, t, &msg);
            w.flush().expect("flush");
        }
        w.finish().expect("finish");
        w.into_inner().into_inner()
    }

    #[test]
    fn only_the_chunks_of_the_topic_are_read() {
        let opts = mcap::WriteOptions::new().compression(None).chunk_size(None);
        let bag = mixed_bag(4, opts);
        assert!(bag.len() > 12 << 20, "{}", bag.len());
        let len = bag.len() as u64;
        let mut file = Counting {
            inner: std::io::Cursor::new(bag),
            read: 0,
        };
        let frames = read_bag("cam", Path::new("b.mcap"), "/cam", &mut file, len).expect("frames");
        assert_eq!(frames.len(), 3);
        assert_eq!(frames[2].timestamp_ms, Some(2500));
        assert!(
            file.read < 1 << 20,
            "read {} bytes of a {len}-byte bag for three small messages",
            file.read
        );

        // Without a summary the bag is streamed through, and gives the same frames.
        let opts = mcap::WriteOptions::new()
            .compression(None)
            .chunk_size(None)
            .emit_summary_records(false)
            .emit_statistics(false)
            .emit_chunk_indexes(false)
            .emit_message_indexes(false)
            .emit_summary_offsets(false);
        let bag = mixed_bag(1, opts);
        let len = bag.len() as u64;
        let mut file = std::io::Cursor::new(bag);
        let streamed =
            read_bag("cam", Path::new("b.mcap"), "/cam", &mut file, len).expect("frames");
        assert_eq!(
            streamed.iter().map(|f| &f.payload).collect::<Vec<_>>(),
            frames.iter().map(|f| &f.payload).collect::<Vec<_>>()
        );
    }

    /// Valid messages, then every prefix of them, then random mutations and random bytes:
    /// the decoders never panic, and a truncated message is always an error.
    #[test]
    fn cdr_decoders_never_panic_and_refuse_truncation() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(14);
        let mut valid = Vec::new();
        for i in 0..40usize {
            let n = rng.random_range(0..64usize);
            let bytes: Vec<u8> = (0..n).map(|_| rng.random()).collect();
            let id = "c".repeat(i % 7);
            valid.push((
                true,
                encode_compressed_image(i as i64 * 37, &id, "jpeg", &bytes),
            ));
            let (w, h) = (rng.random_range(1..5u32), rng.random_range(1..5u32));
            let px = vec![7u8; (w * h * 3) as usize];
            valid.push((false, encode_image(i as i64, &id, w, h, "rgb8", &px)));
        }
        let decode = |compressed: bool, m: &[u8]| {
            if compressed {
                decode_compressed(m).map(|_| ())
            } else {
                decode_raw(m).map(|_| ())
            }
        };
        for (compressed, m) in &valid {
            decode(*compressed, m).expect("a valid message decodes");
            for cut in 0..m.len() {
                assert!(
                    decode(*compressed, &m[..cut]).is_err(),
                    "a message cut at {cut} of {} bytes decoded",
                    m.len()
                );
            }
        }
        for round in 0..20_000 {
            let (compressed, m) = &valid[round % valid.len()];
            let mut m = m.clone();
            match rng.random_range(0..4u8) {
                0 => {
                    for _ in 0..rng.random_range(1..4) {
                        let at = rng.random_range(0..m.len());
                        m[at] = rng.random();
                    }
                }
                1 => {
                    // a length field (or any aligned word) set to something large
                    let at = rng.random_range(0..m.len() / 4) * 4;
                    let v: u32 = if rng.random_bool(0.5) {
                        u32::MAX - rng.random_range(0..8)
                    } else {
                        rng.random_range(0..256)
                    };
                    m[at..at + 4].copy_from_slice(&v.to_le_bytes());
                }
                2 => m.truncate(rng.random_range(0..m.len())),
                _ => {
                    let n = rng.random_range(0..96);
                    m = (0..n).map(|_| rng.random()).collect();
                }
            }
            let _ = decode(*compressed, &m);
        }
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
}
