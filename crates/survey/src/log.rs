//! The append-only decision log (JSON lines), durable record by record.
//!
//! Each record is written as one line and `fsync`ed before the caller reports its trigger
//! as done, so a run killed at any point (kill -9, power cut) leaves a log whose complete
//! lines are all valid. A torn last line (the write that was cut) is detected when the log
//! is reopened and dropped; `--resume` continues after the last complete record.

use crate::record::{DecisionRecord, LOG_FORMAT};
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
        "decision log {path}:{line}: not a valid record ({message}); refusing to continue this log"
    )]
    Corrupt {
        /// The log file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// Why it is invalid.
        message: String,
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
    /// Every complete, valid record, in order.
    pub records: Vec<DecisionRecord>,
    /// Byte length of the complete lines (where a torn tail starts).
    pub complete_len: u64,
    /// Bytes of a torn last line, if the last write was cut.
    pub torn_tail_bytes: u64,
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

fn parse_log(path: &Path, bytes: &[u8]) -> Result<LogContents, LogError> {
    let complete_len = bytes
        .iter()
        .rposition(|b| *b == b'\n')
        .map(|i| i + 1)
        .unwrap_or(0);
    let mut records = Vec::new();
    for (i, line) in bytes[..complete_len].split(|b| *b == b'\n').enumerate() {
        if line.is_empty() {
            continue;
        }
        let rec: DecisionRecord = serde_json::from_slice(line).map_err(|e| LogError::Corrupt {
            path: path.to_path_buf(),
            line: i + 1,
            message: e.to_string(),
        })?;
        if rec.format != LOG_FORMAT {
            return Err(LogError::Corrupt {
                path: path.to_path_buf(),
                line: i + 1,
                message: format!(
                    "log format {} (this runtime reads {LOG_FORMAT})",
                    rec.format
                ),
            });
        }
        records.push(rec);
    }
    Ok(LogContents {
        records,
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
}

impl LogReader {
    /// Opens a log for reading.
    pub fn open(path: &Path) -> Result<LogReader, LogError> {
        let f = File::open(path).map_err(|source| LogError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(LogReader {
            path: path.to_path_buf(),
            reader: std::io::BufReader::with_capacity(1 << 16, f),
            line: 0,
            buf: Vec::with_capacity(1 << 14),
        })
    }
}

impl Iterator for LogReader {
    type Item = Result<DecisionRecord, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        use std::io::BufRead;
        loop {
            self.buf.clear();
            self.line += 1;
            match self.reader.read_until(b'\n', &mut self.buf) {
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
                    return Some(
                        serde_json::from_slice::<DecisionRecord>(&self.buf[..self.buf.len() - 1])
                            .map_err(|e| LogError::Corrupt {
                                path: self.path.clone(),
                                line: self.line,
                                message: e.to_string(),
                            }),
                    );
                }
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
        if !resume && (!contents.records.is_empty() || contents.torn_tail_bytes > 0) {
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
        let resumed = resume.then_some(Resumed {
            records: contents.records.len() as u64,
            dropped_torn_bytes: contents.torn_tail_bytes,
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
        self.line.clear();
        serde_json::to_writer(&mut self.line, rec).map_err(|e| LogError::Serialize {
            path: self.path.clone(),
            seq: rec.seq,
            message: e.to_string(),
        })?;
        self.line.push(b'\n');
        let io = |source| LogError::Io {
            path: self.path.clone(),
            source,
        };
        self.file.write_all(&self.line).map_err(io)?;
        self.file.sync_data().map_err(io)?;
        self.next_seq = rec.seq + 1;
        Ok(())
    }
}

fn sync_parent(path: &Path) -> std::io::Result<()> {
    match path.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) => File::open(dir)?.sync_all(),
        None => File::open(".")?.sync_all(),
    }
}
