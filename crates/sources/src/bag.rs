//! Recorded ROS 2 bags in MCAP: `sensor_msgs/msg/CompressedImage` and `sensor_msgs/msg/Image`
//! messages, CDR-encoded ([`crate::cdr`]), as frames.
//!
//! A bag is *listed* once, record by record, and its messages are *read* one at a time when
//! their frame is analysed ([`BagMessage::read_message`], through [`rgs_frames::Deferred`]): a frame of a bag holds where its message
//! lies, never its bytes, so a run holds a few messages in memory whatever the bag's size.
//!
//! Listing trusts no length: every record's claimed length is checked against the file's
//! size (and a message's against the profile's frame limits) before anything is read or
//! allocated for it. Only the topic's messages are read (each checked in place: its CDR, its
//! header stamp, its image size); the other topics' messages are skipped where they lie, and
//! where the bag's summary indexes its chunks, the chunks without the topic are not read at
//! all. A damaged message, a damaged chunk or a bag cut short becomes an *error frame*
//! ([`Payload::Refused`], its reason naming the byte, the topic and the log time): the run
//! records it as a fail-safe decision and decides every intact message around it. After a
//! record whose length is impossible, listing goes on at the next chunk the summary names.
//!
//! Frames come in log-time order (messages with the same log time in file order);
//! `bag.mcap#topic@index` counts the topic's messages, damaged ones included, in that order.

use crate::cdr::{self, FrameLimits, Kind};
use mcap::records::{MessageHeader, Record, op};
use mcap::sans_io::{
    LinearReadEvent, LinearReader, LinearReaderOptions, SummaryReadEvent, SummaryReader,
    SummaryReaderOptions,
};
use rgs_frames::{Deferred, Frame, Payload, ReadError, SourceError};
use std::collections::{BTreeSet, HashMap, HashSet};
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// Bytes of a record's opcode and length.
const RECORD_HEAD: u64 = 9;
/// Bytes of a message record's header (channel, sequence, log and publish time).
const MESSAGE_HEAD: u64 = 2 + 4 + 8 + 8;
/// The most bytes of a schema or channel record (a schema's text is small).
const META_LIMIT: u64 = 16 << 20;
/// The most bytes of the summary section's records.
const SUMMARY_LIMIT: u64 = 256 << 20;

/// Why a part of a bag could not be read.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// Reading the file failed.
    #[error("{0}")]
    Io(std::io::Error),
    /// Reading the file at a byte failed.
    #[error("byte {offset}: {error}")]
    IoAt {
        /// Where.
        offset: u64,
        /// Why.
        error: std::io::Error,
    },
    /// The MCAP reader refused a record.
    #[error("{0}")]
    Mcap(mcap::McapError),
    /// The message is not an image the runtime reads.
    #[error(transparent)]
    Cdr(#[from] cdr::CdrError),
    /// A message longer than the frame limits allow.
    #[error("a message of {0} bytes is over the limit")]
    OverLimit(u64),
    /// The file is shorter now than when it was listed.
    #[error("the bag is {size} bytes now, too short for this message (byte {offset}, {len} bytes)")]
    Truncated {
        /// The file's size now.
        size: u64,
        /// The message's first byte.
        offset: u64,
        /// The message's length.
        len: u64,
    },
    /// A compressed chunk could not be read.
    #[error("the chunk at byte {chunk}: {why}")]
    Chunk {
        /// The chunk's first byte.
        chunk: u64,
        /// Why.
        why: Box<BagError>,
    },
    /// A message of a compressed chunk that listing did not read.
    #[error("not read")]
    NotRead,
    /// The chunk no longer holds the listed message.
    #[error("the chunk at byte {chunk} no longer holds this message (record {record})")]
    Moved {
        /// The chunk's first byte.
        chunk: u64,
        /// The message's record in it.
        record: u64,
    },
}

