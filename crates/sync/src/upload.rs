//! Sending a survey: what is already remote is skipped, the rest goes up (a large file in
//! parts), at most at the bandwidth cap, the manifest last.
//!
//! What was sent is journalled in the survey folder (`.rgs-sync/<destination>.jsonl`, one
//! synced line per object): a re-run, after an interruption or with new frame sets, sends
//! only the files the journal does not have with the same sha256, or that the remote
//! listing lacks or has at another size. A file cut mid-upload is not in the journal and
//! goes up again whole; a multipart upload cut before its completion leaves no object.

use crate::dest::Destination;
use crate::manifest::{Asset, Entry, MANIFEST_FORMAT, MANIFEST_NAME, Manifest};
use crate::{DECISION_LOG, SyncError};
use futures_util::StreamExt;
use object_store::path::Path as ObjectPath;
use object_store::{ObjectStoreExt, PutPayload};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Files at least this large go up in parts of this size.
pub const PART_BYTES: usize = 8 << 20;

/// The folder in a survey where the journals are kept (never uploaded).
pub const JOURNAL_DIR: &str = ".rgs-sync";

/// What to send and how.
#[derive(Debug, Clone, Default)]
pub struct SyncOptions {
    /// The survey folder (its decision log is `decisions.jsonl`).
    pub survey: PathBuf,
    /// What produced it (the profile, the model and plugins as they were verified), stored
    /// by sha256 under `blobs/sha256/`.
    pub assets: Vec<AssetBytes>,
    /// Bandwidth cap, bytes per second.
    pub max_bytes_per_s: Option<u64>,
    /// A progress line on stderr about every second.
    pub progress: bool,
}

/// One of what produced a survey, with its bytes.
#[derive(Debug, Clone)]
pub struct AssetBytes {
    /// `profile`, `model`, `plugin:primary`, `plugin:NAME`.
    pub role: String,
    /// Its local file name.
    pub name: String,
    /// Its bytes, as verified.
    pub bytes: Arc<[u8]>,
}

/// What a sync did.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize)]
pub struct SyncReport {
    /// The survey's name (its prefix at the destination).
    pub survey: String,
    /// Files in the survey folder.
    pub files: usize,
    /// Files sent by this run.
    pub sent: usize,
    /// Files already remote and equal.
    pub skipped: usize,
    /// Assets (profile, model, plugins) sent by this run.
    pub assets_sent: usize,
    /// Bytes sent by this run.
    pub bytes_sent: u64,
    /// The manifest's URL.
    pub manifest: String,
}

/// A local file and its digest.
#[derive(Debug, Clone)]
pub(crate) struct Local {
    pub(crate) rel: String,
    pub(crate) path: PathBuf,
    pub(crate) entry: Entry,
}

pub(crate) fn local_err(path: &Path) -> impl Fn(std::io::Error) -> SyncError + '_ {
    move |source| SyncError::Local {
        path: path.to_path_buf(),
        source,
    }
}

pub(crate) fn remote_err(url: String) -> impl Fn(object_store::Error) -> SyncError {
    move |source| SyncError::Remote {
        url: url.clone(),
        source,
    }
}

/// sha256 and size of a file, streamed.
pub(crate) fn digest_file(path: &Path) -> Result<(String, u64), SyncError> {
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(local_err(path))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    let mut n = 0u64;
    loop {
        let k = f.read(&mut buf).map_err(local_err(path))?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
        n += k as u64;
    }
    Ok((hex::encode(h.finalize()), n))
}

/// The survey's files (regular files only, `/`-separated relative paths, sorted), without
/// the journals and the log's lock file.
pub(crate) fn survey_files(dir: &Path) -> Result<Vec<Local>, SyncError> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).map_err(local_err(&d))? {
            let e = e.map_err(local_err(&d))?;
            let path = e.path();
            let ft = e.file_type().map_err(local_err(&path))?;
            let rel = path
                .strip_prefix(dir)
                .unwrap_or(&path)
                .to_string_lossy()
                .replace('\\', "/");
            if rel == JOURNAL_DIR || rel.ends_with(".lock") || rel.ends_with(".partial") {
                continue;
            }
            if ft.is_dir() {
                stack.push(path);
            } else if ft.is_file() {
                let (sha256, bytes) = digest_file(&path)?;
                out.push(Local {
                    entry: Entry {
                        path: rel.clone(),
                        bytes,
                        sha256,
                    },
                    rel,
                    path,
                });
            }
        }
    }
    out.sort_by(|a, b| a.rel.cmp(&b.rel));
    Ok(out)
}

