//! Push and pull over the OCI distribution API (oras-project's `oci-client`, on a tokio
//! runtime of its own so that callers stay synchronous). Plain http is spoken only to a
//! registry on this machine (`localhost`, `127.0.0.1`, `[::1]`) unless `insecure` is asked
//! for; https everywhere else. Anonymous access (no credentials are read).

use crate::cosign::{self, SignatureLayer};
use crate::error::RegistryError;
use crate::reference::Reference;
use oci_client::client::{ClientConfig, ClientProtocol};
use oci_client::errors::{OciDistributionError, OciErrorCode};
use oci_client::secrets::RegistryAuth;
use serde_json::json;
use std::collections::BTreeMap;
use std::time::Duration;

/// The media type of a plugin's one layer (the CNCF Wasm OCI artifact layout).
pub const WASM_LAYER: &str = "application/wasm";
/// The media type of a plugin's config blob.
pub const WASM_CONFIG: &str = "application/vnd.wasm.config.v0+json";
/// The annotation naming the layer's file.
pub const TITLE: &str = "org.opencontainers.image.title";

/// A client for one registry.
pub struct Client {
    inner: oci_client::Client,
    rt: tokio::runtime::Runtime,
}

impl std::fmt::Debug for Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Client").finish_non_exhaustive()
    }
}

impl Client {
    /// A client for the registry of `reference`: http when it is on this machine or
    /// `insecure` is set, https otherwise.
    pub fn new(reference: &Reference, insecure: bool) -> Result<Client, RegistryError> {
        // rustls with ring is the one TLS stack (aws-lc-rs, which rustls prefers for its
        // post-quantum key exchange, would add a C build of several minutes to CI's);
        // installing it twice is harmless.
        #[allow(deprecated)]
        let _ = rustls::crypto::ring::default_provider().install_default();
        let protocol = if insecure || reference.is_loopback() {
            ClientProtocol::Http
        } else {
            ClientProtocol::Https
        };
        let config = ClientConfig {
            protocol,
            connect_timeout: Some(Duration::from_secs(10)),
            read_timeout: Some(Duration::from_secs(60)),
            use_monolithic_push: true,
            platform_resolver: None,
            ..ClientConfig::default()
        };
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(RegistryError::Runtime)?;
        Ok(Client {
            inner: oci_client::Client::new(config),
            rt,
        })
    }

