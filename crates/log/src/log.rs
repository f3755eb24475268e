//! The append-only decision log (JSON lines), durable record by record.
//!
//! Each record is written as one line and `fsync`ed before the caller reports its trigger
//! as done, so a run killed at any point (kill -9, power cut) leaves a log whose complete
//! lines are all valid. A torn last line (the write that was cut) is detected when the log
//! is reopened and dropped; `--resume` continues after the last complete record.
//!
//! Frame-set records carry `seq` in increasing order: every reader refuses a log whose
//! `seq` repeats or goes backwards (two writers interleaved, or logs were joined), naming
//! the line. One writer per log is kept by [`crate::lock::LogLock`].

use crate::control::{ControlRecord, paused_after};
use crate::record::{DecisionRecord, LOG_FORMAT};
use crate::trigger::{Reconciler, TriggerRecord, awaits_trigger};
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Decision log errors.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be created, read, written or synced.
    #[error("decision log {path}: {source}")]
    Io {
        /// The log file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A complete line in the middle of the log is not a valid record: the log was edited
    /// or the disk is failing. Nothing is dropped silently.
    #[error(
        "decision log {path}:{line}: not a valid record ({why}); refusing to continue this log"
    )]
    Corrupt {
        /// The log file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// Why it is invalid.
        why: LineError,
    },
    /// A frame-set record's `seq` repeats or goes backwards: two runs wrote this log at
    /// once, or logs were joined. Nothing after it can be trusted to be one survey.
    #[error(
        "decision log {path}:{line}: seq {seq} {how} seq {previous} of line {previous_line}: two runs wrote this log (or logs were joined); refusing to read it"
    )]
    Sequence {
        /// The log file.
        path: PathBuf,
        /// 1-based line number of the offending record.
        line: usize,
        /// Its seq.
        seq: u64,
        /// `repeats` or `goes backwards after`.
        how: &'static str,
        /// The seq of the record before it.
        previous: u64,
        /// The line of the record before it.
        previous_line: usize,
    },
    /// Another process holds the log (a run still going, or a unit restarted while the old
    /// process lives).
    #[error(
        "decision log {path} is in use by another rgs run (pid {pid}, lock {lock}): one writer per log; stop that run first or choose another output folder"
    )]
    Locked {
        /// The log file.
        path: PathBuf,
        /// The lock file beside it.
        lock: PathBuf,
        /// The holder's pid as it wrote it in the lock file (`unknown` if unreadable).
        pid: String,
    },
    /// The log already has records and the run was not asked to resume.
    #[error(
        "decision log {path} already holds {records} records: pass --resume to continue it, or choose another outputs.decision_log"
    )]
    Exists {
        /// The log file.
        path: PathBuf,
        /// Records in it.
        records: usize,
    },
    /// A record could not be serialized.
    #[error("decision log {path}: cannot serialize record {seq}: {message}")]
    Serialize {
        /// The log file.
        path: PathBuf,
        /// The record's seq.
        seq: u64,
        /// Why.
        message: String,
    },
}

/// What was found in an existing log.
#[derive(Debug, Clone, PartialEq)]
pub struct LogContents {
    /// Every complete, valid frame-set record, in order.
    pub records: Vec<DecisionRecord>,
    /// Every crew control line (pause, resume), in order.
    pub controls: Vec<ControlRecord>,
    /// Every trigger line (what became of a timed drop), in order; each is also folded into
    /// its record's actuation.
    pub triggers: Vec<TriggerRecord>,
    /// Byte length of the complete lines (where a torn tail starts).
    pub complete_len: u64,
    /// Bytes of a torn last line, if the last write was cut.
    pub torn_tail_bytes: u64,
}

/// One line of the log: a frame set's record, or a crew control.
#[derive(Debug, Clone, PartialEq)]
pub enum LogLine {
    /// A frame set's record.
    Decision(Box<DecisionRecord>),
    /// A crew control (pause, resume).
    Control(ControlRecord),
    /// What became of a timed drop's trigger.
    Trigger(TriggerRecord),
}

/// Why a line of the log is not a record or a control line.
#[derive(Debug, thiserror::Error)]
pub enum LineError {
    /// Not JSON of either shape (the message of the shape the line looks like).
    #[error("{0}")]
    Json(serde_json::Error),
    /// A line longer than [`MAX_LINE_BYTES`].
    #[error("a line longer than {MAX_LINE_BYTES} bytes")]
    TooLong,
    /// A record of another log format.
    #[error("log format {found} (this runtime reads {LOG_FORMAT})")]
    Format {
        /// The line's `format`.
        found: u32,
    },
}