/// Whether the survey's run ended on its own (its log's end marker agrees with the log).
pub(crate) fn log_ended(survey: &Path) -> bool {
    let log = survey.join(DECISION_LOG);
    let records = rgs_log::read_log(&log)
        .map(|c| c.records.len() as u64)
        .unwrap_or(0);
    rgs_log::RunEnd::read(&log, records).is_some()
}

/// The survey's name: its folder's.
pub(crate) fn survey_name(survey: &Path) -> String {
    std::fs::canonicalize(survey)
        .ok()
        .and_then(|p| p.file_name().map(|n| n.to_string_lossy().to_string()))
        .unwrap_or_else(|| "survey".to_string())
}

/// The journal of what was sent to `dest` from this survey.
struct Journal {
    path: PathBuf,
    sent: BTreeMap<String, Entry>,
}

impl Journal {
    fn open(survey: &Path, dest: &Destination) -> Journal {
        let key = hex::encode(&Sha256::digest(dest.url(&dest.prefix).as_bytes())[..8]);
        let path = survey.join(JOURNAL_DIR).join(format!("{key}.jsonl"));
        let sent = std::fs::read_to_string(&path)
            .unwrap_or_default()
            .lines()
            .filter_map(|l| serde_json::from_str::<Entry>(l).ok())
            .map(|e| (e.path.clone(), e))
            .collect();
        Journal { path, sent }
    }

    fn done(&mut self, e: &Entry) -> Result<(), SyncError> {
        if let Some(d) = self.path.parent() {
            std::fs::create_dir_all(d).map_err(local_err(d))?;
        }
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.path)
            .map_err(local_err(&self.path))?;
        let mut line = serde_json::to_vec(e).unwrap_or_default();
        line.push(b'\n');
        f.write_all(&line)
            .and_then(|()| f.sync_data())
            .map_err(local_err(&self.path))?;
        self.sent.insert(e.path.clone(), e.clone());
        Ok(())
    }
}

/// Paces the bytes sent to the cap, and says how it goes.
struct Pace {
    cap: Option<u64>,
    started: Instant,
    sent: u64,
    total: u64,
    progress: bool,
    said: Instant,
}

impl Pace {
    async fn sent(&mut self, n: u64) {
        self.sent += n;
        if let Some(cap) = self.cap.filter(|c| *c > 0) {
            let due = Duration::from_secs_f64(self.sent as f64 / cap as f64);
            let now = self.started.elapsed();
            if due > now {
                tokio::time::sleep(due - now).await;
            }
        }
        if self.progress && self.said.elapsed() >= Duration::from_secs(1) {
            self.said = Instant::now();
            let secs = self.started.elapsed().as_secs_f64().max(1e-3);
            eprintln!(
                "rgs sync: {} of {} bytes sent, {:.0} bytes/s",
                self.sent,
                self.total,
                self.sent as f64 / secs
            );
        }
    }
}

impl Pace {
    /// The last progress line: all sent, and the mean rate.
    fn finish(&self) {
        if self.progress {
            let secs = self.started.elapsed().as_secs_f64().max(1e-3);
            eprintln!(
                "rgs sync: {} bytes sent in {secs:.1} s, {:.0} bytes/s",
                self.sent,
                self.sent as f64 / secs
            );
        }
    }
}

/// Pieces of at most this many bytes are paced one by one under a cap.
const PACE_CHUNK: usize = 64 << 10;

async fn put(
    dest: &Destination,
    at: &ObjectPath,
    bytes: Vec<u8>,
    pace: &mut Pace,
) -> Result<(), SyncError> {
    let url = dest.url(at);
    if bytes.len() < PART_BYTES && pace.cap.is_none() {
        let n = bytes.len() as u64;
        dest.store
            .put(at, PutPayload::from(bytes))
            .await
            .map_err(remote_err(url))?;
        pace.sent(n).await;
        return Ok(());
    }
    if bytes.len() < PART_BYTES {
        // Under a cap: paced before the one request that carries it.
        for c in bytes.chunks(PACE_CHUNK) {
            pace.sent(c.len() as u64).await;
        }
        dest.store
            .put(at, PutPayload::from(bytes))
            .await
            .map_err(remote_err(url))?;
        return Ok(());
    }
    let mut up = dest
        .store
        .put_multipart(at)
        .await
        .map_err(remote_err(url.clone()))?;
    for part in bytes.chunks(PART_BYTES) {
        let r = up.put_part(PutPayload::from(part.to_vec())).await;
        if let Err(e) = r {
            let _ = up.abort().await;
            return Err(remote_err(url)(e));
        }
        pace.sent(part.len() as u64).await;
    }
    up.complete().await.map_err(remote_err(url))?;
    Ok(())
}

