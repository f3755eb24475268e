//! Errors at load time and causes of per-frame failures.

use crate::settings::{SchemaError, SettingsProblem};
use crate::store::Export;
use crate::text::{MAX_CAUSE_BYTES, bounded, bounded_tail, has_control};
use std::path::PathBuf;
use std::time::Duration;

/// Why a plugin could not be loaded. Each names the file.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("plugin {path}: cannot read the file: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("plugin {path}: the pinned sha256 `{value}` is not 64 hex digits")]
    BadSha256Pin { path: PathBuf, value: String },
    #[error(
        "plugin {path}: sha256 mismatch: the profile pins {expected}, the file has {actual}; refusing to load it"
    )]
    Sha256Mismatch {
        path: PathBuf,
        expected: String,
        actual: String,
    },
    #[error("plugin {path}: not a WebAssembly component: {detail}")]
    NotAComponent { path: PathBuf, detail: String },
    #[error("plugin {path}: the component does not compile: {message}")]
    Compile { path: PathBuf, message: String },
    #[error(
        "plugin {path}: exports {interface}@{found}, a WIT version this host does not accept (accepted: {accepted})"
    )]
    UnsupportedWitVersion {
        path: PathBuf,
        interface: String,
        found: String,
        accepted: String,
    },
    #[error(
        "plugin {path}: does not export the interface rgs:policy/policy (its exports: [{exports}])"
    )]
    MissingExport { path: PathBuf, exports: String },
    #[error(
        "plugin {path}: imports `{import}`; policy plugins may import nothing but WASI 0.2 (wasi:io, wasi:clocks, wasi:random, wasi:cli, wasi:filesystem, wasi:sockets), which the host answers with a deny-all context"
    )]
    ForbiddenImport { path: PathBuf, import: String },
    #[error("plugin {path}: cannot be instantiated: {message}")]
    Link { path: PathBuf, message: String },
    #[error("plugin {path}: `metadata` failed: {cause}")]
    Metadata { path: PathBuf, cause: FailureCause },
    #[error("plugin {path}: invalid metadata: {problem}")]
    BadMetadata {
        path: PathBuf,
        problem: MetadataError,
    },
    #[error("plugin {path}: settings could not be serialized: {message}")]
    Settings { path: PathBuf, message: String },
    #[error(
        "plugin {path} (`{name}`): the settings do not match the schema the plugin declares: {}",
        problems.iter().map(ToString::to_string).collect::<Vec<_>>().join("; ")
    )]
    SettingsRejected {
        path: PathBuf,
        name: String,
        problems: Vec<SettingsProblem>,
    },
    #[error("plugin {path} (`{name}`): `init` refused the settings/assets: {cause}")]
    Init {
        path: PathBuf,
        name: String,
        cause: FailureCause,
    },
    #[error("policy host: cannot build the wasmtime engine: {0}")]
    Engine(wasmtime::Error),
    #[error("policy host: cannot start the epoch ticker: {0}")]
    Ticker(std::io::Error),
}

/// What is wrong with the metadata a plugin gives about itself.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MetadataError {
    /// Its name or version is empty, longer than `max` bytes or holds control characters
    /// (`value` is escaped and cut).
    #[error("{what} `{value}` must be 1 to {max} bytes of text without control characters")]
    Name {
        what: &'static str,
        value: String,
        max: usize,
    },
    /// It lists no level.
    #[error("supports no classifier level")]
    NoLevel,
    /// Its settings schema is unusable.
    #[error(transparent)]
    Schema(#[from] SchemaError),
}