/// Where a listed message lies in its bag, to be read when its frame is analysed.
#[derive(Debug, Clone, PartialEq)]
pub struct BagMessage {
    path: PathBuf,
    at: At,
    len: u64,
    kind: Kind,
    limits: FrameLimits,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum At {
    /// The message's CDR bytes start at this byte of the file (a message outside chunks or
    /// in an uncompressed chunk).
    File(u64),
    /// Record `record` (counting from 0) of the compressed chunk whose record starts at
    /// byte `chunk` and has `len` bytes.
    Chunk { chunk: u64, len: u64, record: u64 },
}

impl Deferred for BagMessage {
    fn read(&self) -> Result<Payload, ReadError> {
        self.read_message().map_err(|e| ReadError(e.to_string()))
    }
    fn len(&self) -> u64 {
        self.len
    }
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}

impl BagMessage {
    /// The message's CDR bytes.
    pub fn len(&self) -> u64 {
        self.len
    }

    /// Whether the message has no bytes (never, for a listed message).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Reads and decodes the message (its size checked again against the file and the
    /// limits before it is read): [`Payload::Encoded`] or [`Payload::Raw`].
    pub fn read_message(&self) -> Result<Payload, BagError> {
        let file = open(&self.path).map_err(BagError::Io)?;
        let size = file.metadata().map_err(BagError::Io)?.len();
        let data = self.bytes(&file, size)?;
        Ok(cdr::into_payload(self.kind, data, &self.limits)?)
    }

    fn bytes(&self, file: &impl ReadAt, size: u64) -> Result<Vec<u8>, BagError> {
        if self.len > self.limits.message_bytes() {
            return Err(BagError::OverLimit(self.len));
        }
        match self.at {
            At::File(offset) => {
                if offset.checked_add(self.len).is_none_or(|end| end > size) {
                    return Err(BagError::Truncated {
                        size,
                        offset,
                        len: self.len,
                    });
                }
                let mut data = vec![0; self.len as usize];
                file.read_exact_at(&mut data, offset)
                    .map_err(BagError::Io)?;
                Ok(data)
            }
            At::Chunk { chunk, len, record } => {
                let end = chunk.saturating_add(len).min(size);
                let mut found = None;
                compressed_records(file, chunk, end, &self.limits, |k, opcode, data| {
                    if k == record {
                        found = Some((opcode, data.to_vec()));
                        return false;
                    }
                    true
                })
                .map_err(|e| BagError::Chunk {
                    chunk,
                    why: Box::new(e),
                })?;
                match found {
                    Some((op::MESSAGE, data)) if data.len() as u64 >= MESSAGE_HEAD => {
                        let mut data = data;
                        data.drain(..MESSAGE_HEAD as usize);
                        Ok(data)
                    }
                    _ => Err(BagError::Moved { chunk, record }),
                }
            }
        }
    }
}

/// Opens a bag without blocking on a FIFO or device put in its place (reads are `pread`s).
fn open(path: &Path) -> std::io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)?;
    if !file.metadata()?.is_file() {
        return Err(std::io::Error::other("not a regular file"));
    }
    Ok(file)
}

/// Positional reads (`pread`): listing and reading never share a file position.
trait ReadAt {
    fn read_exact_at(&self, buf: &mut [u8], offset: u64) -> std::io::Result<()>;
}

impl ReadAt for std::fs::File {
    fn read_exact_at(&self, buf: &mut [u8], offset: u64) -> std::io::Result<()> {
        std::os::unix::fs::FileExt::read_exact_at(self, buf, offset)
    }
}

/// A [`ReadAt`] as `Read + Seek`, for mcap's summary reader.
struct Cursor<'a, R: ReadAt> {
    inner: &'a R,
    pos: u64,
    len: u64,
}

impl<R: ReadAt> Read for Cursor<'_, R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = (buf.len() as u64).min(self.len.saturating_sub(self.pos)) as usize;
        self.inner.read_exact_at(&mut buf[..n], self.pos)?;
        self.pos += n as u64;
        Ok(n)
    }
}

