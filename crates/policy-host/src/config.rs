//! What a profile fixes for one plugin.

use std::path::PathBuf;
use std::time::Duration;

/// The decision given when a plugin fails.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FailSafe {
    /// Do not deploy (the normal choice: a device is never wasted on a fault).
    #[default]
    NoDeploy,
    /// Deploy (for programmes where a missed site costs more than a device).
    Deploy,
}

/// One plugin as a profile pins and limits it.
#[derive(Debug, Clone)]
pub struct PluginConfig {
    /// Path of the component (`.wasm`); read only when `wasm_bytes` is `None`.
    pub wasm_path: PathBuf,
    /// The component's bytes, already read (and verified by the caller against its pin):
    /// when given, the host checks the pin against these bytes and runs them, and the file
    /// is not opened again, so what was hashed is what runs.
    pub wasm_bytes: Option<std::sync::Arc<[u8]>>,
    /// Expected sha256 of the file, lowercase or uppercase hex (64 digits).
    pub sha256: String,
    /// Settings handed to `init` (serialized as JSON text); usually an object.
    pub settings: serde_json::Value,
    /// Named blobs handed to `init` (e.g. network weights).
    pub assets: Vec<(String, Vec<u8>)>,
    /// Cap on the plugin's linear memory, in bytes.
    pub memory_limit_bytes: usize,
    /// Wall-clock budget of one frame (`decide`, after `init` where that runs per frame,
    /// see [`crate::InitMode`]), enforced by epoch interruption. `init` at load gets at
    /// least 1 s.
    pub time_per_call: Duration,
    /// Deterministic budget of one frame (`decide`, after `init` where that runs per
    /// frame), in wasmtime fuel units; `init` at load gets as much.
    pub fuel_per_call: u64,
    /// The decision given on any fault.
    pub fail_safe: FailSafe,
    /// Failures in a row after which the outcome raises its alarm.
    pub max_consecutive_failures: u32,
    /// Seed of the deny-all WASI context's random generators (WASI plugins only),
    /// mixed with the frame index: the same frame always sees the same bytes.
    pub random_seed: u64,
}

impl PluginConfig {
    /// A config with the defaults: empty settings, no assets, 64 MiB memory,
    /// 50 ms and 100 M fuel per frame, fail-safe no-deploy, alarm after 3 failures,
    /// random seed 0.
    pub fn new(wasm_path: impl Into<PathBuf>, sha256: impl Into<String>) -> Self {
        PluginConfig {
            wasm_path: wasm_path.into(),
            wasm_bytes: None,
            sha256: sha256.into(),
            settings: serde_json::Value::Object(Default::default()),
            assets: Vec::new(),
            memory_limit_bytes: 64 << 20,
            time_per_call: Duration::from_millis(50),
            fuel_per_call: 100_000_000,
            fail_safe: FailSafe::NoDeploy,
            max_consecutive_failures: 3,
            random_seed: 0,
        }
    }
}
