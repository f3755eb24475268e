//! `oci://REGISTRY/REPO:TAG` and `oci://REGISTRY/REPO@sha256:DIGEST`: what `rgs plugin push`
//! and `pull` take, and what a profile pins (the digest form only).

use crate::error::RegistryError;
use std::fmt;

/// The scheme every reference starts with.
pub const SCHEME: &str = "oci://";

/// A plugin's place in a registry: the registry (`host[:port]`), the repository and a tag
/// or a digest (or both: `repo:tag@sha256:...`, where the digest is what counts).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Reference {
    registry: String,
    repository: String,
    tag: Option<String>,
    digest: Option<String>,
}

impl Reference {
    /// Parses `oci://REGISTRY/REPO[:TAG][@sha256:HEX]`.
    pub fn parse(text: &str) -> Result<Reference, RegistryError> {
        let bad = |why: &str| RegistryError::Reference {
            reference: text.to_string(),
            why: why.to_string(),
        };
        let rest = text
            .strip_prefix(SCHEME)
            .ok_or_else(|| bad("it does not start with `oci://`"))?;
        let (name, digest) = match rest.split_once('@') {
            Some((n, d)) => (n, Some(d)),
            None => (rest, None),
        };
        if let Some(d) = digest
            && !is_digest(d)
        {
            return Err(bad(
                "the digest is not `sha256:` and 64 lowercase hex characters",
            ));
        }
        let (registry, path) = name
            .split_once('/')
            .ok_or_else(|| bad("it names no repository (`oci://REGISTRY/REPO`)"))?;
        if registry.is_empty() || !registry.bytes().all(registry_byte) {
            return Err(bad("the registry is not `host[:port]`"));
        }
        let (repository, tag) = match path.rsplit_once(':') {
            Some((r, t)) if !t.contains('/') => (r, Some(t)),
            _ => (path, None),
        };
        if !is_repository(repository) {
            return Err(bad(
                "the repository is not lowercase path components (`a-z0-9`, separated by `.`, `_`, `-`, `/`)",
            ));
        }
        if let Some(t) = tag
            && !is_tag(t)
        {
            return Err(bad(
                "the tag is not 1-128 of `A-Za-z0-9_.-`, starting with a letter, digit or `_`",
            ));
        }
        if tag.is_none() && digest.is_none() {
            return Err(bad(
                "it has neither a tag (`:TAG`) nor a digest (`@sha256:...`)",
            ));
        }
        Ok(Reference {
            registry: registry.to_string(),
            repository: repository.to_string(),
            tag: tag.map(str::to_string),
            digest: digest.map(str::to_string),
        })
    }

    /// The registry, `host[:port]`.
    pub fn registry(&self) -> &str {
        &self.registry
    }

    /// The repository.
    pub fn repository(&self) -> &str {
        &self.repository
    }

    /// The tag, when one is written.
    pub fn tag(&self) -> Option<&str> {
        self.tag.as_deref()
    }

    /// The digest (`sha256:HEX`), when one is written: the reference pins its manifest.
    pub fn digest(&self) -> Option<&str> {
        self.digest.as_deref()
    }

    /// The same repository pinned to `digest` (the tag dropped).
    pub fn with_digest(&self, digest: &str) -> Reference {
        Reference {
            registry: self.registry.clone(),
            repository: self.repository.clone(),
            tag: None,
            digest: Some(digest.to_string()),
        }
    }

    /// The same repository at `tag`.
    pub fn with_tag(&self, tag: &str) -> Reference {
        Reference {
            registry: self.registry.clone(),
            repository: self.repository.clone(),
            tag: Some(tag.to_string()),
            digest: None,
        }
    }

    /// `REGISTRY/REPO`: what a cosign payload names as `docker-reference`.
    pub fn repository_path(&self) -> String {
        format!("{}/{}", self.registry, self.repository)
    }

    /// True for a registry on this machine (`localhost`, `127.0.0.1`, `[::1]`, any port):
    /// the only ones spoken to over plain http unless `insecure` is asked for.
    pub fn is_loopback(&self) -> bool {
        let host = if let Some(rest) = self.registry.strip_prefix('[') {
            rest.split(']').next().unwrap_or("")
        } else {
            self.registry.split(':').next().unwrap_or("")
        };
        matches!(host, "localhost" | "127.0.0.1" | "::1")
    }

    pub(crate) fn to_oci(&self) -> oci_client::Reference {
        match (&self.tag, &self.digest) {
            (_, Some(d)) => oci_client::Reference::with_digest(
                self.registry.clone(),
                self.repository.clone(),
                d.clone(),
            ),
            (Some(t), None) => oci_client::Reference::with_tag(
                self.registry.clone(),
                self.repository.clone(),
                t.clone(),
            ),
            (None, None) => oci_client::Reference::with_tag(
                self.registry.clone(),
                self.repository.clone(),
                "latest".into(),
            ),
        }
    }
}

impl fmt::Display for Reference {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{SCHEME}{}/{}", self.registry, self.repository)?;
        if let Some(t) = &self.tag {
            write!(f, ":{t}")?;
        }
        if let Some(d) = &self.digest {
            write!(f, "@{d}")?;
        }
        Ok(())
    }
}

/// `sha256:` and 64 lowercase hex characters.
pub fn is_digest(d: &str) -> bool {
    d.strip_prefix("sha256:")
        .is_some_and(|h| h.len() == 64 && h.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f')))
}

fn registry_byte(b: u8) -> bool {
    b.is_ascii_alphanumeric() || matches!(b, b'.' | b'-' | b':' | b'[' | b']')
}

fn is_repository(r: &str) -> bool {
    !r.is_empty()
        && r.len() <= 255
        && r.split('/').all(|c| {
            !c.is_empty()
                && c.bytes()
                    .all(|b| matches!(b, b'a'..=b'z' | b'0'..=b'9' | b'.' | b'_' | b'-'))
                && c.as_bytes()[0].is_ascii_alphanumeric()
                && c.as_bytes()[c.len() - 1].is_ascii_alphanumeric()
        })
}

fn is_tag(t: &str) -> bool {
    !t.is_empty()
        && t.len() <= 128
        && (t.as_bytes()[0].is_ascii_alphanumeric() || t.as_bytes()[0] == b'_')
        && t.bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'.' | b'-'))
}

#[cfg(test)]
mod tests {
    use super::*;

    const D: &str = "sha256:0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef";

    #[test]
    fn parses_tags_and_digests() {
        let r = Reference::parse("oci://127.0.0.1:5000/reef/patch-threshold:1.0").unwrap();
        assert_eq!(r.registry(), "127.0.0.1:5000");
        assert_eq!(r.repository(), "reef/patch-threshold");
        assert_eq!(r.tag(), Some("1.0"));
        assert!(r.is_loopback());
        let r = Reference::parse(&format!("oci://ghcr.io/org/p@{D}")).unwrap();
        assert_eq!(r.digest(), Some(D));
        assert!(!r.is_loopback());
        assert_eq!(r.to_string(), format!("oci://ghcr.io/org/p@{D}"));
        assert_eq!(r.with_tag("sha256-x.sig").tag(), Some("sha256-x.sig"));
    }

    #[test]
    fn refuses_malformed() {
        for bad in [
            "ghcr.io/org/p:1",
            "oci://ghcr.io",
            "oci://ghcr.io/Org/p:1",
            "oci://ghcr.io/org/p",
            "oci://ghcr.io/org/p@sha256:abc",
            "oci://ghcr.io/org/p:-x",
        ] {
            assert!(Reference::parse(bad).is_err(), "{bad}");
        }
    }
}