impl<R: ReadAt> Seek for Cursor<'_, R> {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        let pos = match to {
            SeekFrom::Start(p) => Some(p),
            SeekFrom::End(d) => self.len.checked_add_signed(d),
            SeekFrom::Current(d) => self.pos.checked_add_signed(d),
        };
        self.pos = pos.ok_or_else(|| std::io::Error::other("seek out of range"))?;
        Ok(self.pos)
    }
}

/// The records of the compressed chunk whose record spans `[chunk, end)` (cut at the end of
/// the file), decompressed by mcap's linear reader with every length bounded by `limits`:
/// `f(index, opcode, data)` for each until it returns `false`.
fn compressed_records(
    file: &impl ReadAt,
    chunk: u64,
    end: u64,
    limits: &FrameLimits,
    mut f: impl FnMut(u64, u8, &[u8]) -> bool,
) -> Result<(), BagError> {
    let limit = limits
        .message_bytes()
        .saturating_add(MESSAGE_HEAD)
        .min(usize::MAX as u64) as usize;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_record_length_limit(limit),
    );
    let mut pos = chunk;
    let mut k = 0;
    while let Some(event) = reader.next_event() {
        match event.map_err(BagError::Mcap)? {
            LinearReadEvent::ReadRequest(need) => {
                let n = (need as u64).min(end.saturating_sub(pos)) as usize;
                file.read_exact_at(&mut reader.insert(n)[..n], pos)
                    .map_err(BagError::Io)?;
                reader.notify_read(n);
                pos += n as u64;
            }
            LinearReadEvent::Record { opcode, data } => {
                if !f(k, opcode, data) {
                    return Ok(());
                }
                k += 1;
            }
        }
    }
    Ok(())
}

/// The image messages of one topic in a ROS 2 bag (MCAP, CDR), in log-time order, each
/// read only when its frame is analysed ([`Payload::Deferred`]); damaged messages and
/// chunks as error frames ([`Payload::Refused`]). Refused whole: a file that is not MCAP,
/// a bag without the topic, a topic that is not an image topic.
pub fn mcap(
    camera: &str,
    path: &Path,
    topic: &str,
    limits: &FrameLimits,
) -> Result<Vec<Frame>, SourceError> {
    let io = |source| SourceError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = open(path).map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    list(camera, path, topic, limits, &file, meta.len())
}

/// What a channel says about its messages.
#[derive(Debug, Clone)]
struct ChannelInfo {
    topic: String,
    encoding: String,
    schema: String,
}

/// One of the topic's messages as listed, or why it is not one.
struct Found {
    log_time: Option<u64>,
    entry: Entry,
}

enum Entry {
    Message {
        at: At,
        len: u64,
        kind: Kind,
        stamp_ms: i64,
    },
    /// A message of the topic that cannot be read (it counts in the topic's indexes).
    Damaged(String),
    /// A part of the bag that cannot be read (no message of its own).
    Lost(String),
}

/// The listing of one bag.
struct Lister<'a, R: ReadAt> {
    file: &'a R,
    len: u64,
    path: &'a Path,
    topic: &'a str,
    limits: FrameLimits,
    schemas: HashMap<u16, String>,
    channels: HashMap<u16, ChannelInfo>,
    topics: BTreeSet<String>,
    found: Vec<Found>,
    /// The topic's messages on a channel that is not an image channel: the bag is refused.
    not_images: Option<String>,
    /// Channels without a channel record, reported once each.
    unknown: HashSet<u16>,
    /// Chunks known from the summary's index not to hold the topic.
    skip: HashSet<u64>,
    /// Every chunk the summary names, to go on after a record whose length is impossible.
    chunk_starts: Vec<u64>,
    buf: Vec<u8>,
}

