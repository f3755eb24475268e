//! `rgs sync`: a survey off the boat, verified.
//!
//! A survey folder (the decision log, overlays, frame copies, products) and what produced it
//! (the profile, the model and the plugins, stored by their sha256) go to object storage
//! ([`dest`]: `s3://BUCKET/PREFIX`, or a local or network folder) through `object_store`.
//! Every file's sha256 goes into a [`manifest`], which is uploaded last: a survey with a
//! manifest is complete. A re-run sends only what is missing or differs ([`upload`]: a local
//! journal of what was sent and the remote listing); a large file goes up in parts. `verify`
//! re-reads every remote object and checks its sha256; `prune` deletes local copies of
//! exactly what was verified, never the decision log of a survey still open ([`verify`]).
//! A synced decision log is read straight from its URI through a verified local copy
//! ([`fetch`]).

pub mod dest;
pub mod fetch;
pub mod manifest;
pub mod upload;
pub mod verify;

pub use dest::{Destination, DestinationError};
pub use fetch::{cache_dir, fetch, is_uri};
pub use manifest::{Asset, Entry, Manifest};
pub use upload::{AssetBytes, SyncOptions, SyncReport, sync};
pub use verify::{PruneReport, VerifyReport, prune, verify};

use std::path::PathBuf;

/// What went wrong with a sync.
#[derive(Debug, thiserror::Error)]
pub enum SyncError {
    /// The destination is not one this build can write to.
    #[error(transparent)]
    Destination(#[from] DestinationError),
    /// A local file could not be read.
    #[error("{path}: {source}")]
    Local {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The object store refused or failed.
    #[error("{url}: {source}")]
    Remote {
        /// The object.
        url: String,
        /// Why.
        #[source]
        source: object_store::Error,
    },
    /// The remote manifest is not one this runtime wrote.
    #[error("{url}: not an RGS sync manifest: {why}")]
    Manifest {
        /// Where it is.
        url: String,
        /// Why.
        why: String,
    },
    /// The survey folder holds no decision log.
    #[error("{0}: no decision log (decisions.jsonl) here: not a survey folder")]
    NotASurvey(PathBuf),
    /// The async runtime could not start.
    #[error("the I/O runtime could not start: {0}")]
    Runtime(#[source] std::io::Error),
}

/// The name the decision log has in a survey folder.
pub const DECISION_LOG: &str = "decisions.jsonl";
