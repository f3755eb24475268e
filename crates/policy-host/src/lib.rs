//! RGS policy host: loads decision-policy plugins (WebAssembly components of
//! the WIT package `rgs:policy`, see `plugins/wit/`) and runs them sandboxed.
//!
//! - A plugin is pinned by sha256 (mismatch refused), compiled once (with a
//!   precompiled cache keyed by sha256 + engine settings), pre-instantiated,
//!   and every frame runs in a fresh `Store` with a memory cap, a wall-clock
//!   epoch deadline and a fuel budget. `init` runs once per load: a pure plugin's
//!   fresh instances start from the memory image it left ([`snapshot`],
//!   copy-on-write), so nothing one frame does reaches the next and no frame pays
//!   for `init` again; a WASI plugin runs `init` in every frame's instance.
//!   A plugin built with the SDK imports
//!   nothing; one with a language runtime (Python via componentize-py, JS via
//!   jco) may import WASI 0.2 only, answered by a deny-all context ([`wasi`]):
//!   no files, no network, no environment, a fixed clock, seeded randomness, and
//!   every host call bounded in size so that none outlasts the deadline.
//! - The epoch ticker that enforces the wall-clock budget runs as long as the host
//!   or any plugin it loaded lives (each [`Plugin`] holds it).
//! - Plugin-supplied text is bounded at the host boundary ([`text`]): a reason is at
//!   most [`MAX_REASON_BYTES`], the text of a failure cause at most [`MAX_CAUSE_BYTES`],
//!   with control characters escaped, so nothing a plugin says can forge a log line.
//! - Every fault (trap, timeout, fuel, memory refusal, `Err`, malformed
//!   decision) becomes the profile's fail-safe decision, with a typed
//!   [`FailureCause`], logged with `tracing` and counted; after N consecutive
//!   failures the [`Outcome`] raises its alarm flag.
//!
//! ```no_run
//! use rgs_policy_host::{PolicyHost, HostOptions, PluginConfig};
//! let host = PolicyHost::new(HostOptions::default()).unwrap();
//! let cfg = PluginConfig::new("plugins/dist/patch-threshold.wasm", "<sha256 hex>");
//! let mut plugin = host.load(&cfg).unwrap();
//! # let analysis: rgs_policy_host::FrameAnalysis = todo!();
//! let outcome = plugin.decide(&analysis);
//! println!("{} ({})", outcome.decision.deploy, outcome.decision.reason);
//! ```

pub mod cases;
mod config;
mod error;
mod host;
mod inspect;
pub mod log;
mod plugin;
mod python;
pub mod scaffold;
mod settings;
pub mod snapshot;
mod store;
pub mod text;
mod validate;
pub mod wasi;
mod wit;

pub use config::{FailSafe, PluginConfig};
pub use error::{FailureCause, LoadError, MetadataError};
pub use host::{HostOptions, PolicyHost};
pub use inspect::{Inspection, inspect_file};
pub use plugin::{Outcome, Plugin, PluginStats};
pub use settings::{SchemaError, SettingsProblem};
pub use snapshot::{InitMode, SnapshotError};
pub use store::Sandbox;
pub use text::MAX_CAUSE_BYTES;
pub use validate::{MAX_NAME_BYTES, MAX_REASON_BYTES, ProfileCheckError};
pub use wit::{WitVersion, is_host_import};

/// WIT package versions of `rgs:policy` this host accepts, oldest first (those of
/// [`WitVersion::ALL`]).
pub const ACCEPTED_WIT_VERSIONS: &[&str] = &["1.0.0", "1.1.0"];

/// Name of the exported interface, without version.
pub const POLICY_INTERFACE: &str = "rgs:policy/policy";

/// The plugin-facing types, the host's own (shared with the SDK): each WIT version's
/// generated types are converted to and from these in its module.
pub use rgs_policy_types::{
    Asset, Camera, Decision, FrameAnalysis, FrameContext, Level, LogLevel, Metadata, Position,
    SideDecision,
};

/// A plugin's description of itself.
pub type PluginMetadata = Metadata;

/// Lowercase name of a level, as profiles and cases write it.
pub fn level_name(l: Level) -> &'static str {
    match l {
        Level::Patch => "patch",
        Level::Image => "image",
    }
}

/// A core module that could not be made a component: the encoder's message, with its
/// causes.
#[derive(Debug, thiserror::Error)]
#[error("cannot make a component of the core module: {reason}")]
pub struct ComponentizeError {
    reason: String,
}

/// Wraps a core module built with the SDK (it carries wit-bindgen's
/// `component-type` section) into a component.
pub fn componentize(core: &[u8]) -> Result<Vec<u8>, ComponentizeError> {
    wit_component::ComponentEncoder::default()
        .module(core)
        .and_then(|e| e.validate(true).encode())
        .map_err(|e| ComponentizeError {
            reason: format!("{e:#}"),
        })
}

/// sha256 of `bytes`, lowercase hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    hex::encode(sha2::Sha256::digest(bytes))
}