/// Parses one complete line (without its newline); the error says why it is not a record.
pub fn parse_line(line: &[u8]) -> Result<LogLine, LineError> {
    let decision_err = match serde_json::from_slice::<DecisionRecord>(line) {
        Ok(rec) => return check_format(rec.format).map(|()| LogLine::Decision(Box::new(rec))),
        Err(e) => e,
    };
    // Control and trigger lines are written `{"format":N,"control":...` and
    // `{"format":N,"trigger":...`: that prefix says which message is the useful one when no
    // shape fits.
    let head = line.get(..line.len().min(40)).unwrap_or_default();
    let starts = |key: &[u8]| head.windows(key.len()).any(|w| w == key);
    if starts(b"\"trigger\":") {
        return match serde_json::from_slice::<TriggerRecord>(line) {
            Ok(t) => check_format(t.format).map(|()| LogLine::Trigger(t)),
            Err(e) => Err(LineError::Json(e)),
        };
    }
    match serde_json::from_slice::<ControlRecord>(line) {
        Ok(c) => check_format(c.format).map(|()| LogLine::Control(c)),
        Err(e) if starts(b"\"control\":") => Err(LineError::Json(e)),
        Err(_) => Err(LineError::Json(decision_err)),
    }
}

fn check_format(format: u32) -> Result<(), LineError> {
    if format == LOG_FORMAT {
        Ok(())
    } else {
        Err(LineError::Format { found: format })
    }
}

/// Reads a log, tolerating only a torn last line.
pub fn read_log(path: &Path) -> Result<LogContents, LogError> {
    let io = |source| LogError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut bytes = Vec::new();
    File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(io)?;
    parse_log(path, &bytes)
}

/// Checks that frame-set records' `seq` only increases (`last`: the previous record's seq
/// and line).
#[derive(Debug, Default, Clone, Copy)]
struct SeqOrder {
    last: Option<(u64, usize)>,
}

impl SeqOrder {
    fn check(&mut self, path: &Path, seq: u64, line: usize) -> Result<(), LogError> {
        if let Some((previous, previous_line)) = self.last
            && seq <= previous
        {
            return Err(LogError::Sequence {
                path: path.to_path_buf(),
                line,
                seq,
                how: if seq == previous {
                    "repeats"
                } else {
                    "goes backwards after"
                },
                previous,
                previous_line,
            });
        }
        self.last = Some((seq, line));
        Ok(())
    }
}

fn parse_log(path: &Path, bytes: &[u8]) -> Result<LogContents, LogError> {
    let complete_len = bytes
        .iter()
        .rposition(|b| *b == b'\n')
        .map(|i| i + 1)
        .unwrap_or(0);
    let mut records: Vec<DecisionRecord> = Vec::new();
    let mut controls = Vec::new();
    let mut triggers = Vec::new();
    let mut order = SeqOrder::default();
    for (i, line) in bytes[..complete_len].split(|b| *b == b'\n').enumerate() {
        if line.is_empty() {
            continue;
        }
        match parse_line(line).map_err(|why| LogError::Corrupt {
            path: path.to_path_buf(),
            line: i + 1,
            why,
        })? {
            LogLine::Decision(rec) => {
                order.check(path, rec.seq, i + 1)?;
                records.push(*rec)
            }
            LogLine::Control(c) => controls.push(c),
            LogLine::Trigger(t) => {
                // Its record is one of the last few (seq only increases).
                if let Some(rec) = records.iter_mut().rev().find(|r| r.seq == t.seq) {
                    t.apply_to(rec);
                }
                triggers.push(t);
            }
        }
    }
    Ok(LogContents {
        records,
        controls,
        triggers,
        complete_len: complete_len as u64,
        torn_tail_bytes: (bytes.len() - complete_len) as u64,
    })
}

/// Streams the complete records of a log one at a time (memory stays flat however long
/// the survey); a torn last line ends the stream, a corrupt complete line is an error.
#[derive(Debug)]
pub struct LogReader {
    path: PathBuf,
    reader: std::io::BufReader<File>,
    line: usize,
    buf: Vec<u8>,
    /// The `seq` order of the records read so far.
    order: SeqOrder,
    /// A line over [`MAX_LINE_BYTES`] was met: the stream ends after its error.
    overlong: bool,
    /// Records held until their timed drops' trigger lines are read.
    held: Reconciler,
    /// The lines ran out: the held records are given out as they are.
    ended: bool,
    /// An error met while records were held, given out after them.
    failed: Option<LogError>,
}

/// The longest line [`LogReader`] reads (`rgs replay`, `rgs.read_log`; bytes, newline
/// included): far above any record the runtime writes, so that a file that is not a log
/// (a binary file without newlines) is refused with its line number instead of being read
/// into memory whole.
pub const MAX_LINE_BYTES: usize = 16 << 20;

