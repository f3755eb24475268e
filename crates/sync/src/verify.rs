//! `--verify`: every object of a synced survey is read back and its sha256 compared with
//! the manifest's; `--prune-verified`: the local copies of exactly the files verified (and
//! unchanged since) are deleted, never the decision log of a survey still open.

use crate::dest::Destination;
use crate::manifest::{MANIFEST_FORMAT, MANIFEST_NAME, Manifest};
use crate::upload::{
    JOURNAL_DIR, digest_file, get_bytes, local_err, log_ended, remote_err, runtime, survey_name,
};
use crate::{DECISION_LOG, SyncError};
use object_store::ObjectStoreExt;
use object_store::path::Path as ObjectPath;
use sha2::{Digest, Sha256};
use std::path::Path;

/// One object that does not match its manifest entry.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Mismatch {
    /// The object's URL.
    pub url: String,
    /// The manifest's sha256.
    pub expected: String,
    /// What the object's bytes hash to; `None`: the object is missing.
    pub found: Option<String>,
}

/// What `verify` found.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize)]
pub struct VerifyReport {
    /// The survey.
    pub survey: String,
    /// The manifest's file paths whose objects match.
    pub verified: Vec<String>,
    /// Assets (profile, model, plugins) whose blobs match.
    pub assets_verified: usize,
    /// What does not match.
    pub mismatches: Vec<Mismatch>,
}

impl VerifyReport {
    /// Every object matched.
    pub fn ok(&self) -> bool {
        self.mismatches.is_empty()
    }
}

/// What `prune` deleted and kept.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize)]
pub struct PruneReport {
    /// The verification it is based on.
    pub verify: VerifyReport,
    /// Local files deleted (relative paths).
    pub deleted: Vec<String>,
    /// Local files kept: changed since they were synced, or not verified.
    pub kept: Vec<String>,
    /// The decision log was kept because the survey is still open.
    pub kept_open_log: bool,
}

async fn read_manifest(dest: &Destination, name: &str) -> Result<Manifest, SyncError> {
    let at = dest.object(&format!("{name}/{MANIFEST_NAME}"));
    let url = dest.url(&at);
    let bytes = get_bytes(dest, &at).await?;
    let m: Manifest = serde_json::from_slice(&bytes).map_err(|e| SyncError::Manifest {
        url: url.clone(),
        why: e.to_string(),
    })?;
    if m.format != MANIFEST_FORMAT {
        return Err(SyncError::Manifest {
            url,
            why: format!("format {} (this runtime reads {MANIFEST_FORMAT})", m.format),
        });
    }
    Ok(m)
}

/// sha256 of an object, `None` when it is missing.
async fn remote_sha(dest: &Destination, at: &ObjectPath) -> Result<Option<String>, SyncError> {
    match dest.store.get(at).await {
        Ok(r) => {
            let bytes = r.bytes().await.map_err(remote_err(dest.url(at)))?;
            Ok(Some(hex::encode(Sha256::digest(&bytes))))
        }
        Err(object_store::Error::NotFound { .. }) => Ok(None),
        Err(e) => Err(remote_err(dest.url(at))(e)),
    }
}

/// Reads back every object of the survey `survey` (a synced survey folder's name, or the
/// folder itself) and compares it with the manifest. With a local folder, a mismatching
/// file is taken off its journal so that the next sync sends it again.
pub fn verify(dest: &Destination, survey: &Path) -> Result<VerifyReport, SyncError> {
    runtime()?.block_on(check(dest, survey))
}

async fn check(dest: &Destination, survey: &Path) -> Result<VerifyReport, SyncError> {
    let name = if survey.is_dir() {
        survey_name(survey)
    } else {
        survey.to_string_lossy().to_string()
    };
    let m = read_manifest(dest, &name).await?;
    let mut rep = VerifyReport {
        survey: name.clone(),
        ..VerifyReport::default()
    };
    for e in &m.files {
        let at = dest.object(&format!("{name}/{}", e.path));
        let found = remote_sha(dest, &at).await?;
        if found.as_deref() == Some(e.sha256.as_str()) {
            rep.verified.push(e.path.clone());
        } else {
            rep.mismatches.push(Mismatch {
                url: dest.url(&at),
                expected: e.sha256.clone(),
                found,
            });
        }
    }
    for a in &m.assets {
        let at = dest.object(&format!("blobs/sha256/{}", a.sha256));
        let found = remote_sha(dest, &at).await?;
        if found.as_deref() == Some(a.sha256.as_str()) {
            rep.assets_verified += 1;
        } else {
            rep.mismatches.push(Mismatch {
                url: dest.url(&at),
                expected: a.sha256.clone(),
                found,
            });
        }
    }
    if survey.is_dir() && !rep.mismatches.is_empty() {
        forget(survey, &rep, &m)?;
    }
    Ok(rep)
}

/// Takes the mismatching files off every journal of the survey (they go up again).
fn forget(survey: &Path, rep: &VerifyReport, m: &Manifest) -> Result<(), SyncError> {
    let bad: Vec<&str> = m
        .files
        .iter()
        .filter(|e| !rep.verified.contains(&e.path))
        .map(|e| e.path.as_str())
        .collect();
    let dir = survey.join(JOURNAL_DIR);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Ok(());
    };
    for j in entries.flatten() {
        let path = j.path();
        let text = std::fs::read_to_string(&path).map_err(local_err(&path))?;
        let kept: String = text
            .lines()
            .filter(|l| {
                serde_json::from_str::<crate::Entry>(l)
                    .map(|e| !bad.contains(&e.path.as_str()))
                    .unwrap_or(false)
            })
            .map(|l| format!("{l}\n"))
            .collect();
        std::fs::write(&path, kept).map_err(local_err(&path))?;
    }
    Ok(())
}

/// Verifies the survey folder's sync, then deletes the local copy of each file verified
/// remote and unchanged since; the decision log (and its end marker) only when the survey
/// has ended and no run holds it.
pub fn prune(dest: &Destination, survey: &Path) -> Result<PruneReport, SyncError> {
    let verify = verify(dest, survey)?;
    let log = survey.join(DECISION_LOG);
    let open = !log_ended(survey) || rgs_log::LogLock::acquire(&log).is_err();
    let mut rep = PruneReport {
        kept_open_log: false,
        ..PruneReport::default()
    };
    let m = runtime()?.block_on(read_manifest(dest, &verify.survey))?;
    for e in &m.files {
        let local = survey.join(&e.path);
        let is_log = e.path == DECISION_LOG || e.path == format!("{DECISION_LOG}.end");
        if is_log && open {
            rep.kept_open_log = true;
            rep.kept.push(e.path.clone());
            continue;
        }
        let same = local.is_file()
            && digest_file(&local).is_ok_and(|(sha, n)| sha == e.sha256 && n == e.bytes);
        if verify.verified.contains(&e.path) && same {
            std::fs::remove_file(&local).map_err(local_err(&local))?;
            rep.deleted.push(e.path.clone());
        } else if local.exists() {
            rep.kept.push(e.path.clone());
        }
    }
    if !open {
        // The lock file taken to see that no run holds the log.
        let _ = std::fs::remove_file(rgs_log::lock::lock_path(&log));
    }
    rep.verify = verify;
    Ok(rep)
}
