//! What can go wrong between a plugin reference and verified bytes.

use std::path::PathBuf;

/// Why a plugin could not be pushed, pulled, cached, signed or trusted.
#[derive(Debug, thiserror::Error)]
pub enum RegistryError {
    /// Not an `oci://` reference.
    #[error("`{reference}` is not a plugin reference: {why}")]
    Reference {
        /// The text as written.
        reference: String,
        /// Which rule it breaks.
        why: String,
    },
    /// A reference by tag where a digest is needed.
    #[error(
        "`{reference}` names a tag, not a digest: a profile pins its plugin as `oci://REGISTRY/REPO@sha256:DIGEST` (`rgs plugin push` prints it)"
    )]
    NotPinned {
        /// The reference.
        reference: String,
    },
    /// Offline, and the plugin is not in the cache.
    #[error(
        "`{reference}` is not in the plugin cache ({}) and the network may not be used (offline): run `rgs plugin pull {reference}` where the registry can be reached, or bring the cache",
        .cache.display()
    )]
    NotCached {
        /// The reference.
        reference: String,
        /// The cache's folder.
        cache: PathBuf,
    },
    /// The registry could not be reached or refused the request.
    #[error("registry request for `{reference}` failed: {source}")]
    Network {
        /// The reference.
        reference: String,
        /// What the client says.
        #[source]
        source: oci_client::errors::OciDistributionError,
    },
    /// Bytes that do not hash to the digest that names them (a tampered blob or manifest).
    #[error(
        "{what} of `{reference}` has digest {actual}, but {expected} was asked for: refused (tampered or corrupt)"
    )]
    DigestMismatch {
        /// The reference.
        reference: String,
        /// `the manifest`, `the plugin blob`, ...
        what: &'static str,
        /// The digest it should have.
        expected: String,
        /// The digest it has.
        actual: String,
    },
    /// A manifest that is not a plugin's.
    #[error("`{reference}` is not an RGS plugin artifact: {why}")]
    NotAPlugin {
        /// The reference.
        reference: String,
        /// What is missing or wrong.
        why: String,
    },
    /// A file of the cache, a key or a plugin could not be read or written.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A key file that is not a key this crate reads.
    #[error("{}: {why}", .path.display())]
    Key {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        why: String,
    },
    /// No signature of the plugin verifies with any trusted key.
    #[error("plugin `{plugin}` is not signed by a trusted key ({}): {why}", .keys.join(", "))]
    Untrusted {
        /// The plugin (reference or path).
        plugin: String,
        /// The keys tried.
        keys: Vec<String>,
        /// What was found instead (no signature, a signature by another key, ...).
        why: String,
    },
    /// The async runtime the client runs on could not start.
    #[error("cannot start the registry client's runtime: {0}")]
    Runtime(#[source] std::io::Error),
}
