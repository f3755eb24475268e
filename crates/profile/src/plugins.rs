//! Where a profile's policy plugins come from and whom they must be signed by (issue 22):
//! a plugin is a local file pinned by sha256 (`{path, sha256}`) or an OCI artifact pinned by
//! its manifest digest (`oci://REGISTRY/REPO@sha256:DIGEST`; a tag alone is refused, since
//! a tag can move); `plugins.trust.keys` names the public keys whose signature every plugin
//! must carry.

use crate::newtypes::{RelPath, Sha256};
use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::fmt;

/// A file pinned by its SHA-256.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FileRef {
    /// Path, relative to the profile file.
    pub path: RelPath,
    /// Expected SHA-256 of the file's bytes.
    pub sha256: Sha256,
}

/// Why an `oci://` reference was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum OciRefError {
    /// A reference by tag, or without a digest.
    #[error(
        "`{}` does not pin the plugin: a profile names an OCI plugin by digest, `oci://{name}@sha256:DIGEST` (a tag can move; `rgs plugin push` and `rgs plugin pull` print the digest)",
        .reference.escape_debug()
    )]
    NotPinned {
        /// The text as written.
        reference: String,
        /// `REGISTRY/REPO` without the tag.
        name: String,
    },
    /// Not of the shape `oci://REGISTRY/REPO@sha256:DIGEST`.
    #[error(
        "`{}` is not an OCI plugin reference: {why} (expected `oci://REGISTRY/REPO@sha256:DIGEST`)",
        .reference.escape_debug()
    )]
    Malformed {
        /// The text as written.
        reference: String,
        /// What is wrong.
        why: &'static str,
    },
}

/// A plugin in an OCI registry, pinned by the digest of its manifest:
/// `oci://REGISTRY/REPO@sha256:DIGEST`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct OciRef(String);

impl OciRef {
    /// The reference as written.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The manifest digest, `sha256:HEX`.
    pub fn digest(&self) -> &str {
        self.0.rsplit_once('@').map(|(_, d)| d).unwrap_or("")
    }
}

impl TryFrom<String> for OciRef {
    type Error = OciRefError;
    fn try_from(v: String) -> Result<Self, OciRefError> {
        let malformed = |why| OciRefError::Malformed {
            reference: v.clone(),
            why,
        };
        let rest = v
            .strip_prefix("oci://")
            .ok_or_else(|| malformed("it does not start with `oci://`"))?;
        let (name, digest) = match rest.split_once('@') {
            Some((n, d)) => (n, Some(d)),
            None => (rest, None),
        };
        let (registry, repo) = name
            .split_once('/')
            .ok_or_else(|| malformed("it names no repository after the registry"))?;
        let host_ok = |b: u8| b.is_ascii_alphanumeric() || b".-:[]".contains(&b);
        if registry.is_empty() || !registry.bytes().all(host_ok) {
            return Err(malformed("the registry is not `host[:port]`"));
        }
        let untagged = match repo.rsplit_once(':') {
            Some((r, t)) if !t.contains('/') => {
                if digest.is_none() {
                    return Err(OciRefError::NotPinned {
                        reference: v.clone(),
                        name: format!("{registry}/{r}"),
                    });
                }
                r
            }
            _ => repo,
        };
        let component_ok = |c: &str| {
            !c.is_empty()
                && c.bytes()
                    .all(|b| matches!(b, b'a'..=b'z' | b'0'..=b'9' | b'.' | b'_' | b'-'))
        };
        if !untagged.split('/').all(component_ok) {
            return Err(malformed(
                "the repository is not lowercase path components (`a-z0-9._-`, separated by `/`)",
            ));
        }
        let Some(digest) = digest else {
            return Err(OciRefError::NotPinned {
                reference: v.clone(),
                name: name.to_string(),
            });
        };
        let hex_ok = digest.strip_prefix("sha256:").is_some_and(|h| {
            h.len() == 64 && h.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f'))
        });
        if !hex_ok {
            return Err(malformed(
                "the digest is not `sha256:` and 64 lowercase hex characters",
            ));
        }
        Ok(OciRef(v))
    }
}

impl From<OciRef> for String {
    fn from(v: OciRef) -> String {
        v.0
    }
}

