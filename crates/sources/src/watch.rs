//! A watched folder (live mode): frames taken as the camera writes them, on the OS's file
//! events through `notify` (debounced), or by polling where those cannot be had. What is
//! accepted and refused is the same as for a folder ([`rgs_frames::files`]).

use notify_debouncer_full::notify;
use rgs_frames::files::{FolderOptions, file_frame, is_image, warn_skipped};
use rgs_frames::{Frame, SourceError};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The environment variable that makes every [`Watch`] poll its folder (`1`, `true` or
/// `yes`) instead of taking the OS's file events.
pub const WATCH_POLL_ENV: &str = "RGS_WATCH_POLL";

/// How a [`Watch`] learns what changes in its folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WatchBackend {
    /// The OS's file events (inotify on Linux), through `notify`.
    Events,
    /// `notify`'s `PollWatcher`: the folder is looked at every 100 ms. The fallback when
    /// file events cannot be had, or when asked for ([`Watch::polling`], [`WATCH_POLL_ENV`]).
    Polling,
}

/// How often the polling backend looks at the folder.
const POLL: Duration = Duration::from_millis(100);
/// The debouncer's delay: events of one path within it are delivered together.
const DEBOUNCE: Duration = Duration::from_millis(50);
/// A file found by listing the folder (at the start, after lost events) is complete once no
/// event for it came for this long (file events: its writer would have been heard).
const SETTLE_EVENTS: Duration = Duration::from_millis(200);
/// Polling: a file is complete once its size and modification time stayed the same for this
/// long (two polls and the debouncer's delay).
const SETTLE_POLL: Duration = Duration::from_millis(250);
/// File events: a file written to but never closed after writing (a hard link, a writer
/// that died without its close being seen) is taken after this long without an event.
const STALE: Duration = Duration::from_secs(3);
/// The longest wait between looks at `STOP`.
const WAKE: Duration = Duration::from_millis(250);

type EventsDebouncer =
    notify_debouncer_full::Debouncer<notify::RecommendedWatcher, notify_debouncer_full::NoCache>;
type PollDebouncer =
    notify_debouncer_full::Debouncer<notify::PollWatcher, notify_debouncer_full::NoCache>;
type Events = std::sync::mpsc::Receiver<notify_debouncer_full::DebounceEventResult>;
type EventSender = std::sync::mpsc::Sender<notify_debouncer_full::DebounceEventResult>;

/// The running watcher, kept alive while the watch is (dropping it stops it).
#[allow(dead_code)]
enum Watcher {
    Events(EventsDebouncer),
    Polling(PollDebouncer),
}

impl Watcher {
    fn backend(&self) -> WatchBackend {
        match self {
            Watcher::Events(_) => WatchBackend::Events,
            Watcher::Polling(_) => WatchBackend::Polling,
        }
    }
}

/// Watches `dir` for file events: created, written, closed after writing, renamed, removed.
fn events_watcher(dir: &Path, tx: EventSender) -> notify::Result<Watcher> {
    let config =
        notify_debouncer_full::Config::default()
            .with_timeout(DEBOUNCE)
            .with_notify_config(notify::Config::default().with_event_kinds(
                notify::EventKindMask::CORE | notify::EventKindMask::ACCESS_CLOSE,
            ));
    let mut d = notify_debouncer_full::new_debouncer_opt::<_, notify::RecommendedWatcher, _>(
        config,
        tx,
        notify_debouncer_full::NoCache,
    )?;
    d.watch(dir, notify::RecursiveMode::NonRecursive)?;
    Ok(Watcher::Events(d))
}

/// Polls `dir` (`lstat` only: links are not followed, no file is opened).
fn poll_watcher(dir: &Path, tx: EventSender) -> notify::Result<Watcher> {
    let config = notify_debouncer_full::Config::default()
        .with_timeout(DEBOUNCE)
        .with_notify_config(
            notify::Config::default()
                .with_poll_interval(POLL)
                .with_compare_contents(false)
                .with_follow_symlinks(false)
                .with_event_kinds(notify::EventKindMask::CORE),
        );
    let mut d = notify_debouncer_full::new_debouncer_opt::<_, notify::PollWatcher, _>(
        config,
        tx,
        notify_debouncer_full::NoCache,
    )?;
    d.watch(dir, notify::RecursiveMode::NonRecursive)?;
    Ok(Watcher::Polling(d))
}