impl LogReader {
    /// Opens a log for reading: a regular file (a FIFO, device or directory is refused at
    /// once, without blocking on it).
    pub fn open(path: &Path) -> Result<LogReader, LogError> {
        use std::os::unix::fs::OpenOptionsExt;
        let io = |source| LogError::Io {
            path: path.to_path_buf(),
            source,
        };
        let f = OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
            .open(path)
            .map_err(io)?;
        let ft = f.metadata().map_err(io)?.file_type();
        if !ft.is_file() {
            use std::os::unix::fs::FileTypeExt;
            let kind = if ft.is_dir() {
                "a directory"
            } else if ft.is_fifo() {
                "a FIFO"
            } else if ft.is_socket() {
                "a socket"
            } else if ft.is_char_device() || ft.is_block_device() {
                "a device"
            } else {
                "a special file"
            };
            return Err(io(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("{kind}, not a regular file: a decision log is a regular file"),
            )));
        }
        Ok(LogReader {
            path: path.to_path_buf(),
            reader: std::io::BufReader::with_capacity(1 << 16, f),
            line: 0,
            buf: Vec::with_capacity(1 << 14),
            order: SeqOrder::default(),
            overlong: false,
            held: Reconciler::default(),
            ended: false,
            failed: None,
        })
    }
}

impl LogReader {
    /// The next complete line, frame-set record or crew control; a frame-set record whose
    /// `seq` does not follow the one before is an error ([`LogError::Sequence`]).
    pub fn next_line(&mut self) -> Option<Result<LogLine, LogError>> {
        let line = self.next_line_unordered()?;
        if let Ok(LogLine::Decision(rec)) = &line
            && let Err(e) = self.order.check(&self.path, rec.seq, self.line)
        {
            return Some(Err(e));
        }
        Some(line)
    }

    /// The next complete line, unchecked against the lines before it.
    fn next_line_unordered(&mut self) -> Option<Result<LogLine, LogError>> {
        use std::io::BufRead;
        if self.overlong {
            return None;
        }
        loop {
            self.buf.clear();
            self.line += 1;
            let mut bounded = (&mut self.reader).take(MAX_LINE_BYTES as u64);
            let read = bounded.read_until(b'\n', &mut self.buf);
            if read.is_ok() && self.buf.len() >= MAX_LINE_BYTES && !self.buf.ends_with(b"\n") {
                self.overlong = true;
                self.buf = Vec::new();
                return Some(Err(LogError::Corrupt {
                    path: self.path.clone(),
                    line: self.line,
                    why: LineError::TooLong,
                }));
            }
            match read {
                Err(source) => {
                    return Some(Err(LogError::Io {
                        path: self.path.clone(),
                        source,
                    }));
                }
                Ok(0) => return None,
                Ok(_) if !self.buf.ends_with(b"\n") => {
                    tracing::warn!(log = %self.path.display(), line = self.line, "ignoring the torn last line of the decision log");
                    return None;
                }
                Ok(1) => continue,
                Ok(_) => {
                    return Some(parse_line(&self.buf[..self.buf.len() - 1]).map_err(|why| {
                        LogError::Corrupt {
                            path: self.path.clone(),
                            line: self.line,
                            why,
                        }
                    }));
                }
            }
        }
    }
}

/// The frame-set records, each with its timed drops' trigger lines folded in, as
/// [`read_log`] gives them (crew controls and trigger lines themselves are skipped:
/// [`LogReader::next_line`] gives them). A record whose trigger is still scheduled waits
/// for its trigger line, the records after it with it.
impl Iterator for LogReader {
    type Item = Result<DecisionRecord, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(rec) = self.held.ready() {
                return Some(Ok(rec));
            }
            if self.ended || self.failed.is_some() {
                // The held records first, as they are, then the error (reading goes on
                // after it, as it did before any record was held).
                if let Some(rec) = self.held.flush() {
                    return Some(Ok(rec));
                }
                return self.failed.take().map(Err);
            }
            match self.next_line() {
                Some(Ok(LogLine::Decision(rec))) => self.held.record(*rec),
                Some(Ok(LogLine::Control(_))) => {}
                Some(Ok(LogLine::Trigger(t))) => {
                    self.held.trigger(&t);
                }
                Some(Err(e)) => self.failed = Some(e),
                None => self.ended = true,
            }
        }
    }
}

/// An open decision log.
#[derive(Debug)]
pub struct DecisionLog {
    path: PathBuf,
    file: File,
    next_seq: u64,
    line: Vec<u8>,
}

