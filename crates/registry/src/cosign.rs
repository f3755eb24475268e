//! cosign's signature format (what Kubewarden verifies too): for a manifest `sha256:HEX` in
//! `REGISTRY/REPO`, an OCI image manifest at tag `sha256-HEX.sig` in the same repository,
//! one layer per signature, each of media type
//! `application/vnd.dev.cosign.simplesigning.v1+json` holding the "simple signing" payload
//! (which names the signed manifest's digest) and the annotation
//! `dev.cosignproject.cosign/signature`: base64 of the ECDSA P-256 / SHA-256 signature
//! (ASN.1 DER) of the payload's bytes. Keyless signatures (Fulcio certificates, Rekor
//! transparency-log bundles) need the network and are not verified here.

use crate::error::RegistryError;
use crate::keys::TrustedKeys;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// The media type of a signature layer.
pub const SIMPLE_SIGNING: &str = "application/vnd.dev.cosign.simplesigning.v1+json";
/// The annotation holding a layer's signature.
pub const SIGNATURE_ANNOTATION: &str = "dev.cosignproject.cosign/signature";
/// The OCI image manifest media type.
pub const OCI_MANIFEST: &str = "application/vnd.oci.image.manifest.v1+json";
/// The config media type of a signature manifest.
pub const OCI_CONFIG: &str = "application/vnd.oci.image.config.v1+json";
/// `critical.type` of a cosign payload.
pub const PAYLOAD_TYPE: &str = "cosign container image signature";

/// The tag the signatures of `digest` (`sha256:HEX`) live at: `sha256-HEX.sig`.
pub fn signature_tag(digest: &str) -> String {
    format!("{}.sig", digest.replacen(':', "-", 1))
}

/// One signature: the payload's bytes and the base64 DER signature over them.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SignatureLayer {
    /// The simple-signing payload, as signed (hex in the cache's JSON).
    #[serde(with = "hex_bytes")]
    pub payload: Vec<u8>,
    /// Base64 of the ASN.1 DER signature.
    pub signature: String,
}

#[derive(Serialize, Deserialize)]
struct Payload {
    critical: Critical,
    optional: Option<serde_json::Value>,
}

#[derive(Serialize, Deserialize)]
struct Critical {
    identity: Identity,
    image: Image,
    #[serde(rename = "type")]
    kind: String,
}

#[derive(Serialize, Deserialize)]
struct Identity {
    #[serde(rename = "docker-reference")]
    docker_reference: String,
}

#[derive(Serialize, Deserialize)]
struct Image {
    #[serde(rename = "docker-manifest-digest")]
    docker_manifest_digest: String,
}

/// The simple-signing payload for `digest` in `REGISTRY/REPO`, byte for byte as cosign
/// writes it: `{"critical":{"identity":{"docker-reference":"..."},"image":
/// {"docker-manifest-digest":"sha256:..."},"type":"cosign container image signature"},
/// "optional":null}`.
pub fn payload(docker_reference: &str, digest: &str) -> Vec<u8> {
    let p = Payload {
        critical: Critical {
            identity: Identity {
                docker_reference: docker_reference.to_string(),
            },
            image: Image {
                docker_manifest_digest: digest.to_string(),
            },
            kind: PAYLOAD_TYPE.to_string(),
        },
        optional: None,
    };
    serde_json::to_vec(&p).unwrap_or_default()
}

/// The digest (`sha256:...`) a payload says it signs, when it is a cosign payload.
pub fn signed_digest(payload: &[u8]) -> Option<String> {
    let p: Payload = serde_json::from_slice(payload).ok()?;
    (p.critical.kind == PAYLOAD_TYPE).then_some(p.critical.image.docker_manifest_digest)
}

#[derive(Serialize, Deserialize)]
struct Descriptor {
    #[serde(rename = "mediaType")]
    media_type: String,
    size: u64,
    digest: String,
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    annotations: std::collections::BTreeMap<String, String>,
}

#[derive(Serialize, Deserialize)]
struct Manifest {
    #[serde(rename = "schemaVersion")]
    schema_version: u32,
    #[serde(rename = "mediaType", default)]
    media_type: String,
    config: Descriptor,
    layers: Vec<Descriptor>,
}

/// A signature manifest and the blobs it names (config, then one payload per layer).
#[derive(Debug, Clone)]
pub struct SignatureArtifact {
    /// The manifest's bytes (what is pushed at [`signature_tag`]).
    pub manifest: Vec<u8>,
    /// The config blob.
    pub config: Vec<u8>,
    /// The payload blobs, in layer order.
    pub payloads: Vec<Vec<u8>>,
}

/// `sha256:HEX` of `bytes`.
pub fn digest_of(bytes: &[u8]) -> String {
    format!("sha256:{}", hex::encode(Sha256::digest(bytes)))
}

