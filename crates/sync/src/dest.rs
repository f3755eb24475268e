//! Where a survey goes: `s3://BUCKET[/PREFIX]` (AWS S3 or any S3-compatible store), or a
//! local or network folder (`file:///PATH` or a plain path).
//!
//! Credentials come from the usual places, never from a profile: the environment
//! (`AWS_ACCESS_KEY_ID`, `AWS_SECRET_ACCESS_KEY`, `AWS_SESSION_TOKEN`, `AWS_REGION`,
//! `AWS_ENDPOINT_URL` for an S3-compatible server), else the shared credentials file
//! (`AWS_SHARED_CREDENTIALS_FILE`, default `~/.aws/credentials`, profile `AWS_PROFILE` or
//! `default`).

use object_store::ObjectStore;
use object_store::path::Path as ObjectPath;
use std::path::PathBuf;
use std::sync::Arc;

/// Why a destination cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum DestinationError {
    /// The URI's scheme is not one this build writes to.
    #[error(
        "`{0}`: not a destination rgs sync writes to (s3://BUCKET/PREFIX, file:///PATH or a folder)"
    )]
    Scheme(String),
    /// `s3://` without a bucket.
    #[error("`{0}`: no bucket (s3://BUCKET/PREFIX)")]
    NoBucket(String),
    /// The object store client could not be built (credentials, endpoint).
    #[error("`{uri}`: {source}")]
    Store {
        /// The destination.
        uri: String,
        /// Why.
        #[source]
        source: object_store::Error,
    },
    /// The local folder could not be created.
    #[error("{path}: {source}")]
    Folder {
        /// The folder.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// An open destination: the store, the prefix under it, and how to name its objects.
#[derive(Debug, Clone)]
pub struct Destination {
    /// The store.
    pub store: Arc<dyn ObjectStore>,
    /// Every object goes under this prefix.
    pub prefix: ObjectPath,
    /// `s3://bucket` or `file:///path`, for messages.
    pub base: String,
}

impl Destination {
    /// Opens `uri` (builds the client; touches no network yet).
    pub fn open(uri: &str) -> Result<Destination, DestinationError> {
        if let Some(rest) = uri.strip_prefix("s3://") {
            let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
            if bucket.is_empty() {
                return Err(DestinationError::NoBucket(uri.to_string()));
            }
            let store = s3(bucket).map_err(|source| DestinationError::Store {
                uri: uri.to_string(),
                source,
            })?;
            return Ok(Destination {
                store: Arc::new(store),
                prefix: ObjectPath::from(prefix.trim_matches('/')),
                base: format!("s3://{bucket}"),
            });
        }
        let folder = match uri.strip_prefix("file://") {
            Some(p) => PathBuf::from(p),
            None if uri.contains("://") => return Err(DestinationError::Scheme(uri.to_string())),
            None => PathBuf::from(uri),
        };
        std::fs::create_dir_all(&folder).map_err(|source| DestinationError::Folder {
            path: folder.clone(),
            source,
        })?;
        let store =
            object_store::local::LocalFileSystem::new_with_prefix(&folder).map_err(|source| {
                DestinationError::Store {
                    uri: uri.to_string(),
                    source,
                }
            })?;
        Ok(Destination {
            store: Arc::new(store),
            prefix: ObjectPath::default(),
            base: format!("file://{}", folder.display()),
        })
    }

    /// The object `rel` (`/`-separated) under the prefix.
    pub fn object(&self, rel: &str) -> ObjectPath {
        let mut p = self.prefix.clone();
        for part in rel.split('/').filter(|s| !s.is_empty()) {
            p = p.clone().join(part);
        }
        p
    }

    /// The object's URL, for messages.
    pub fn url(&self, path: &ObjectPath) -> String {
        format!("{}/{}", self.base, path)
    }
}

/// An S3 client for `bucket` from the environment and the shared credentials file.
fn s3(bucket: &str) -> Result<object_store::aws::AmazonS3, object_store::Error> {
    use object_store::aws::AmazonS3Builder;
    // One TLS crypto provider for the process (ring, as the registry client: aws-lc-rs, which
    // rustls prefers for post-quantum key exchange, is a C build of minutes); a second
    // install is refused, harmlessly.
    #[allow(deprecated)]
    let _ = rustls::crypto::ring::default_provider().install_default();
    let mut b = AmazonS3Builder::from_env().with_bucket_name(bucket);
    let env = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
    if env("AWS_ACCESS_KEY_ID").is_none()
        && let Some(c) = shared_credentials()
    {
        b = b
            .with_access_key_id(c.key_id)
            .with_secret_access_key(c.secret);
        if let Some(t) = c.token {
            b = b.with_token(t);
        }
    }
    if env("AWS_REGION").is_none() && env("AWS_DEFAULT_REGION").is_none() {
        b = b.with_region("us-east-1");
    }
    if let Some(e) = env("AWS_ENDPOINT_URL").or_else(|| env("AWS_ENDPOINT")) {
        // An S3-compatible server named by the operator: plain http is theirs to choose.
        b = b
            .with_endpoint(&e)
            .with_allow_http(e.starts_with("http://"));
    }
    b.build()
}

struct Credentials {
    key_id: String,
    secret: String,
    token: Option<String>,
}

/// The profile's keys from the shared credentials file, when it has them.
fn shared_credentials() -> Option<Credentials> {
    let path = std::env::var_os("AWS_SHARED_CREDENTIALS_FILE")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".aws/credentials")))?;
    let text = std::fs::read_to_string(path).ok()?;
    let profile = std::env::var("AWS_PROFILE").unwrap_or_else(|_| "default".to_string());
    parse_credentials(&text, &profile)
}

fn parse_credentials(text: &str, profile: &str) -> Option<Credentials> {
    let mut in_profile = false;
    let (mut key_id, mut secret, mut token) = (None, None, None);
    for line in text.lines().map(str::trim) {
        if line.starts_with('#') || line.starts_with(';') || line.is_empty() {
            continue;
        }
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            in_profile = name.trim() == profile;
            continue;
        }
        if !in_profile {
            continue;
        }
        if let Some((k, v)) = line.split_once('=') {
            let v = v.trim().to_string();
            match k.trim() {
                "aws_access_key_id" => key_id = Some(v),
                "aws_secret_access_key" => secret = Some(v),
                "aws_session_token" => token = Some(v),
                _ => {}
            }
        }
    }
    Some(Credentials {
        key_id: key_id?,
        secret: secret?,
        token,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_named_profile_of_a_credentials_file() {
        let text = "[default]\naws_access_key_id = A\naws_secret_access_key = B\n\n[boat]\n# the boat's\naws_access_key_id=C\naws_secret_access_key=D\naws_session_token = E\n";
        let c = parse_credentials(text, "boat").expect("boat");
        assert_eq!((c.key_id.as_str(), c.secret.as_str()), ("C", "D"));
        assert_eq!(c.token.as_deref(), Some("E"));
        let d = parse_credentials(text, "default").expect("default");
        assert_eq!(d.key_id, "A");
        assert!(parse_credentials(text, "other").is_none());
    }

    #[test]
    fn uris_name_a_bucket_and_prefix_or_a_folder() {
        assert!(matches!(
            Destination::open("gs://x"),
            Err(DestinationError::Scheme(_))
        ));
        assert!(matches!(
            Destination::open("s3:///x"),
            Err(DestinationError::NoBucket(_))
        ));
        let dir = tempfile::tempdir().expect("tmp");
        let d = Destination::open(&dir.path().display().to_string()).expect("folder");
        assert_eq!(d.object("a/b.jpg").to_string(), "a/b.jpg");
    }
}