/// The sizes of the objects under `prefix`, by path relative to it.
pub(crate) async fn listing(
    dest: &Destination,
    prefix: &ObjectPath,
) -> Result<BTreeMap<String, u64>, SyncError> {
    let mut out = BTreeMap::new();
    let mut s = dest.store.list(Some(prefix));
    let base = format!("{prefix}/");
    while let Some(m) = s.next().await {
        let m = m.map_err(remote_err(dest.url(prefix)))?;
        let full = m.location.to_string();
        let rel = full.strip_prefix(&base).unwrap_or(&full).to_string();
        out.insert(rel, m.size);
    }
    Ok(out)
}

/// The bytes of the object `at`.
pub(crate) async fn get_bytes(
    dest: &Destination,
    at: &ObjectPath,
) -> Result<bytes::Bytes, SyncError> {
    let url = dest.url(at);
    dest.store
        .get(at)
        .await
        .map_err(remote_err(url.clone()))?
        .bytes()
        .await
        .map_err(remote_err(url))
}

pub(crate) fn runtime() -> Result<tokio::runtime::Runtime, SyncError> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(SyncError::Runtime)
}

/// Sends the survey and its assets to `dest`, the manifest last.
pub fn sync(dest: &Destination, opts: &SyncOptions) -> Result<SyncReport, SyncError> {
    if !opts.survey.join(DECISION_LOG).is_file() {
        return Err(SyncError::NotASurvey(opts.survey.clone()));
    }
    runtime()?.block_on(send(dest, opts))
}

async fn send(dest: &Destination, opts: &SyncOptions) -> Result<SyncReport, SyncError> {
    let name = survey_name(&opts.survey);
    let survey_prefix = dest.object(&name);
    let ended = log_ended(&opts.survey);
    let files = survey_files(&opts.survey)?;
    let mut journal = Journal::open(&opts.survey, dest);
    let remote = listing(dest, &survey_prefix).await?;
    let blobs_prefix = dest.object("blobs/sha256");
    let remote_blobs = listing(dest, &blobs_prefix).await?;
    let total: u64 = files.iter().map(|f| f.entry.bytes).sum::<u64>()
        + opts
            .assets
            .iter()
            .map(|a| a.bytes.len() as u64)
            .sum::<u64>();
    let mut pace = Pace {
        cap: opts.max_bytes_per_s,
        started: Instant::now(),
        sent: 0,
        total,
        progress: opts.progress,
        said: Instant::now(),
    };
    let mut report = SyncReport {
        survey: name.clone(),
        files: files.len(),
        ..SyncReport::default()
    };
    for f in &files {
        let same = journal.sent.get(&f.rel) == Some(&f.entry)
            && remote.get(&f.rel) == Some(&f.entry.bytes);
        if same {
            report.skipped += 1;
            continue;
        }
        let bytes = std::fs::read(&f.path).map_err(local_err(&f.path))?;
        // The file may have grown since it was hashed (an open survey's log): what is
        // sent is what is recorded.
        let entry = Entry {
            path: f.rel.clone(),
            bytes: bytes.len() as u64,
            sha256: hex::encode(Sha256::digest(&bytes)),
        };
        let n = entry.bytes;
        put(
            dest,
            &dest.object(&format!("{name}/{}", f.rel)),
            bytes,
            &mut pace,
        )
        .await?;
        journal.done(&entry)?;
        report.sent += 1;
        report.bytes_sent += n;
    }
    let mut assets = Vec::new();
    for AssetBytes {
        role,
        name: asset_name,
        bytes,
    } in &opts.assets
    {
        let sha256 = hex::encode(Sha256::digest(bytes));
        let n = bytes.len() as u64;
        if remote_blobs.get(&sha256) != Some(&n) {
            put(
                dest,
                &blobs_prefix.clone().join(sha256.as_str()),
                bytes.to_vec(),
                &mut pace,
            )
            .await?;
            report.assets_sent += 1;
            report.bytes_sent += n;
        }
        assets.push(Asset {
            role: role.clone(),
            name: asset_name.clone(),
            bytes: n,
            sha256,
        });
    }
    let manifest = Manifest {
        format: MANIFEST_FORMAT,
        survey: name.clone(),
        written_at_ms: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_millis() as u64)
            .unwrap_or(0),
        log_ended: ended,
        files: files
            .iter()
            .map(|f| {
                journal
                    .sent
                    .get(&f.rel)
                    .cloned()
                    .unwrap_or_else(|| f.entry.clone())
            })
            .collect(),
        assets,
    };
    pace.finish();
    let at = dest.object(&format!("{name}/{MANIFEST_NAME}"));
    let text = serde_json::to_vec_pretty(&manifest).unwrap_or_default();
    dest.store
        .put(&at, PutPayload::from(text))
        .await
        .map_err(remote_err(dest.url(&at)))?;
    report.manifest = dest.url(&at);
    Ok(report)
}
