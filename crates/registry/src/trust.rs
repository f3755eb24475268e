//! From a pinned reference to verified bytes, and a plugin's signature against a
//! programme's keys.
//!
//! [`Resolver::resolve`] reads the cache first and goes to the registry only for what the
//! cache lacks (never when `offline`); [`Resolver::verify`] checks the cosign signatures
//! (cached beside the plugin once fetched). A local plugin file is signed in cosign's
//! `sign-blob` format: `FILE.sig` beside it holds base64 of the signature over the file's
//! bytes ([`verify_file`]).

use crate::cache::{Cache, CachedPlugin};
use crate::client::{Client, wasm_layer};
use crate::cosign::{self, SignatureLayer};
use crate::error::RegistryError;
use crate::keys::TrustedKeys;
use crate::reference::Reference;
use std::path::{Path, PathBuf};

/// How pinned references are resolved.
#[derive(Debug, Clone)]
pub struct Resolver {
    /// The cache.
    pub cache: Cache,
    /// Never touch the network: what the cache lacks is refused.
    pub offline: bool,
    /// Plain http to any registry (not only this machine's).
    pub insecure: bool,
}

impl Resolver {
    /// The cache in `Cache::default_root`, online, https except on this machine.
    pub fn new(cache: Cache) -> Resolver {
        Resolver {
            cache,
            offline: false,
            insecure: false,
        }
    }

    fn client(&self, reference: &Reference) -> Result<Client, RegistryError> {
        Client::new(reference, self.insecure)
    }

    /// The plugin a pinned reference names, from the cache, else (online) from the
    /// registry into the cache; every byte checked against the digests. Returns it and
    /// whether it was fetched now.
    pub fn resolve(&self, reference: &Reference) -> Result<(CachedPlugin, bool), RegistryError> {
        let digest = reference.digest().ok_or_else(|| RegistryError::NotPinned {
            reference: reference.to_string(),
        })?;
        if let Some(hit) = self.cache.get(reference, digest)? {
            return Ok((hit, false));
        }
        if self.offline {
            return Err(RegistryError::NotCached {
                reference: reference.to_string(),
                cache: self.cache.root().to_path_buf(),
            });
        }
        let client = self.client(reference)?;
        let (manifest, _) = client.manifest(reference)?;
        let (layer, _, _) = wasm_layer(reference, &manifest)?;
        let wasm = client.blob(reference, &layer, "the plugin blob")?;
        self.cache.put(digest, &manifest, &wasm)?;
        let hit = self
            .cache
            .get(reference, digest)?
            .ok_or_else(|| RegistryError::NotCached {
                reference: reference.to_string(),
                cache: self.cache.root().to_path_buf(),
            })?;
        Ok((hit, true))
    }

    /// [`Resolver::resolve`] for a reference by tag too (`rgs plugin pull`): the tag is
    /// looked up in the registry (a tag may move: the digest it names now is what is pulled
    /// and printed).
    pub fn pull(
        &self,
        reference: &Reference,
    ) -> Result<(Reference, CachedPlugin, bool), RegistryError> {
        let pinned = match reference.digest() {
            Some(_) => reference.clone(),
            None => {
                if self.offline {
                    return Err(RegistryError::NotPinned {
                        reference: reference.to_string(),
                    });
                }
                let (_, digest) = self.client(reference)?.manifest(reference)?;
                reference.with_digest(&digest)
            }
        };
        let (hit, fetched) = self.resolve(&pinned)?;
        Ok((pinned, hit, fetched))
    }

    /// The key among `keys` whose cosign signature covers the pinned `reference`: the
    /// signatures cached for it, else (online) those in its repository, cached once found.
    pub fn verify(
        &self,
        reference: &Reference,
        keys: &TrustedKeys,
    ) -> Result<String, RegistryError> {
        let digest = reference.digest().ok_or_else(|| RegistryError::NotPinned {
            reference: reference.to_string(),
        })?;
        let name = reference.to_string();
        let cached = self.cache.signatures(digest);
        if let Some(layers) = &cached
            && let Ok(k) = cosign::verify(&name, digest, layers, keys)
        {
            return Ok(k);
        }
        if self.offline {
            return match cached {
                Some(layers) => cosign::verify(&name, digest, &layers, keys),
                None => Err(RegistryError::Untrusted {
                    plugin: name,
                    keys: keys.names(),
                    why: format!(
                        "no signature of it is in the plugin cache ({}) and the network may not be used (offline)",
                        self.cache.root().display()
                    ),
                }),
            };
        }
        let layers = self.client(reference)?.signatures(reference, digest)?;
        if !layers.is_empty() {
            self.cache.put_signatures(digest, &layers)?;
        }
        cosign::verify(&name, digest, &layers, keys)
    }

    /// Signs the manifest a reference names (its digest, looked up for a tag) with `key`
    /// and pushes the signature to `sha256-HEX.sig`; returns the pinned reference.
    pub fn sign(
        &self,
        reference: &Reference,
        key: &crate::keys::PrivateKey,
    ) -> Result<Reference, RegistryError> {
        let client = self.client(reference)?;
        let (_, digest) = client.manifest(reference)?;
        let pinned = reference.with_digest(&digest);
        let payload = cosign::payload(&reference.repository_path(), &digest);
        let layer = SignatureLayer {
            signature: key.sign(&payload),
            payload,
        };
        client.push_signature(reference, &digest, layer)?;
        Ok(pinned)
    }
}

/// Where the signature of a local plugin file is: `FILE.sig` beside it.
pub fn signature_file(plugin: &Path) -> PathBuf {
    let mut s = plugin.as_os_str().to_os_string();
    s.push(".sig");
    PathBuf::from(s)
}

/// The key among `keys` that signs a local plugin's `bytes`: `FILE.sig` (cosign's
/// `sign-blob --output-signature` format: base64 of the DER signature) verified over them.
pub fn verify_file(
    plugin: &Path,
    bytes: &[u8],
    keys: &TrustedKeys,
) -> Result<String, RegistryError> {
    let sig = signature_file(plugin);
    let untrusted = |why: String| RegistryError::Untrusted {
        plugin: plugin.display().to_string(),
        keys: keys.names(),
        why,
    };
    let text = match std::fs::read(&sig) {
        Ok(t) if t.len() <= 4096 => String::from_utf8_lossy(&t).into_owned(),
        Ok(_) => {
            return Err(untrusted(format!(
                "{} is not a signature (over 4 KiB)",
                sig.display()
            )));
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(untrusted(format!(
                "it has no signature ({} does not exist; `rgs plugin sign` writes it)",
                sig.display()
            )));
        }
        Err(source) => return Err(RegistryError::Io { path: sig, source }),
    };
    keys.verifier(bytes, &text)
        .map(|k| k.name().to_string())
        .ok_or_else(|| {
            untrusted(format!(
                "the signature in {} does not verify with these keys (signed by another key, or the file changed)",
                sig.display()
            ))
        })
}
