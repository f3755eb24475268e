//! The manifest: every file of a synced survey with its size and sha256, and the profile,
//! model and plugins that produced it, by hash. Written last: a survey whose manifest is
//! remote is complete.

use serde::{Deserialize, Serialize};

/// The manifest format this runtime writes and reads.
pub const MANIFEST_FORMAT: u32 = 1;

/// The manifest's object name under the survey's prefix.
pub const MANIFEST_NAME: &str = "manifest.json";

/// One file of the survey folder.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Entry {
    /// Its path in the survey folder (`/`-separated), and under the survey's prefix.
    pub path: String,
    /// Its size in bytes.
    pub bytes: u64,
    /// Its sha256 (hex).
    pub sha256: String,
}

/// What produced the survey, stored once by content under `blobs/sha256/`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Asset {
    /// `profile`, `model`, `plugin:primary`, `plugin:NAME` (a shadow).
    pub role: String,
    /// Its local name when synced.
    pub name: String,
    /// Its size in bytes.
    pub bytes: u64,
    /// Its sha256 (hex): the object `blobs/sha256/<sha256>` beside the surveys.
    pub sha256: String,
}

/// A synced survey.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// [`MANIFEST_FORMAT`].
    pub format: u32,
    /// The survey's name (its folder's name, and its prefix at the destination).
    pub survey: String,
    /// When it was written, ms since the Unix epoch.
    pub written_at_ms: u64,
    /// Whether the decision log had ended (its run wrote its end line) when synced.
    pub log_ended: bool,
    /// The survey's files, by path.
    pub files: Vec<Entry>,
    /// The profile, model and plugins.
    #[serde(default)]
    pub assets: Vec<Asset>,
}

impl Manifest {
    /// The entry for `path`.
    pub fn entry(&self, path: &str) -> Option<&Entry> {
        self.files.iter().find(|e| e.path == path)
    }
}