/// File events unless `poll`; polling when they cannot be had (`events` fails).
fn start_watcher(
    camera: &str,
    dir: &Path,
    poll: bool,
    tx: EventSender,
    events: impl FnOnce(&Path, EventSender) -> notify::Result<Watcher>,
) -> notify::Result<Watcher> {
    if !poll {
        match events(dir, tx.clone()) {
            Ok(w) => return Ok(w),
            Err(e) => tracing::warn!(
                camera,
                dir = %dir.display(),
                error = %e,
                "cannot watch the folder for file events; polling it every 100 ms instead"
            ),
        }
    }
    poll_watcher(dir, tx)
}

/// Where a new entry is in becoming a complete frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// Written to (file events): complete when closed after writing.
    Writing { last: Instant },
    /// Complete once nothing was heard of it for the settle time after `since`.
    Settling { since: Instant },
    /// Closed after writing, or moved into the folder: complete.
    Complete,
}

struct Running {
    watcher: Watcher,
    events: Events,
    /// The folder as given, absolute and resolved: the parents that event paths may have.
    roots: Vec<PathBuf>,
}

/// A folder that a camera writes frames into while the run goes on.
///
/// The folder is watched with `notify` (inotify on Linux, through `notify-debouncer-full`),
/// and polled with notify's `PollWatcher` where file events cannot be had or when asked for
/// ([`Watch::polling`], or `RGS_WATCH_POLL=1` in the environment: [`WATCH_POLL_ENV`]).
///
/// A new regular file is taken once it is complete: with file events, when it is closed
/// after writing or moved into the folder (a file written to but not closed is taken after
/// 3 s without an event); when polling, once its size and modification time stayed the same
/// for 250 ms. Files already in the folder when the watch starts, or found by listing it
/// again after events were lost, are taken once nothing was heard of them for 200 ms
/// (250 ms when polling). An empty file is not taken (until it is written). Any other new
/// entry with a frame extension (a link, a directory, a FIFO, ...) is taken at once, and is
/// refused unless it is a link that [`Symlinks::WithinFolder`] lets through; such entries
/// come before complete files, and entries that are ready together come in name order.
/// Entries without a frame extension are named once in a warning. Each name is taken once.
///
/// The watch ends when no new frame arrived for `idle`, or when a file named `STOP` is in
/// the folder and no entry that can still be taken is waiting.
pub struct Watch {
    camera: String,
    dir: PathBuf,
    idle: Duration,
    opts: FolderOptions,
    poll: bool,
    running: Option<Running>,
    seen: BTreeSet<PathBuf>,
    pending: BTreeMap<PathBuf, Phase>,
    last_new: Instant,
}

impl std::fmt::Debug for Watch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Watch")
            .field("camera", &self.camera)
            .field("dir", &self.dir)
            .field("idle", &self.idle)
            .field("opts", &self.opts)
            .field("backend", &self.backend())
            .field("pending", &self.pending.len())
            .finish_non_exhaustive()
    }
}

impl Watch {
    /// Watches `dir`; ends after `idle` without a new frame. Polls when the environment
    /// says so ([`WATCH_POLL_ENV`]). The watcher starts here, so that what is written from
    /// now on is heard of; a folder that cannot be watched yet is tried again (and its
    /// error returned) by [`Watch::next_frame`].
    pub fn new(camera: &str, dir: &Path, idle: Duration, opts: FolderOptions) -> Watch {
        let poll = std::env::var(WATCH_POLL_ENV)
            .is_ok_and(|v| matches!(v.trim().to_ascii_lowercase().as_str(), "1" | "true" | "yes"));
        let mut w = Watch::unstarted(camera, dir, idle, opts);
        w.poll = poll;
        // An error is returned by the first `next_frame`, which tries again.
        let _ = w.start(events_watcher);
        w
    }