fn list<R: ReadAt>(
    camera: &str,
    path: &Path,
    topic: &str,
    limits: &FrameLimits,
    file: &R,
    len: u64,
) -> Result<Vec<Frame>, SourceError> {
    let bad = |message: String| SourceError::Mcap {
        path: path.to_path_buf(),
        message,
    };
    let mut magic = [0u8; 8];
    if len < 8 || file.read_exact_at(&mut magic, 0).is_err() || magic != mcap::MAGIC {
        return Err(bad("it does not start with the MCAP magic".into()));
    }
    let summary = read_summary(file, len).ok().flatten();
    let mut lister = Lister::new(file, len, path, topic, *limits, summary.as_ref(), true);
    lister.walk();
    if let Some(s) = &summary
        && !lister.skip.is_empty()
        && (lister.messages() as u64) < expected(s, topic)
    {
        // The index missed some of the topic's messages: read every chunk.
        lister = Lister::new(file, len, path, topic, *limits, Some(s), false);
        lister.walk();
    }
    lister.frames(camera)
}

/// The topic's messages the summary's statistics count.
fn expected(s: &mcap::Summary, topic: &str) -> u64 {
    let Some(stats) = &s.stats else { return 0 };
    s.channels
        .iter()
        .filter(|(_, c)| c.topic == topic)
        .map(|(id, _)| stats.channel_message_counts.get(id).copied().unwrap_or(0))
        .sum()
}

/// The bag's summary section, when it has one.
fn read_summary<R: ReadAt>(file: &R, len: u64) -> Result<Option<mcap::Summary>, BagError> {
    let mut cursor = Cursor {
        inner: file,
        pos: 0,
        len,
    };
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default()
            .with_file_size(len)
            .with_record_length_limit(len.min(SUMMARY_LIMIT) as usize),
    );
    while let Some(event) = reader.next_event() {
        match event.map_err(BagError::Mcap)? {
            SummaryReadEvent::ReadRequest(need) => {
                let n = cursor.read(reader.insert(need)).map_err(BagError::Io)?;
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let at = cursor.seek(to).map_err(BagError::Io)?;
                reader.notify_seeked(at);
            }
        }
    }
    Ok(reader.finish())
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

fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut w = [0u8; 8];
    w.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(w)
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    let mut w = [0u8; 4];
    w.copy_from_slice(&b[at..at + 4]);
    u32::from_le_bytes(w)
}

fn message_header(b: &[u8]) -> MessageHeader {
    MessageHeader {
        channel_id: u16::from_le_bytes([b[0], b[1]]),
        sequence: u32_at(b, 2),
        log_time: u64_at(b, 6),
        publish_time: u64_at(b, 14),
    }
}

impl<'a, R: ReadAt> Lister<'a, R> {
    fn new(
        file: &'a R,
        len: u64,
        path: &'a Path,
        topic: &'a str,
        limits: FrameLimits,
        summary: Option<&mcap::Summary>,
        skip: bool,
    ) -> Self {
        let mut l = Lister {
            file,
            len,
            path,
            topic,
            limits,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            topics: BTreeSet::new(),
            found: Vec::new(),
            not_images: None,
            unknown: HashSet::new(),
            skip: HashSet::new(),
            chunk_starts: Vec::new(),
            buf: Vec::new(),
        };
        if let Some(s) = summary {
            // The summary's channels stand in for channel records in chunks not read.
            for (id, c) in &s.channels {
                l.channels.insert(*id, channel_info(c));
            }
            l.chunk_starts = s
                .chunk_indexes
                .iter()
                .map(|c| c.chunk_start_offset)
                .collect();
            l.chunk_starts.sort_unstable();
            if skip && let Some(ours) = trusted_channels(s, topic) {
                l.skip = s
                    .chunk_indexes
                    .iter()
                    .filter(|c| !c.message_index_offsets.keys().any(|id| ours.contains(id)))
                    .map(|c| c.chunk_start_offset)
                    .collect();
                for (id, c) in &s.channels {
                    let n = s
                        .stats
                        .as_ref()
                        .and_then(|st| st.channel_message_counts.get(id));
                    if n.is_some_and(|n| *n > 0) {
                        l.topics.insert(c.topic.clone());
                    }
                }
            }
        }
        l
    }

    /// The topic's messages listed, damaged ones included.
    fn messages(&self) -> usize {
        self.found
            .iter()
            .filter(|f| !matches!(f.entry, Entry::Lost(_)))
            .count()
    }