impl fmt::Display for OciRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl JsonSchema for OciRef {
    fn schema_name() -> Cow<'static, str> {
        Cow::Borrowed("OciRef")
    }
    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({
            "description": "A plugin in an OCI registry, pinned by its manifest digest (a tag alone is refused).",
            "type": "string",
            "pattern": "^oci://[A-Za-z0-9.:\\[\\]-]+/[a-z0-9._/-]+(:[A-Za-z0-9_.-]+)?@sha256:[0-9a-f]{64}$"
        })
    }
}

/// A policy plugin: a local file pinned by sha256, or an OCI artifact pinned by digest.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(untagged)]
pub enum PluginRef {
    /// `{path: FILE, sha256: HEX}`.
    File(FileRef),
    /// `oci://REGISTRY/REPO@sha256:DIGEST`.
    Oci(OciRef),
}

impl PluginRef {
    /// The local file, when it is one.
    pub fn as_file(&self) -> Option<&FileRef> {
        match self {
            PluginRef::File(f) => Some(f),
            PluginRef::Oci(_) => None,
        }
    }

    /// The OCI reference, when it is one.
    pub fn as_oci(&self) -> Option<&OciRef> {
        match self {
            PluginRef::Oci(o) => Some(o),
            PluginRef::File(_) => None,
        }
    }
}

impl From<FileRef> for PluginRef {
    fn from(f: FileRef) -> PluginRef {
        PluginRef::File(f)
    }
}

impl<'de> Deserialize<'de> for PluginRef {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = PluginRef;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(
                    "a plugin: `{path: FILE, sha256: HEX}` or `oci://REGISTRY/REPO@sha256:DIGEST`",
                )
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<PluginRef, E> {
                OciRef::try_from(v.to_string())
                    .map(PluginRef::Oci)
                    .map_err(E::custom)
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                map: A,
            ) -> Result<PluginRef, A::Error> {
                FileRef::deserialize(serde::de::value::MapAccessDeserializer::new(map))
                    .map(PluginRef::File)
            }
        }
        d.deserialize_any(V)
    }
}

impl JsonSchema for PluginRef {
    fn schema_name() -> Cow<'static, str> {
        Cow::Borrowed("PluginRef")
    }
    fn json_schema(g: &mut SchemaGenerator) -> Schema {
        let file = g.subschema_for::<FileRef>();
        let oci = g.subschema_for::<OciRef>();
        json_schema!({
            "description": "A policy plugin: a local file pinned by sha256 (`{path, sha256}`), or an OCI artifact pinned by its manifest digest (`oci://REGISTRY/REPO@sha256:DIGEST`).",
            "anyOf": [file, oci]
        })
    }
}

/// What every plugin of the profile must satisfy.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Plugins {
    /// Signatures every plugin (the policy and each shadow) must carry: a plugin without a
    /// valid signature by one of these keys is refused at load, naming it and the keys.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trust: Option<Trust>,
}

/// The public keys a programme trusts.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Trust {
    /// PEM `PUBLIC KEY` files (ECDSA P-256, as `cosign public-key` or `openssl pkey -pubout`
    /// write them), relative to the profile. An OCI plugin's cosign signature
    /// (`sha256-DIGEST.sig` in its repository), or a local plugin's `FILE.sig` beside it,
    /// must verify with one of them.
    #[serde(deserialize_with = "non_empty_keys")]
    #[schemars(length(min = 1))]
    pub keys: Vec<RelPath>,
}

fn non_empty_keys<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<RelPath>, D::Error> {
    let v = Vec::<RelPath>::deserialize(d)?;
    if v.is_empty() {
        Err(serde::de::Error::custom("must list at least one entry"))
    } else {
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: &str = "0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef";

    #[test]
    fn pins_by_digest_only() {
        let ok = format!("oci://127.0.0.1:5000/reef/patch-threshold@sha256:{H}");
        let r = OciRef::try_from(ok.clone()).unwrap();
        assert_eq!(r.digest(), format!("sha256:{H}"));
        let e = OciRef::try_from("oci://ghcr.io/reef/p:1.0".to_string()).unwrap_err();
        assert!(matches!(e, OciRefError::NotPinned { ref name, .. } if name == "ghcr.io/reef/p"));
        assert!(OciRef::try_from("oci://ghcr.io/reef/p".to_string()).is_err());
        assert!(OciRef::try_from("ghcr.io/reef/p@sha256:00".to_string()).is_err());
        assert!(OciRef::try_from(format!("oci://ghcr.io/Reef/p@sha256:{H}")).is_err());
    }
}