    fn unstarted(camera: &str, dir: &Path, idle: Duration, opts: FolderOptions) -> Watch {
        Watch {
            camera: camera.to_string(),
            dir: dir.to_path_buf(),
            idle,
            opts,
            poll: false,
            running: None,
            seen: BTreeSet::new(),
            pending: BTreeMap::new(),
            last_new: Instant::now(),
        }
    }

    /// Polls the folder (notify's `PollWatcher`) instead of taking file events.
    pub fn polling(mut self) -> Watch {
        self.poll = true;
        if self.backend() == Some(WatchBackend::Events) {
            self.running = None;
            let _ = self.start(events_watcher);
        }
        self
    }

    /// How the watch learns of changes: `None` until it has started.
    pub fn backend(&self) -> Option<WatchBackend> {
        self.running.as_ref().map(|r| r.watcher.backend())
    }

    fn io(&self, source: std::io::Error) -> SourceError {
        SourceError::Io {
            path: self.dir.clone(),
            source,
        }
    }

    /// Starts the watcher, then lists what is already there.
    fn start(
        &mut self,
        events: impl FnOnce(&Path, EventSender) -> notify::Result<Watcher>,
    ) -> Result<(), SourceError> {
        // A folder that is not there says so as listing it does.
        std::fs::read_dir(&self.dir).map_err(|e| self.io(e))?;
        let (tx, rx) = std::sync::mpsc::channel();
        let watcher =
            start_watcher(&self.camera, &self.dir, self.poll, tx, events).map_err(|e| {
                match e.kind {
                    notify::ErrorKind::Io(source) => self.io(source),
                    _ => self.io(std::io::Error::other(e.to_string())),
                }
            })?;
        let mut roots = vec![self.dir.clone()];
        roots.extend(std::path::absolute(&self.dir).ok());
        roots.extend(std::fs::canonicalize(&self.dir).ok());
        roots.dedup();
        self.running = Some(Running {
            watcher,
            events: rx,
            roots,
        });
        self.list(Instant::now())
    }

    /// Lists the folder: every entry not heard of yet waits to settle; a file heard of as
    /// being written settles again (its close may have been lost).
    fn list(&mut self, now: Instant) -> Result<(), SourceError> {
        let rd = std::fs::read_dir(&self.dir).map_err(|e| self.io(e))?;
        for e in rd.flatten() {
            let p = e.path();
            if self.admit(&p) {
                let phase = self
                    .pending
                    .entry(p)
                    .or_insert(Phase::Settling { since: now });
                if let Phase::Writing { .. } = phase {
                    *phase = Phase::Settling { since: now };
                }
            }
        }
        Ok(())
    }

    /// Whether `p` (an entry of the folder) may become a frame: not taken yet, not `STOP`,
    /// with a frame extension (an entry without one is named in a warning, once).
    fn admit(&mut self, p: &Path) -> bool {
        if self.seen.contains(p) || p.file_name().is_some_and(|n| n == "STOP") {
            return false;
        }
        if !is_image(p) {
            warn_skipped(&self.camera, p);
            self.seen.insert(p.to_path_buf());
            return false;
        }
        true
    }

    /// The folder's entry that an event path names (`None`: the folder itself, or not in it).
    fn entry(&self, p: &Path) -> Option<PathBuf> {
        let running = self.running.as_ref()?;
        let name = p.file_name()?;
        let parent = p.parent()?;
        running
            .roots
            .iter()
            .any(|r| r == parent)
            .then(|| self.dir.join(name))
    }