/// How an existing log was taken over.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Resumed {
    /// Complete records already in the log.
    pub records: u64,
    /// Bytes of a torn last line that were dropped.
    pub dropped_torn_bytes: u64,
    /// The crew's pause still in force (the log's last control was a pause): a resumed run
    /// keeps holding the drops until the crew resumes.
    pub paused: Option<ControlRecord>,
    /// Timed drops the log says were scheduled and never sent, refused or cancelled (the
    /// run was killed before their time): `(seq, dispenser, due_ms)`. A resumed run cancels
    /// them ([`DecisionLog::append_trigger`]) and never sends them.
    pub unsent: Vec<(u64, String, i64)>,
}

fn unsent(records: &[DecisionRecord]) -> Vec<(u64, String, i64)> {
    records
        .iter()
        .filter(|r| awaits_trigger(r))
        .flat_map(|r| {
            r.actuation
                .iter()
                .filter(|a| a.outcome == crate::trigger::SCHEDULED_OUTCOME)
                .map(|a| {
                    let due = a.schedule.as_ref().map_or(0, |s| s.due_ms);
                    (r.seq, a.dispenser.clone(), due)
                })
        })
        .collect()
}

impl DecisionLog {
    /// Opens the log for a run: a new or empty file, or, with `resume`, an existing log
    /// whose torn tail (if any) is cut off. Returns the log and, when resuming, what was
    /// found.
    pub fn open(path: &Path, resume: bool) -> Result<(DecisionLog, Option<Resumed>), LogError> {
        let io = |source| LogError::Io {
            path: path.to_path_buf(),
            source,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let existed = path.exists();
        let mut file = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(path)
            .map_err(io)?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes).map_err(io)?;
        let contents = parse_log(path, &bytes)?;
        if !resume
            && (!contents.records.is_empty()
                || !contents.controls.is_empty()
                || contents.torn_tail_bytes > 0)
        {
            return Err(LogError::Exists {
                path: path.to_path_buf(),
                records: contents.records.len(),
            });
        }
        if contents.torn_tail_bytes > 0 {
            tracing::warn!(
                log = %path.display(),
                bytes = contents.torn_tail_bytes,
                "dropping the torn last line of the decision log (the previous run was cut mid-write)"
            );
            file.set_len(contents.complete_len).map_err(io)?;
            file.sync_all().map_err(io)?;
        }
        file.seek(SeekFrom::End(0)).map_err(io)?;
        if !existed {
            sync_parent(path).map_err(io)?;
        }
        let next_seq = contents.records.last().map(|r| r.seq + 1).unwrap_or(0);
        let resumed = resume.then(|| Resumed {
            records: contents.records.len() as u64,
            dropped_torn_bytes: contents.torn_tail_bytes,
            paused: paused_after(&contents.controls).cloned(),
            unsent: unsent(&contents.records),
        });
        Ok((
            DecisionLog {
                path: path.to_path_buf(),
                file,
                next_seq,
                line: Vec::with_capacity(4096),
            },
            resumed,
        ))
    }

    /// The seq the next record must carry.
    pub fn next_seq(&self) -> u64 {
        self.next_seq
    }

    /// The log's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one record as one line and makes it durable (`fdatasync`) before returning.
    pub fn append(&mut self, rec: &DecisionRecord) -> Result<(), LogError> {
        self.write_line(rec, rec.seq)?;
        self.next_seq = rec.seq + 1;
        Ok(())
    }

    /// Appends a crew control as one line, applying from the next frame set's seq, and makes
    /// it durable before returning. Returns the line as written.
    pub fn append_control(
        &mut self,
        control: crate::control::ControlAction,
        client: &str,
        at_ms: u64,
    ) -> Result<ControlRecord, LogError> {
        let rec = ControlRecord {
            format: LOG_FORMAT,
            control,
            at_ms,
            client: client.to_string(),
            from_seq: self.next_seq,
        };
        self.write_line(&rec, self.next_seq)?;
        Ok(rec)
    }

    /// Appends a trigger line (what became of a timed drop) and makes it durable before
    /// returning.
    pub fn append_trigger(&mut self, t: &TriggerRecord) -> Result<(), LogError> {
        self.write_line(t, t.seq)
    }

    /// One line, written and synced (`seq` names it in an error).
    fn write_line<T: serde::Serialize>(&mut self, line: &T, seq: u64) -> Result<(), LogError> {
        self.line.clear();
        serde_json::to_writer(&mut self.line, line).map_err(|e| LogError::Serialize {
            path: self.path.clone(),
            seq,
            message: e.to_string(),
        })?;
        self.line.push(b'\n');
        let io = |source| LogError::Io {
            path: self.path.clone(),
            source,
        };
        self.file.write_all(&self.line).map_err(io)?;
        self.file.sync_data().map_err(io)
    }
}

fn sync_parent(path: &Path) -> std::io::Result<()> {
    match path.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) => File::open(dir)?.sync_all(),
        None => File::open(".")?.sync_all(),
    }
}