/// Why one frame got the fail-safe decision.
///
/// The text a cause carries from the plugin (an `Err`, a trap message, the end of its
/// stderr) is at most [`MAX_CAUSE_BYTES`] bytes with control characters escaped, as the
/// host returns it: its `Display` is one line, whatever the plugin wrote.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FailureCause {
    #[error("exceeded its time budget of {budget:?} (epoch deadline)")]
    Timeout { budget: Duration },
    #[error("ran out of fuel (budget {fuel} units per frame)")]
    FuelExhausted { fuel: u64 },
    #[error("memory refused: wanted {requested} bytes, cap is {limit} bytes")]
    MemoryLimit { requested: usize, limit: usize },
    #[error("stack overflow (call stack exhausted)")]
    StackOverflow,
    #[error("trapped: {0}")]
    Trap(String),
    #[error("`init` returned an error: {0}")]
    InitFailed(String),
    #[error("`decide` returned an error: {0}")]
    PluginError(String),
    #[error("malformed decision: {0}")]
    Malformed(String),
    #[error("could not be instantiated: {0}")]
    Instantiate(String),
    /// A WASI host call asked for more than the deny-all context gives in one call
    /// (see [`crate::wasi`]): it is refused with a trap, since a host call cannot be
    /// interrupted by the epoch deadline.
    #[error("host call refused: {0}")]
    HostLimit(String),
    /// A Python plugin (componentize-py) trapped on an uncaught exception or a returned
    /// value of the wrong type: what its stderr says, in its terms (the export, the
    /// exception or the type, the plugin's `file:line`, the traceback's last frames; see
    /// `crates/policy-host/src/python.rs`).
    #[error("{0}")]
    Python(String),
}

/// Longest stderr tail quoted in a failure cause (escaped).
const STDERR_TAIL: usize = 600;

impl FailureCause {
    /// What a WASI plugin wrote to stderr, added to a trap's or an error's text: a trap of
    /// a Python plugin in `calling` becomes [`FailureCause::Python`], read from its
    /// traceback; otherwise the tail of stderr is appended. Both parts are escaped and
    /// bounded, the whole within [`MAX_CAUSE_BYTES`].
    pub(crate) fn with_stderr(self, stderr: &str, calling: Option<Export>) -> FailureCause {
        let stderr = stderr.trim();
        if stderr.is_empty() {
            return self;
        }
        if let (FailureCause::Trap(_), Some(export)) = (&self, calling)
            && let Some(explained) = crate::python::explain(export, stderr)
        {
            return FailureCause::Python(explained);
        }
        let tail = bounded_tail(stderr, STDERR_TAIL);
        let head = |m: &str| bounded(m, MAX_CAUSE_BYTES - STDERR_TAIL - 32);
        match self {
            FailureCause::Trap(m) => {
                FailureCause::Trap(format!("{}; plugin stderr: {tail}", head(&m)))
            }
            FailureCause::Instantiate(m) => {
                FailureCause::Instantiate(format!("{}; plugin stderr: {tail}", head(&m)))
            }
            other => other,
        }
    }

    /// The same cause with its text (plugin-supplied, or quoting the plugin) escaped and
    /// cut to [`MAX_CAUSE_BYTES`].
    pub(crate) fn bounded(self) -> FailureCause {
        let b = |m: String| {
            if m.len() <= MAX_CAUSE_BYTES && !has_control(&m) {
                m
            } else {
                bounded(&m, MAX_CAUSE_BYTES)
            }
        };
        match self {
            FailureCause::Trap(m) => FailureCause::Trap(b(m)),
            FailureCause::InitFailed(m) => FailureCause::InitFailed(b(m)),
            FailureCause::PluginError(m) => FailureCause::PluginError(b(m)),
            FailureCause::Malformed(m) => FailureCause::Malformed(b(m)),
            FailureCause::Instantiate(m) => FailureCause::Instantiate(b(m)),
            FailureCause::HostLimit(m) => FailureCause::HostLimit(b(m)),
            FailureCause::Python(m) => FailureCause::Python(b(m)),
            other => other,
        }
    }

    /// Short stable name of the kind of failure (for counters and logs).
    pub fn kind(&self) -> &'static str {
        match self {
            FailureCause::Timeout { .. } => "timeout",
            FailureCause::FuelExhausted { .. } => "fuel",
            FailureCause::MemoryLimit { .. } => "memory",
            FailureCause::StackOverflow => "stack_overflow",
            FailureCause::Trap(_) => "trap",
            FailureCause::InitFailed(_) => "init_error",
            FailureCause::PluginError(_) => "decide_error",
            FailureCause::Malformed(_) => "malformed",
            FailureCause::Instantiate(_) => "instantiate",
            FailureCause::HostLimit(_) => "host_limit",
            FailureCause::Python(_) => "python",
        }
    }
}
