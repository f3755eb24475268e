//! A synced file read straight from its URI (`rgs eval decisions --log s3://...`,
//! `rgs replay s3://...`): fetched once into a local cache, checked against its survey's
//! manifest when the survey has one.

use crate::SyncError;
use crate::dest::Destination;
use crate::manifest::{MANIFEST_NAME, Manifest};
use crate::upload::{get_bytes, local_err, runtime};
use object_store::ObjectStoreExt;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// True when `arg` names a remote object rather than a local path.
pub fn is_uri(arg: &str) -> bool {
    arg.starts_with("s3://") || arg.starts_with("file://")
}

/// The cache of fetched files: `$RGS_SYNC_CACHE`, else `$XDG_CACHE_HOME/rgs/sync`, else
/// `~/.cache/rgs/sync`.
pub fn cache_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("RGS_SYNC_CACHE").filter(|v| !v.is_empty()) {
        return PathBuf::from(d);
    }
    let base = std::env::var_os("XDG_CACHE_HOME")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
        .unwrap_or_else(std::env::temp_dir);
    base.join("rgs").join("sync")
}

/// Fetches the object `uri` (`s3://BUCKET/KEY`, `file:///PATH`) into `cache` and returns
/// the local copy, named by its sha256 and keeping the object's file name. When the folder
/// above it holds a sync manifest listing it, its sha256 must match.
pub fn fetch(uri: &str, cache: &Path) -> Result<PathBuf, SyncError> {
    let (parent, name) = uri
        .rsplit_once('/')
        .filter(|(p, n)| !n.is_empty() && p.contains("://"))
        .ok_or_else(|| crate::dest::DestinationError::Scheme(uri.to_string()))?;
    let dest = Destination::open(parent)?;
    runtime()?.block_on(async {
        let at = dest.object(name);
        let url = dest.url(&at);
        let bytes = get_bytes(&dest, &at).await?;
        let sha = hex::encode(Sha256::digest(&bytes));
        let manifest_at = dest.object(MANIFEST_NAME);
        if let Ok(r) = dest.store.get(&manifest_at).await
            && let Ok(text) = r.bytes().await
            && let Ok(m) = serde_json::from_slice::<Manifest>(&text)
            && let Some(e) = m.entry(name)
            && e.sha256 != sha
        {
            return Err(SyncError::Manifest {
                url,
                why: format!(
                    "its bytes hash to sha256 {sha}, the survey's manifest says {}",
                    e.sha256
                ),
            });
        }
        let dir = cache.join(&sha);
        std::fs::create_dir_all(&dir).map_err(local_err(&dir))?;
        let local = dir.join(name);
        if !local.is_file() {
            let tmp = dir.join(format!(".{name}.partial"));
            std::fs::write(&tmp, &bytes).map_err(local_err(&tmp))?;
            std::fs::rename(&tmp, &local).map_err(local_err(&local))?;
        }
        Ok(local)
    })
}