/// The signature manifest cosign writes for `layers` (go-containerregistry's empty image
/// with one layer appended per signature).
pub fn signature_artifact(layers: &[SignatureLayer]) -> SignatureArtifact {
    let diff_ids: Vec<String> = layers.iter().map(|l| digest_of(&l.payload)).collect();
    let config = serde_json::json!({
        "architecture": "",
        "created": "0001-01-01T00:00:00Z",
        "history": layers.iter().map(|_| serde_json::json!({"created": "0001-01-01T00:00:00Z"})).collect::<Vec<_>>(),
        "os": "",
        "rootfs": {"type": "layers", "diff_ids": diff_ids},
        "config": {},
    });
    let config = serde_json::to_vec(&config).unwrap_or_default();
    let manifest = Manifest {
        schema_version: 2,
        media_type: OCI_MANIFEST.into(),
        config: Descriptor {
            media_type: OCI_CONFIG.into(),
            size: config.len() as u64,
            digest: digest_of(&config),
            annotations: Default::default(),
        },
        layers: layers
            .iter()
            .map(|l| Descriptor {
                media_type: SIMPLE_SIGNING.into(),
                size: l.payload.len() as u64,
                digest: digest_of(&l.payload),
                annotations: [(SIGNATURE_ANNOTATION.to_string(), l.signature.clone())]
                    .into_iter()
                    .collect(),
            })
            .collect(),
    };
    SignatureArtifact {
        manifest: serde_json::to_vec(&manifest).unwrap_or_default(),
        config,
        payloads: layers.iter().map(|l| l.payload.clone()).collect(),
    }
}

/// The signature layers a signature manifest names: each layer's digest, size and
/// signature annotation (layers of another media type, or without the annotation, are
/// left out).
pub fn signature_layers(
    reference: &crate::reference::Reference,
    manifest: &[u8],
) -> Result<Vec<(String, u64, String)>, RegistryError> {
    let m: Manifest = serde_json::from_slice(manifest).map_err(|e| RegistryError::NotAPlugin {
        reference: reference.to_string(),
        why: format!("its signature manifest is not an OCI image manifest ({e})"),
    })?;
    Ok(m.layers
        .into_iter()
        .filter(|l| l.media_type == SIMPLE_SIGNING)
        .filter_map(|l| {
            let sig = l.annotations.get(SIGNATURE_ANNOTATION)?.clone();
            Some((l.digest, l.size, sig))
        })
        .collect())
}

/// The key that signs the manifest `digest` among `layers`: a layer counts when its
/// payload names `digest` and its signature verifies with one of `keys`. The error names
/// the plugin, the keys tried and what was found.
pub fn verify(
    plugin: &str,
    digest: &str,
    layers: &[SignatureLayer],
    keys: &TrustedKeys,
) -> Result<String, RegistryError> {
    let untrusted = |why: String| RegistryError::Untrusted {
        plugin: plugin.to_string(),
        keys: keys.names(),
        why,
    };
    if layers.is_empty() {
        return Err(untrusted(format!(
            "it has no signature (no `{}` in its repository)",
            signature_tag(digest)
        )));
    }
    let mut other_digest = 0;
    for l in layers {
        if signed_digest(&l.payload).as_deref() != Some(digest) {
            other_digest += 1;
            continue;
        }
        if let Some(k) = keys.verifier(&l.payload, &l.signature) {
            return Ok(k.name().to_string());
        }
    }
    Err(untrusted(if other_digest == layers.len() {
        format!(
            "its {} signature(s) sign another digest, not {digest}",
            layers.len()
        )
    } else {
        format!(
            "none of its {} signature(s) verifies with these keys (signed by another key, or altered)",
            layers.len()
        )
    }))
}

mod hex_bytes {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(b: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&hex::encode(b))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        let s = String::deserialize(d)?;
        hex::decode(s).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keys::PrivateKey;

    const D: &str = "sha256:0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef";

    /// The layout cosign writes (cosign itself cannot run here): payload bytes, the layer's
    /// media type and annotation, the manifest's media types.
    #[test]
    fn layout_is_cosigns() {
        let p = payload("127.0.0.1:5000/reef/patch-threshold", D);
        assert_eq!(
            String::from_utf8(p.clone()).unwrap(),
            format!(
                "{{\"critical\":{{\"identity\":{{\"docker-reference\":\"127.0.0.1:5000/reef/patch-threshold\"}},\"image\":{{\"docker-manifest-digest\":\"{D}\"}},\"type\":\"cosign container image signature\"}},\"optional\":null}}"
            )
        );
        let key = PrivateKey::generate().unwrap();
        let layer = SignatureLayer {
            signature: key.sign(&p),
            payload: p.clone(),
        };
        let a = signature_artifact(std::slice::from_ref(&layer));
        let m: serde_json::Value = serde_json::from_slice(&a.manifest).unwrap();
        assert_eq!(m["schemaVersion"], 2);
        assert_eq!(m["mediaType"], OCI_MANIFEST);
        assert_eq!(m["config"]["mediaType"], OCI_CONFIG);
        assert_eq!(m["config"]["digest"], digest_of(&a.config));
        let l = &m["layers"][0];
        assert_eq!(l["mediaType"], SIMPLE_SIGNING);
        assert_eq!(l["digest"], digest_of(&p));
        assert_eq!(l["size"], p.len());
        assert_eq!(
            l["annotations"][SIGNATURE_ANNOTATION],
            layer.signature.as_str()
        );
        assert_eq!(signature_tag(D), format!("sha256-{}.sig", &D[7..]));
        let keys = TrustedKeys::new(vec![key.public("k.pub")]);
        assert_eq!(
            verify("p", D, std::slice::from_ref(&layer), &keys).unwrap(),
            "k.pub"
        );
        let other = TrustedKeys::new(vec![PrivateKey::generate().unwrap().public("o.pub")]);
        let e = verify("p", D, &[layer], &other).unwrap_err().to_string();
        assert!(e.contains("`p`") && e.contains("o.pub"), "{e}");
        assert!(verify("p", D, &[], &keys).is_err());
    }
}
