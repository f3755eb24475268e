//! The content-addressed plugin cache: one folder per manifest digest,
//! `ROOT/sha256/HEX/` with `manifest.json` (the manifest's bytes), `plugin.wasm` (its one
//! layer) and, once fetched, `signatures.json` (the cosign signatures found for it). An entry
//! is written whole (into a temporary folder, then renamed) and checked on every read: the
//! manifest against its folder's digest, the plugin against the manifest's layer digest.
//! What a cache holds is thus exactly what was pinned, wherever it came from (a pull, a copy
//! from another machine).

use crate::client::wasm_layer;
use crate::cosign::{self, SignatureLayer};
use crate::error::RegistryError;
use crate::reference::Reference;
use std::path::{Path, PathBuf};

/// `RGS_PLUGIN_CACHE`, the variable that names the cache's folder.
pub const CACHE_VAR: &str = "RGS_PLUGIN_CACHE";

/// A plugin read from the cache and checked.
#[derive(Debug, Clone)]
pub struct CachedPlugin {
    /// `plugin.wasm` of the entry.
    pub path: PathBuf,
    /// Its bytes (what was hashed).
    pub bytes: Vec<u8>,
    /// Their sha256, lowercase hex (the layer's digest).
    pub sha256: String,
    /// The manifest's bytes.
    pub manifest: Vec<u8>,
}

/// The cache's folder.
#[derive(Debug, Clone)]
pub struct Cache {
    root: PathBuf,
}

impl Cache {
    /// A cache in `root`.
    pub fn new(root: impl Into<PathBuf>) -> Cache {
        Cache { root: root.into() }
    }

    /// `$RGS_PLUGIN_CACHE`, else `$XDG_CACHE_HOME/rgs/plugins`, else
    /// `$HOME/.cache/rgs/plugins`.
    pub fn default_root() -> PathBuf {
        let env = |k: &str| {
            std::env::var_os(k)
                .filter(|v| !v.is_empty())
                .map(PathBuf::from)
        };
        if let Some(p) = env(CACHE_VAR) {
            return p;
        }
        let base = env("XDG_CACHE_HOME")
            .or_else(|| env("HOME").map(|h| h.join(".cache")))
            .unwrap_or_else(|| PathBuf::from(".cache"));
        base.join("rgs").join("plugins")
    }

    /// The folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    fn entry(&self, digest: &str) -> PathBuf {
        let hex = digest.strip_prefix("sha256:").unwrap_or(digest);
        self.root.join("sha256").join(hex)
    }

    /// The plugin of manifest `digest`, checked; `None` when the cache does not hold it.
    pub fn get(
        &self,
        reference: &Reference,
        digest: &str,
    ) -> Result<Option<CachedPlugin>, RegistryError> {
        let dir = self.entry(digest);
        let manifest_path = dir.join("manifest.json");
        let manifest = match std::fs::read(&manifest_path) {
            Ok(m) => m,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => {
                return Err(RegistryError::Io {
                    path: manifest_path,
                    source,
                });
            }
        };
        let mismatch = |what, expected: &str, actual| RegistryError::DigestMismatch {
            reference: format!("{reference} (cached in {})", dir.display()),
            what,
            expected: expected.to_string(),
            actual,
        };
        let actual = cosign::digest_of(&manifest);
        if actual != digest {
            return Err(mismatch("the cached manifest", digest, actual));
        }
        let (layer, _, _) = wasm_layer(reference, &manifest)?;
        let path = dir.join("plugin.wasm");
        let bytes = std::fs::read(&path).map_err(|source| RegistryError::Io {
            path: path.clone(),
            source,
        })?;
        let actual = cosign::digest_of(&bytes);
        if actual != layer {
            return Err(mismatch("the cached plugin", &layer, actual));
        }
        Ok(Some(CachedPlugin {
            path,
            sha256: layer.trim_start_matches("sha256:").to_string(),
            bytes,
            manifest,
        }))
    }

    /// Stores a verified manifest and its plugin under `digest` (whole or not at all).
    pub fn put(
        &self,
        digest: &str,
        manifest: &[u8],
        wasm: &[u8],
    ) -> Result<PathBuf, RegistryError> {
        let dir = self.entry(digest);
        if dir.join("manifest.json").is_file() {
            return Ok(dir);
        }
        let parent = dir.parent().unwrap_or(&self.root).to_path_buf();
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| RegistryError::Io { path, source }
        };
        std::fs::create_dir_all(&parent).map_err(io(&parent))?;
        let tmp = parent.join(format!(
            ".tmp-{}-{}",
            std::process::id(),
            digest.trim_start_matches("sha256:")
        ));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
        let m = tmp.join("manifest.json");
        std::fs::write(&m, manifest).map_err(io(&m))?;
        let w = tmp.join("plugin.wasm");
        std::fs::write(&w, wasm).map_err(io(&w))?;
        match std::fs::rename(&tmp, &dir) {
            Ok(()) => Ok(dir),
            // Another process stored it meanwhile: the same bytes, by construction.
            Err(_) if dir.join("manifest.json").is_file() => {
                let _ = std::fs::remove_dir_all(&tmp);
                Ok(dir)
            }
            Err(source) => Err(RegistryError::Io { path: dir, source }),
        }
    }

    /// The signatures cached for `digest` (`None`: never fetched).
    pub fn signatures(&self, digest: &str) -> Option<Vec<SignatureLayer>> {
        let text = std::fs::read(self.entry(digest).join("signatures.json")).ok()?;
        serde_json::from_slice(&text).ok()
    }

    /// Caches the signatures found for `digest` (next to its plugin; replaced whole).
    pub fn put_signatures(
        &self,
        digest: &str,
        layers: &[SignatureLayer],
    ) -> Result<(), RegistryError> {
        let dir = self.entry(digest);
        let tmp = dir.join(format!(".signatures-{}.json", std::process::id()));
        let body = serde_json::to_vec_pretty(layers).unwrap_or_default();
        let io = |path: PathBuf| move |source| RegistryError::Io { path, source };
        std::fs::write(&tmp, body).map_err(io(tmp.clone()))?;
        let dst = dir.join("signatures.json");
        std::fs::rename(&tmp, &dst).map_err(io(dst))
    }
}
