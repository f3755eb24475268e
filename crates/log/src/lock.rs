//! One writer per decision log, and whether a log's run has ended.
//!
//! - [`LogLock`]: an advisory lock (`flock`, exclusive, non-blocking) on `<log>.lock`, held
//!   for the whole run and released by the kernel when the process ends however it ends
//!   (kill -9 included). The holder writes its pid into the file, so a second `rgs run` on
//!   the same log is refused naming it. The file stays after the run (removing it would let
//!   two runs lock two different files of one name).
//! - [`RunEnd`]: `<log>.end`, written when a run ended on its own (its frames ran out,
//!   `--max-sets` was reached, or every dispenser was empty under `stop-run`): such a log is
//!   complete, and `rgs run --resume auto` starts a new run folder instead of continuing it.
//!   A run stopped by a signal, a full disk or a crash leaves no such file: its log resumes.

use crate::log::LogError;
use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

fn sibling(log: &Path, suffix: &str) -> PathBuf {
    let mut name = log.as_os_str().to_os_string();
    name.push(suffix);
    PathBuf::from(name)
}

/// The lock file of a log: `<log>.lock`.
pub fn lock_path(log: &Path) -> PathBuf {
    sibling(log, ".lock")
}

/// The end marker of a log: `<log>.end`.
pub fn end_path(log: &Path) -> PathBuf {
    sibling(log, ".end")
}

/// The exclusive hold on a decision log; released when dropped or when the process ends.
#[derive(Debug)]
pub struct LogLock {
    _file: File,
    path: PathBuf,
}

impl LogLock {
    /// Takes the lock of `log` (creating its folder and lock file), or says who holds it.
    pub fn acquire(log: &Path) -> Result<LogLock, LogError> {
        let path = lock_path(log);
        let io = |source| LogError::Io {
            path: path.clone(),
            source,
        };
        if let Some(dir) = log.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut text = String::new();
                let _ = file.read_to_string(&mut text);
                let pid = text
                    .split_whitespace()
                    .next()
                    .filter(|p| p.parse::<u32>().is_ok())
                    .unwrap_or("unknown")
                    .to_string();
                return Err(LogError::Locked {
                    path: log.to_path_buf(),
                    lock: path,
                    pid,
                });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
        }
        file.set_len(0).map_err(io)?;
        writeln!(file, "{}", std::process::id()).map_err(io)?;
        file.sync_data().map_err(io)?;
        Ok(LogLock { _file: file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// How a run ended on its own (the content of `<log>.end`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunEnd {
    /// Frame-set records in the log when the run ended.
    pub records: u64,
    /// When, ms since the Unix epoch.
    pub ended_at_ms: u64,
    /// Why: `the frames ran out`, `--max-sets 20 reached`, the `stop-run` reason.
    pub reason: String,
}

impl RunEnd {
    /// Writes `<log>.end` (whole: written beside and renamed, then the folder synced).
    pub fn write(&self, log: &Path) -> Result<(), LogError> {
        let path = end_path(log);
        let io = |source| LogError::Io {
            path: path.clone(),
            source,
        };
        let tmp = sibling(log, ".end.partial");
        let text = serde_json::to_string(self).map_err(|e| io(std::io::Error::other(e)))?;
        let mut f = File::create(&tmp).map_err(io)?;
        f.write_all(text.as_bytes())
            .and_then(|()| f.write_all(b"\n"))
            .and_then(|()| f.sync_all())
            .map_err(io)?;
        std::fs::rename(&tmp, &path).map_err(io)?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            File::open(dir).and_then(|d| d.sync_all()).map_err(io)?;
        }
        Ok(())
    }

    /// The end marker of `log`, when it says the run ended with `records` records in the
    /// log (a marker that disagrees with the log, from a log continued after it, is none).
    pub fn read(log: &Path, records: u64) -> Option<RunEnd> {
        let text = std::fs::read_to_string(end_path(log)).ok()?;
        serde_json::from_str::<RunEnd>(&text)
            .ok()
            .filter(|e| e.records == records)
    }

    /// Removes the end marker of `log` (a run continuing it).
    pub fn clear(log: &Path) -> Result<(), LogError> {
        let path = end_path(log);
        match std::fs::remove_file(&path) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(source) => Err(LogError::Io { path, source }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_names_the_holder_and_the_end_marker_matches_its_log() {
        let dir = tempfile::tempdir().expect("tempdir");
        let log = dir.path().join("out").join("decisions.jsonl");
        let held = LogLock::acquire(&log).expect("first lock");
        let err = LogLock::acquire(&log).expect_err("second lock refused");
        let text = err.to_string();
        assert!(
            text.contains(&format!("pid {}", std::process::id())),
            "{text}"
        );
        drop(held);
        LogLock::acquire(&log).expect("free again once released");

        let end = RunEnd {
            records: 3,
            ended_at_ms: 1,
            reason: "the frames ran out".into(),
        };
        end.write(&log).expect("write");
        assert_eq!(RunEnd::read(&log, 3), Some(end));
        assert_eq!(RunEnd::read(&log, 4), None, "the log went on after it");
        RunEnd::clear(&log).expect("clear");
        assert_eq!(RunEnd::read(&log, 3), None);
    }
}
