//! Whose log this is, where the run writes, and how much it may keep.
//!
//! - One writer per decision log: the run holds [`LogLock`] (`<log>.lock`) from before it
//!   reads the log to its exit; a second run on the same outputs is refused with the pid.
//! - `--resume auto`: the newest log of the output folder's chain (the folder itself, then
//!   `run-2/`, `run-3/`, ... beside the log) is resumed when its run did not end (a signal,
//!   a crash, kill -9, a full disk); a log whose run ended on its own ([`RunEnd`]) is left
//!   as it is and the run starts the next folder of the chain.
//! - `outputs.retention`: overlays and frame copies (`outputs.frames`) are removed oldest
//!   first to keep the run's files under the budget; the decision log is never removed.

use super::{OutputPaths, RunError};
use rgs_log::{LogLock, RunEnd, read_log};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};

/// How a run treats an existing decision log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Resume {
    /// A new log: an existing one with records is refused.
    #[default]
    No,
    /// `--resume`: continue the log after its last complete record.
    Always,
    /// `--resume auto`: continue the log if its run did not end, else start the next run
    /// folder.
    Auto,
}

/// The outputs a run writes, its hold on the log, and whether it continues it.
#[derive(Debug)]
pub struct Taken {
    /// Where the run writes.
    pub out: OutputPaths,
    /// Continue the log (`DecisionLog::open(.., true)`).
    pub resume: bool,
    /// Held for the run.
    pub lock: LogLock,
}

/// The `n`-th folder of a log's chain (`n >= 2`): `run-N/` beside the log.
pub fn chain_folder(log: &Path, n: u32) -> PathBuf {
    log.parent()
        .unwrap_or_else(|| Path::new("."))
        .join(format!("run-{n}"))
}

/// Locks the log the run will write and decides whether it continues it.
pub fn take(out: &OutputPaths, resume: Resume) -> Result<Taken, RunError> {
    match resume {
        Resume::No | Resume::Always => {
            let lock = LogLock::acquire(&out.decision_log)?;
            if resume == Resume::Always || !out.decision_log.exists() {
                // The log goes on (or starts): an end marker from before says nothing of it.
                RunEnd::clear(&out.decision_log)?;
            }
            Ok(Taken {
                out: out.clone(),
                resume: resume == Resume::Always,
                lock,
            })
        }
        Resume::Auto => {
            let base = &out.decision_log;
            let mut n = 1;
            while chain_folder(base, n + 1).join("decisions.jsonl").exists() {
                n += 1;
            }
            loop {
                let here = if n == 1 {
                    out.clone()
                } else {
                    out.in_folder(&chain_folder(base, n))
                };
                let lock = LogLock::acquire(&here.decision_log)?;
                let records = match here.decision_log.exists() {
                    true => read_log(&here.decision_log)?.records.len() as u64,
                    false => 0,
                };
                match RunEnd::read(&here.decision_log, records) {
                    Some(end) if records > 0 => {
                        tracing::info!(
                            log = %here.decision_log.display(),
                            records,
                            reason = %end.reason,
                            "that survey's run ended: starting the next run folder"
                        );
                        n += 1;
                    }
                    _ => {
                        RunEnd::clear(&here.decision_log)?;
                        return Ok(Taken {
                            out: here,
                            resume: true,
                            lock,
                        });
                    }
                }
            }
        }
    }
}

/// Keeps a run's files under `outputs.retention` by removing its overlays oldest first.
#[derive(Debug)]
pub struct Retention {
    max_bytes: u64,
    overlays: VecDeque<(PathBuf, u64)>,
    overlay_bytes: u64,
    others: Vec<PathBuf>,
    log: PathBuf,
    removed: u64,
    warned: bool,
}

impl Retention {
    /// The budget of `out` (none: keeps everything), with the overlays already in its
    /// folder (a resumed run's) counted oldest first (their names start with the seq).
    pub fn new(out: &OutputPaths, budget: Option<rgs_profile::Retention>) -> Option<Retention> {
        let max_bytes = budget?.max_bytes.get();
        let mut overlays = files_in(out.overlays.as_deref());
        overlays.sort();
        // The frame copies (one folder per camera), oldest first by their time.
        let camera_dirs = out
            .frames
            .as_ref()
            .and_then(|d| std::fs::read_dir(d).ok())
            .into_iter()
            .flatten()
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| p.is_dir());
        let mut copies: Vec<(std::time::SystemTime, PathBuf, u64)> = camera_dirs
            .flat_map(|d| files_in(Some(&d)))
            .map(|(p, b)| {
                let t = std::fs::metadata(&p).and_then(|m| m.modified());
                (t.unwrap_or(std::time::UNIX_EPOCH), p, b)
            })
            .collect();
        copies.sort();
        overlays.extend(copies.into_iter().map(|(_, p, b)| (p, b)));
        let overlay_bytes = overlays.iter().map(|(_, b)| b).sum();
        Some(Retention {
            max_bytes,
            overlays: overlays.into(),
            overlay_bytes,
            others: [out.geojson.clone(), out.kml.clone(), out.report.clone()]
                .into_iter()
                .flatten()
                .collect(),
            log: out.decision_log.clone(),
            removed: 0,
            warned: false,
        })
    }

    /// Counts an overlay or a frame copy the run wrote.
    pub fn wrote(&mut self, path: PathBuf) {
        let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        self.overlay_bytes += bytes;
        self.overlays.push_back((path, bytes));
    }

    /// The bytes the run's files take now.
    pub fn used(&self) -> u64 {
        let size = |p: &Path| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
        size(&self.log) + self.others.iter().map(|p| size(p)).sum::<u64>() + self.overlay_bytes
    }

    /// Removes overlays, oldest first, until the files are under the budget; returns the
    /// removed ones' paths (the report no longer links them).
    pub fn enforce(&mut self) -> Vec<PathBuf> {
        let mut used = self.used();
        let mut gone = Vec::new();
        while used > self.max_bytes {
            let Some((path, bytes)) = self.overlays.pop_front() else {
                if !self.warned {
                    self.warned = true;
                    tracing::warn!(
                        used,
                        max_bytes = self.max_bytes,
                        "outputs.retention: no overlay is left to remove and the decision log is never removed: the outputs are over their budget"
                    );
                }
                break;
            };
            match std::fs::remove_file(&path) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => {
                    tracing::warn!(path = %path.display(), error = %e, "outputs.retention: cannot remove an overlay");
                    continue;
                }
            }
            self.overlay_bytes -= bytes;
            used = used.saturating_sub(bytes);
            self.removed += 1;
            gone.push(path);
        }
        gone
    }

    /// Overlays removed so far.
    pub fn removed(&self) -> u64 {
        self.removed
    }
}

/// The files of folder `d` (none when it is not there) and their sizes.
fn files_in(d: Option<&Path>) -> Vec<(PathBuf, u64)> {
    d.and_then(|d| std::fs::read_dir(d).ok())
        .into_iter()
        .flatten()
        .filter_map(Result::ok)
        .filter_map(|e| {
            let md = e.metadata().ok()?;
            md.is_file().then(|| (e.path(), md.len()))
        })
        .collect()
}

/// True when an I/O error says the disk (or the user's quota) is full.
pub fn disk_full(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::StorageFull | std::io::ErrorKind::QuotaExceeded
    )
}