    /// Takes in one debounced event.
    fn apply(&mut self, ev: notify_debouncer_full::DebouncedEvent) -> Result<(), SourceError> {
        use notify::EventKind;
        use notify::event::{AccessKind, AccessMode, ModifyKind, RenameMode};
        if ev.event.need_rescan() {
            return self.list(Instant::now());
        }
        let polling = self.backend() == Some(WatchBackend::Polling);
        let time = ev.time;
        let paths: Vec<PathBuf> = ev
            .event
            .paths
            .iter()
            .filter_map(|p| self.entry(p))
            .collect();
        if paths.is_empty() {
            // The folder itself: gone, moved or changed.
            if !self.dir.is_dir() {
                return Err(self.io(std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    "the watched folder is gone",
                )));
            }
            return Ok(());
        }
        let written = if polling {
            Phase::Settling { since: time }
        } else {
            Phase::Writing { last: time }
        };
        match ev.event.kind {
            EventKind::Any
            | EventKind::Create(_)
            | EventKind::Modify(ModifyKind::Data(_) | ModifyKind::Any) => {
                for p in paths {
                    self.mark(p, written);
                }
            }
            EventKind::Modify(ModifyKind::Metadata(_) | ModifyKind::Other) => {
                for p in paths {
                    if polling {
                        // A new modification time: written.
                        self.mark(p, written);
                    } else if self.admit(&p) {
                        self.pending
                            .entry(p)
                            .or_insert(Phase::Settling { since: time });
                    }
                }
            }
            EventKind::Access(AccessKind::Close(AccessMode::Write)) => {
                for p in paths {
                    self.mark(p, Phase::Complete);
                }
            }
            EventKind::Modify(ModifyKind::Name(mode)) => {
                let (gone, arrived) = match mode {
                    RenameMode::Both => (paths.first().cloned(), paths.last().cloned()),
                    RenameMode::From => (paths.first().cloned(), None),
                    RenameMode::To => (None, paths.first().cloned()),
                    _ => match paths.first() {
                        Some(p) if std::fs::symlink_metadata(p).is_ok() => (None, Some(p.clone())),
                        p => (p.cloned(), None),
                    },
                };
                if let Some(p) = gone {
                    self.pending.remove(&p);
                }
                if let Some(p) = arrived {
                    // Moved in whole.
                    self.mark(p, Phase::Complete);
                }
            }
            EventKind::Remove(_) => {
                for p in paths {
                    self.pending.remove(&p);
                }
            }
            EventKind::Access(_) | EventKind::Other => {}
        }
        Ok(())
    }

    /// Records what was heard of `p`.
    fn mark(&mut self, p: PathBuf, phase: Phase) {
        if self.admit(&p) {
            let entry = self.pending.entry(p).or_insert(phase);
            *entry = match (*entry, phase) {
                (Phase::Settling { since: a }, Phase::Settling { since: b }) => {
                    Phase::Settling { since: a.max(b) }
                }
                _ => phase,
            };
        }
    }

    /// When a waiting regular file counts as complete.
    fn complete_at(&self, phase: Phase) -> Option<Instant> {
        let settle = match self.backend() {
            Some(WatchBackend::Polling) => SETTLE_POLL,
            _ => SETTLE_EVENTS,
        };
        match phase {
            Phase::Complete => None,
            Phase::Settling { since } => Some(since + settle),
            Phase::Writing { last } => Some(last + STALE),
        }
    }

    /// The next entry to take: an entry that is not a regular file at once, else the first
    /// complete non-empty file, by name. Entries that are gone are dropped. Also says whether
    /// an entry that can still be taken is waiting, and when the next one will be complete.
    fn ready(&mut self, now: Instant) -> (Option<PathBuf>, bool, Option<Instant>) {
        let mut gone = Vec::new();
        let mut file = None;
        let mut waiting = false;
        let mut next: Option<Instant> = None;
        let mut at_once = None;
        for (p, phase) in &self.pending {
            let md = match std::fs::symlink_metadata(p) {
                Ok(md) => md,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                    gone.push(p.clone());
                    continue;
                }
                // Refused as unreadable when taken.
                Err(_) => {
                    at_once = Some(p.clone());
                    break;
                }
            };
            if !md.file_type().is_file() {
                at_once = Some(p.clone());
                break;
            }
            if md.len() == 0 {
                continue;
            }
            waiting = true;
            match self.complete_at(*phase) {
                Some(at) if at > now => next = Some(next.map_or(at, |n| n.min(at))),
                _ => {
                    if file.is_none() {
                        file = Some(p.clone());
                    }
                }
            }
        }
        for p in gone {
            self.pending.remove(&p);
        }
        (at_once.or(file), waiting, next)
    }

    /// The next complete frame (or refused entry), waiting for it; `None` when the watch
    /// has ended.
    pub fn next_frame(&mut self) -> Result<Option<Frame>, SourceError> {
        self.next_frame_with(events_watcher)
    }

    fn next_frame_with(
        &mut self,
        events: impl FnOnce(&Path, EventSender) -> notify::Result<Watcher>,
    ) -> Result<Option<Frame>, SourceError> {
        if self.running.is_none() {
            self.start(events)?;
        }
        loop {
            // Everything heard so far.
            loop {
                let batch = match self.running.as_ref().map(|r| r.events.try_recv()) {
                    Some(Ok(batch)) => batch,
                    Some(Err(std::sync::mpsc::TryRecvError::Empty)) | None => break,
                    Some(Err(std::sync::mpsc::TryRecvError::Disconnected)) => {
                        self.running = None;
                        return Err(self.io(std::io::Error::other("the folder watch stopped")));
                    }
                };
                self.take_in(batch)?;
            }
            let now = Instant::now();
            let (ready, waiting, next) = self.ready(now);
            if let Some(p) = ready {
                self.pending.remove(&p);
                self.seen.insert(p.clone());
                self.last_new = now;
                return Ok(Some(file_frame(&self.camera, p, &self.dir, &self.opts)));
            }
            if !waiting && self.dir.join("STOP").exists() {
                return Ok(None);
            }
            let idle_end = self.last_new + self.idle;
            if now >= idle_end {
                return Ok(None);
            }
            let until = next.map_or(idle_end, |n| n.min(idle_end)).min(now + WAKE);
            let wait = until
                .saturating_duration_since(now)
                .max(Duration::from_millis(1));
            let got = match self.running.as_ref() {
                Some(r) => r.events.recv_timeout(wait),
                None => return Ok(None),
            };
            match got {
                Ok(batch) => self.take_in(batch)?,
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    self.running = None;
                    return Err(self.io(std::io::Error::other("the folder watch stopped")));
                }
            }
        }
    }

    /// Takes in one batch from the debouncer: its events, or its errors (after which the
    /// folder is listed again, as events may have been lost).
    fn take_in(
        &mut self,
        batch: notify_debouncer_full::DebounceEventResult,
    ) -> Result<(), SourceError> {
        match batch {
            Ok(events) => {
                for ev in events {
                    self.apply(ev)?;
                }
                Ok(())
            }
            Err(errors) => {
                for e in &errors {
                    tracing::warn!(camera = %self.camera, dir = %self.dir.display(), error = %e, "folder watch error; listing the folder again");
                }
                self.list(Instant::now())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_events_that_cannot_be_had_fall_back_to_polling() {
        let dir = tempfile::tempdir().expect("tempdir");
        std::fs::write(dir.path().join("a.jpg"), [0xFF, 0xD8, 0xFF, 0xD9]).expect("write");
        let mut w = Watch::unstarted(
            "down",
            dir.path(),
            Duration::from_millis(600),
            FolderOptions::new(1 << 20),
        );
        let no_inotify = |_: &Path, _: EventSender| -> notify::Result<Watcher> {
            Err(notify::Error::generic("inotify instance limit reached"))
        };
        let f = w
            .next_frame_with(no_inotify)
            .expect("watch")
            .expect("the frame already there");
        assert_eq!(w.backend(), Some(WatchBackend::Polling));
        assert!(f.source.ends_with("a.jpg"), "{f:?}");
        // ... and a frame written afterwards, seen by polling
        let d = dir.path().to_path_buf();
        let writer = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(150));
            std::fs::write(d.join("b.jpg"), [0xFF, 0xD8, 1, 0xFF, 0xD9]).expect("write");
        });
        let f = w.next_frame().expect("watch").expect("the new frame");
        assert!(f.source.ends_with("b.jpg"), "{f:?}");
        writer.join().expect("writer");
        assert_eq!(w.next_frame().expect("watch"), None, "idle end");
    }
}