    fn net(reference: &Reference) -> impl Fn(OciDistributionError) -> RegistryError + '_ {
        move |source| RegistryError::Network {
            reference: reference.to_string(),
            source,
        }
    }

    /// Pushes `wasm` as a plugin artifact at `reference` (a tag): the blob, the config, then
    /// the manifest with `annotations`. Returns the manifest's digest (`sha256:...`).
    pub fn push_plugin(
        &self,
        reference: &Reference,
        wasm: &[u8],
        file_name: &str,
        annotations: &BTreeMap<String, String>,
    ) -> Result<String, RegistryError> {
        let r = reference.to_oci();
        let net = Self::net(reference);
        let wasm_digest = cosign::digest_of(wasm);
        let config = serde_json::to_vec(&json!({
            "architecture": "wasm",
            "os": "wasip2",
            "layerDigests": [wasm_digest],
        }))
        .unwrap_or_default();
        let manifest = json!({
            "schemaVersion": 2,
            "mediaType": cosign::OCI_MANIFEST,
            "config": {"mediaType": WASM_CONFIG, "size": config.len(), "digest": cosign::digest_of(&config)},
            "layers": [{
                "mediaType": WASM_LAYER,
                "size": wasm.len(),
                "digest": wasm_digest,
                "annotations": {TITLE: file_name},
            }],
            "annotations": annotations,
        });
        let manifest = serde_json::to_vec(&manifest).unwrap_or_default();
        self.rt.block_on(async {
            self.inner
                .store_auth_if_needed(r.resolve_registry(), &RegistryAuth::Anonymous)
                .await;
            self.inner
                .push_blob(&r, wasm.to_vec(), &wasm_digest)
                .await
                .map_err(&net)?;
            self.inner
                .push_blob(&r, config.clone(), &cosign::digest_of(&config))
                .await
                .map_err(&net)?;
            self.push_manifest(&r, &manifest).await.map_err(&net)
        })?;
        Ok(cosign::digest_of(&manifest))
    }

    async fn push_manifest(
        &self,
        r: &oci_client::Reference,
        manifest: &[u8],
    ) -> Result<String, OciDistributionError> {
        let ct = http::HeaderValue::from_static(cosign::OCI_MANIFEST);
        self.inner.push_manifest_raw(r, manifest.to_vec(), ct).await
    }

    /// The manifest at `reference` and its digest; when the reference pins a digest, the
    /// bytes are checked against it.
    pub fn manifest(&self, reference: &Reference) -> Result<(Vec<u8>, String), RegistryError> {
        let r = reference.to_oci();
        let (bytes, _) = self
            .rt
            .block_on(self.inner.pull_manifest_raw(
                &r,
                &RegistryAuth::Anonymous,
                &[cosign::OCI_MANIFEST],
            ))
            .map_err(|e| match e {
                OciDistributionError::DigestError(_) => RegistryError::DigestMismatch {
                    reference: reference.to_string(),
                    what: "the manifest",
                    expected: reference.digest().unwrap_or_default().to_string(),
                    actual: "another".into(),
                },
                e => Self::net(reference)(e),
            })?;
        let digest = cosign::digest_of(&bytes);
        if let Some(want) = reference.digest()
            && want != digest
        {
            return Err(RegistryError::DigestMismatch {
                reference: reference.to_string(),
                what: "the manifest",
                expected: want.to_string(),
                actual: digest,
            });
        }
        Ok((bytes.to_vec(), digest))
    }

    /// The blob `digest` of the repository of `reference`, checked against its digest.
    pub fn blob(
        &self,
        reference: &Reference,
        digest: &str,
        what: &'static str,
    ) -> Result<Vec<u8>, RegistryError> {
        let r = reference.to_oci();
        let mut out: Vec<u8> = Vec::new();
        let res = self.rt.block_on(self.inner.pull_blob(&r, digest, &mut out));
        let actual = cosign::digest_of(&out);
        match res {
            Err(OciDistributionError::DigestError(_)) => Err(RegistryError::DigestMismatch {
                reference: reference.to_string(),
                what,
                expected: digest.to_string(),
                actual,
            }),
            Err(e) => Err(Self::net(reference)(e)),
            Ok(()) if actual != digest => Err(RegistryError::DigestMismatch {
                reference: reference.to_string(),
                what,
                expected: digest.to_string(),
                actual,
            }),
            Ok(()) => Ok(out),
        }
    }

    /// The cosign signatures of manifest `digest` in the repository of `reference` (none
    /// when there is no `sha256-HEX.sig`).
    pub fn signatures(
        &self,
        reference: &Reference,
        digest: &str,
    ) -> Result<Vec<SignatureLayer>, RegistryError> {
        let sig_ref = reference.with_tag(&cosign::signature_tag(digest));
        let manifest = match self.manifest(&sig_ref) {
            Ok((m, _)) => m,
            Err(RegistryError::Network { source, .. }) if not_found(&source) => {
                return Ok(Vec::new());
            }
            Err(e) => return Err(e),
        };
        let layers = cosign::signature_layers(&sig_ref, &manifest)?;
        let mut out = Vec::new();
        for (layer_digest, size, signature) in layers {
            if size > 1 << 20 {
                continue;
            }
            let payload = self.blob(&sig_ref, &layer_digest, "a signature payload")?;
            out.push(SignatureLayer { payload, signature });
        }
        Ok(out)
    }

    /// Adds `layer` to the signatures of manifest `digest` (those already there are kept,
    /// as cosign does), pushing the signature manifest at `sha256-HEX.sig`.
    pub fn push_signature(
        &self,
        reference: &Reference,
        digest: &str,
        layer: SignatureLayer,
    ) -> Result<(), RegistryError> {
        let mut layers = self.signatures(reference, digest)?;
        if !layers.contains(&layer) {
            layers.push(layer);
        }
        let art = cosign::signature_artifact(&layers);
        let sig_ref = reference.with_tag(&cosign::signature_tag(digest));
        let r = sig_ref.to_oci();
        let net = Self::net(reference);
        self.rt.block_on(async {
            self.inner
                .push_blob(&r, art.config.clone(), &cosign::digest_of(&art.config))
                .await
                .map_err(&net)?;
            for p in &art.payloads {
                self.inner
                    .push_blob(&r, p.clone(), &cosign::digest_of(p))
                    .await
                    .map_err(&net)?;
            }
            self.push_manifest(&r, &art.manifest).await.map_err(&net)
        })?;
        Ok(())
    }
}

/// True for a registry's "no such manifest".
fn not_found(e: &OciDistributionError) -> bool {
    match e {
        OciDistributionError::ImageManifestNotFoundError(_) => true,
        OciDistributionError::ServerError { code, .. } => *code == 404,
        OciDistributionError::RegistryError { envelope, .. } => envelope.errors.iter().any(|x| {
            matches!(
                x.code,
                OciErrorCode::ManifestUnknown | OciErrorCode::NameUnknown
            )
        }),
        _ => false,
    }
}

/// The wasm layer of a plugin manifest: its digest, size and file name.
pub fn wasm_layer(
    reference: &Reference,
    manifest: &[u8],
) -> Result<(String, u64, String), RegistryError> {
    let bad = |why: &str| RegistryError::NotAPlugin {
        reference: reference.to_string(),
        why: why.to_string(),
    };
    let m: serde_json::Value =
        serde_json::from_slice(manifest).map_err(|_| bad("its manifest is not JSON"))?;
    let layers = m["layers"]
        .as_array()
        .ok_or_else(|| bad("its manifest has no layers"))?;
    let wasm: Vec<&serde_json::Value> = layers
        .iter()
        .filter(|l| l["mediaType"] == WASM_LAYER)
        .collect();
    let [l] = wasm.as_slice() else {
        return Err(bad(&format!(
            "it has {} `{WASM_LAYER}` layers, not one",
            wasm.len()
        )));
    };
    let digest = l["digest"].as_str().unwrap_or_default().to_string();
    if !crate::reference::is_digest(&digest) {
        return Err(bad("its wasm layer's digest is not sha256"));
    }
    let size = l["size"].as_u64().unwrap_or(0);
    let title = l["annotations"][TITLE]
        .as_str()
        .unwrap_or("plugin.wasm")
        .to_string();
    Ok((digest, size, title))
}

/// The manifest's own annotations (a plugin's metadata, as `rgs plugin push` wrote them).
pub fn annotations(manifest: &[u8]) -> BTreeMap<String, String> {
    serde_json::from_slice::<serde_json::Value>(manifest)
        .ok()
        .and_then(|m| m.get("annotations").cloned())
        .and_then(|a| serde_json::from_value(a).ok())
        .unwrap_or_default()
}
