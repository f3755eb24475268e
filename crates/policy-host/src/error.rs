//! Errors at load time and causes of per-frame failures.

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
    #[error("plugin {path}: invalid metadata: {message}")]
    BadMetadata { path: PathBuf, message: String },
    #[error("plugin {path}: settings could not be serialized: {message}")]
    Settings { path: PathBuf, message: String },
    #[error(
        "plugin {path} (`{name}`): the settings do not match the schema the plugin declares: {}",
        problems.iter().map(ToString::to_string).collect::<Vec<_>>().join("; ")
    )]
    SettingsRejected {
        path: PathBuf,
        name: String,
        problems: Vec<crate::SettingsProblem>,
    },
    #[error("plugin {path} (`{name}`): `init` refused the settings/assets: {cause}")]
    Init {
        path: PathBuf,
        name: String,
        cause: FailureCause,
    },
    #[error("policy host: {0}")]
    Engine(String),
}

/// Why one frame got the fail-safe decision.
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
}

/// Longest stderr tail quoted in a failure cause.
const STDERR_TAIL: usize = 600;

impl FailureCause {
    /// Appends the tail of what a WASI plugin wrote to stderr (a Python traceback,
    /// say) to a trap's or an error's text.
    pub(crate) fn with_stderr(self, stderr: &str) -> FailureCause {
        let stderr = stderr.trim();
        if stderr.is_empty() {
            return self;
        }
        let mut start = stderr.len().saturating_sub(STDERR_TAIL);
        while !stderr.is_char_boundary(start) {
            start += 1;
        }
        let tail = format!("{}{}", if start > 0 { "..." } else { "" }, &stderr[start..]);
        match self {
            FailureCause::Trap(m) => FailureCause::Trap(format!("{m}; plugin stderr: {tail}")),
            FailureCause::Instantiate(m) => {
                FailureCause::Instantiate(format!("{m}; plugin stderr: {tail}"))
            }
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
        }
    }
}