    fn lost(&mut self, log_time: Option<u64>, why: String) {
        self.found.push(Found {
            log_time,
            entry: Entry::Lost(why),
        });
    }

    fn read(&mut self, offset: u64, n: u64) -> Result<&[u8], BagError> {
        self.buf.resize(n as usize, 0);
        self.file
            .read_exact_at(&mut self.buf, offset)
            .map_err(|error| BagError::IoAt { offset, error })?;
        Ok(&self.buf)
    }

    /// The records from byte 8 to the data end.
    fn walk(&mut self) {
        let mut pos = 8;
        loop {
            if pos >= self.len {
                self.lost(
                    None,
                    format!(
                        "the bag ends at byte {} without its data end record: it was cut short",
                        self.len
                    ),
                );
                return;
            }
            if pos + RECORD_HEAD > self.len {
                self.lost(
                    None,
                    format!("the bag is cut short inside the record at byte {pos}"),
                );
                return;
            }
            let (opcode, rlen) = match self.read(pos, RECORD_HEAD) {
                Ok(h) => (h[0], u64_at(h, 1)),
                Err(e) => return self.lost(None, e.to_string()),
            };
            let body = pos + RECORD_HEAD;
            let end = body.checked_add(rlen).filter(|e| *e <= self.len);
            match (opcode, end) {
                (op::DATA_END | op::FOOTER, _) => return,
                (op::CHUNK, _) if self.skip.contains(&pos) && end.is_some() => {}
                (op::CHUNK, _) => self.chunk(pos, body, body.saturating_add(rlen)),
                (_, None) => {
                    let what = if opcode == op::MESSAGE {
                        self.message_head(body, self.len)
                    } else {
                        None
                    };
                    let why = format!(
                        "the record at byte {pos} (opcode 0x{opcode:02x}) claims {rlen} bytes, past the end of the file ({} bytes): the bag is cut short or damaged",
                        self.len
                    );
                    match what {
                        Some(log_time) => self.damaged(Some(log_time), why),
                        None => self.lost(None, why),
                    }
                }
                (_, Some(end)) => self.record(opcode, body, end),
            }
            match end {
                Some(end) => pos = end,
                // An impossible length: go on at the next chunk the summary names.
                None => match self.chunk_starts.iter().find(|s| **s > pos) {
                    Some(next) => pos = *next,
                    None => return,
                },
            }
        }
    }

    /// The log time of a message of the topic whose header lies at `body` (before `end`).
    fn message_head(&mut self, body: u64, end: u64) -> Option<u64> {
        if body + MESSAGE_HEAD > end {
            return None;
        }
        let h = message_header(self.read(body, MESSAGE_HEAD).ok()?);
        let c = self.channels.get(&h.channel_id)?;
        (c.topic == self.topic).then_some(h.log_time)
    }

    fn damaged(&mut self, log_time: Option<u64>, why: String) {
        self.found.push(Found {
            log_time,
            entry: Entry::Damaged(why),
        });
    }

    /// A record (outside a chunk or in an uncompressed one) that lies in `[body, end)`.
    fn record(&mut self, opcode: u8, body: u64, end: u64) {
        let rlen = end - body;
        match opcode {
            op::SCHEMA | op::CHANNEL => {
                if rlen > META_LIMIT {
                    return self.lost(
                        None,
                        format!("a schema or channel record of {rlen} bytes at byte {body}"),
                    );
                }
                let parsed = match self.read(body, rlen) {
                    Ok(b) => mcap::parse_record(opcode, b).map(|r| r.into_owned()),
                    Err(e) => return self.lost(None, e.to_string()),
                };
                match parsed {
                    Ok(r) => self.meta(r),
                    Err(e) => self.lost(None, format!("the record at byte {body}: {e}")),
                }
            }
            op::MESSAGE => {
                if rlen < MESSAGE_HEAD {
                    return self.lost(
                        None,
                        format!("a message record of {rlen} bytes at byte {body}"),
                    );
                }
                let h = match self.read(body, MESSAGE_HEAD) {
                    Ok(b) => message_header(b),
                    Err(e) => return self.lost(None, e.to_string()),
                };
                let at = body + MESSAGE_HEAD;
                self.message(h, rlen - MESSAGE_HEAD, At::File(at), None);
            }
            _ => {}
        }
    }

    fn meta(&mut self, r: Record<'static>) {
        match r {
            Record::Schema { header, .. } => {
                self.schemas.insert(header.id, header.name);
            }
            Record::Channel(c) => {
                let schema = self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                let schema = match self.channels.get(&c.id) {
                    // A schema named by the summary but not read (its record in a skipped chunk).
                    Some(old) if schema.is_empty() => old.schema.clone(),
                    _ => schema,
                };
                self.channels.insert(
                    c.id,
                    ChannelInfo {
                        topic: c.topic,
                        encoding: c.message_encoding,
                        schema,
                    },
                );
            }
            _ => {}
        }
    }

    /// A message of `len` CDR bytes at `at`; `data` when they are in memory already (a
    /// compressed chunk's), else read here if it is one of the topic's.
    fn message(&mut self, h: MessageHeader, len: u64, at: At, data: Option<&[u8]>) {
        let Some(c) = self.channels.get(&h.channel_id) else {
            if !self.unknown.insert(h.channel_id) {
                return;
            }
            return self.lost(
                Some(h.log_time),
                format!(
                    "a message on channel {} that no channel record names (its topic is unknown; later ones are not reported)",
                    h.channel_id
                ),
            );
        };
        if !self.topics.contains(&c.topic) {
            self.topics.insert(c.topic.clone());
        }
        if c.topic != self.topic {
            return;
        }
        let kind = match Kind::of(&c.encoding, &c.schema) {
            Ok(k) => k,
            Err(e) => {
                self.not_images.get_or_insert(e.to_string());
                return;
            }
        };
        let t = Some(h.log_time);
        let max = self.limits.message_bytes();
        if len > max {
            return self.damaged(
                t,
                format!(
                    "a message of {len} bytes, more than the profile's frame limits allow ({max} bytes); not read"
                ),
            );
        }
        let checked = match (data, at) {
            (Some(d), _) => cdr::check(kind, d, &self.limits).map_err(BagError::Cdr),
            (None, At::File(offset)) => {
                let limits = self.limits;
                match self.read(offset, len) {
                    Ok(d) => cdr::check(kind, d, &limits).map_err(BagError::Cdr),
                    Err(e) => Err(e),
                }
            }
            (None, At::Chunk { .. }) => Err(BagError::NotRead),
        };
        match checked {
            Ok(c) => self.found.push(Found {
                log_time: t,
                entry: Entry::Message {
                    at,
                    len,
                    kind,
                    stamp_ms: c.stamp_ms,
                },
            }),
            Err(e) => self.damaged(t, e.to_string()),
        }
        // A large message's buffer is not kept for the rest of the listing.
        if self.buf.capacity() > 1 << 20 {
            self.buf = Vec::new();
        }
    }
}

/// The channels of `topic` when the summary can be trusted to index every message of
/// theirs (statistics that account for every message, every channel with messages named,
/// chunk indexes): chunks whose index names none of them need not be read.
fn trusted_channels(s: &mcap::Summary, topic: &str) -> Option<Vec<u16>> {
    let stats = s.stats.as_ref()?;
    if s.chunk_indexes.is_empty() {
        return None;
    }
    let counted: u64 = stats.channel_message_counts.values().sum();
    let named = |id: &u16| s.channels.contains_key(id);
    if counted != stats.message_count
        || stats
            .channel_message_counts
            .iter()
            .any(|(id, n)| *n > 0 && !named(id))
    {
        return None;
    }
    Some(
        s.channels
            .iter()
            .filter(|(_, c)| c.topic == topic)
            .map(|(id, _)| *id)
            .collect(),
    )
}

mod chunks;
mod listed;

#[cfg(test)]
#[path = "bag_tests.rs"]
mod tests;
