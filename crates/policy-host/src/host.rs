//! The engine and loading: compile, check, initialise (once, where it can) and
//! pre-instantiate a plugin; the per-frame call is [`crate::plugin`].

use crate::config::PluginConfig;
use crate::error::MetadataError;
use crate::error::{FailureCause, LoadError};
use crate::plugin::{Init, Plugin};
use crate::snapshot::{self, SnapshotError};
use crate::store::{Sandbox, StoreState, Ticker};
use crate::validate::check_metadata;
use crate::wasi::{add_bounded_calls, is_allowed_wasi_import};
use crate::wit::{self, Guest, Pre, WitVersion};
use crate::{POLICY_INTERFACE, PluginMetadata, sha256_hex};
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;
use wasmtime::component::{Component, Instance, Linker};
use wasmtime::{Config, Engine, InstanceAllocationStrategy, PoolingAllocationConfig};

/// Engine-wide options (the same for every plugin of a run).
#[derive(Debug, Clone)]
pub struct HostOptions {
    /// Folder of precompiled plugins (`<sha256>-<engine>.cwasm`); `None`: compile every load.
    pub cache_dir: Option<PathBuf>,
    /// Period of the epoch ticker that enforces wall-clock budgets.
    pub epoch_tick: Duration,
    /// Use the pooling instance allocator (fast fresh instances).
    pub pooling: bool,
    /// Largest memory any plugin may be given (the pool reserves this per slot).
    pub max_memory_bytes: usize,
    /// Guest call-stack cap.
    pub max_wasm_stack: usize,
    /// Bytes of each pooled linear memory (and table) reset in place, and kept mapped, when
    /// an instance ends; the rest is reset with `madvise`. Where the kernel has
    /// `PAGEMAP_SCAN` (Linux 6.7+) only the pages the frame wrote are copied back from the
    /// image (up to this many bytes), so the next frame takes no page faults: the default
    /// there is 1 MiB (decide bench, patch-threshold: 9.8 us against 26 us with `madvise`
    /// alone). Elsewhere the first bytes of memory are reset by `memset` whether written or
    /// not, and the default is 0 (`madvise` only): a Rust plugin's memory starts with a
    /// 1 MiB stack, so a memset clears far more than a frame dirtied.
    pub keep_resident_bytes: usize,
    /// Run a pure plugin's `init` once at load and start every frame's fresh instance from
    /// the initialised image ([`crate::snapshot`]); `false`: `init` runs in every frame's
    /// instance before `decide` (what a WASI plugin always does).
    pub init_once: bool,
    /// The WIT versions of `rgs:policy` loaded plugins may export (default: every one this
    /// host knows, [`WitVersion::ALL`]); a plugin of another version is refused, naming it.
    pub wit_versions: Vec<WitVersion>,
}

impl Default for HostOptions {
    fn default() -> Self {
        HostOptions {
            cache_dir: None,
            epoch_tick: Duration::from_millis(1),
            pooling: true,
            max_memory_bytes: 256 << 20,
            max_wasm_stack: 512 << 10,
            keep_resident_bytes: if PoolingAllocationConfig::is_pagemap_scan_available() {
                1 << 20
            } else {
                0
            },
            init_once: true,
            wit_versions: WitVersion::ALL.to_vec(),
        }
    }
}

/// Owns the wasmtime engine and the epoch ticker thread; loads plugins.
///
/// Every [`Plugin`] loaded holds the ticker too: the thread runs (and wall-clock budgets
/// are enforced) as long as the host or any of its plugins lives, whatever is dropped first.
pub struct PolicyHost {
    engine: Engine,
    options: HostOptions,
    engine_key: String,
    ticker: Arc<Ticker>,
    /// The components compiled by this host, by sha256, newest last (at most
    /// [`COMPILED_KEPT`]): a plugin loaded again (other settings, `rgs plugin test`'s
    /// cases, `rgs validate`'s measurement) is not compiled again.
    compiled: std::sync::Mutex<Vec<(String, Component)>>,
}

/// How many compiled components a host keeps in memory.
const COMPILED_KEPT: usize = 8;

impl std::fmt::Debug for PolicyHost {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PolicyHost")
            .field("options", &self.options)
            .field("engine_key", &self.engine_key)
            .finish_non_exhaustive()
    }
}

impl PolicyHost {
    /// Builds the engine (fuel + epoch interruption on, component model) and starts the ticker.
    pub fn new(options: HostOptions) -> Result<PolicyHost, LoadError> {
        let mut cfg = Config::new();
        cfg.wasm_component_model(true)
            .consume_fuel(true)
            .epoch_interruption(true)
            .max_wasm_stack(options.max_wasm_stack)
            .parallel_compilation(true);
        if options.pooling {
            let mut pool = PoolingAllocationConfig::default();
            pool.total_component_instances(64)
                .total_core_instances(128)
                .total_memories(64)
                .total_tables(128)
                .max_memory_size(options.max_memory_bytes)
                .linear_memory_keep_resident(options.keep_resident_bytes)
                .table_keep_resident(options.keep_resident_bytes.min(64 << 10))
                // With a resident budget, reset only the pages a frame wrote (Linux 6.7+
                // `PAGEMAP_SCAN`), copying them back from the image and keeping them
                // mapped; elsewhere the first bytes are reset by memset as before.
                .pagemap_scan(wasmtime::Enabled::Auto);
            cfg.allocation_strategy(InstanceAllocationStrategy::Pooling(pool));
        }
        let engine = Engine::new(&cfg).map_err(LoadError::Engine)?;
        let mut h = std::collections::hash_map::DefaultHasher::new();
        engine.precompile_compatibility_hash().hash(&mut h);
        let engine_key = format!("{:016x}", h.finish());

        let ticker = Ticker::start(&engine, options.epoch_tick).map_err(LoadError::Ticker)?;
        Ok(PolicyHost {
            engine,
            options,
            engine_key,
            ticker: Arc::new(ticker),
            compiled: std::sync::Mutex::new(Vec::new()),
        })
    }

    /// The engine-settings part of the cache key.
    pub fn engine_key(&self) -> &str {
        &self.engine_key
    }

    /// Loads, checks and pre-instantiates a plugin, and probes its `init`.
    pub fn load(&self, cfg: &PluginConfig) -> Result<Plugin, LoadError> {
        let path = cfg.wasm_path.clone();
        let bytes = match &cfg.wasm_bytes {
            Some(b) => b.clone(),
            None => std::fs::read(&path)
                .map_err(|source| LoadError::Read {
                    path: path.clone(),
                    source,
                })?
                .into(),
        };
        let expected = cfg.sha256.trim().to_ascii_lowercase();
        if expected.len() != 64 || !expected.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(LoadError::BadSha256Pin {
                path,
                value: cfg.sha256.clone(),
            });
        }
        let actual = sha256_hex(&bytes);
        if actual != expected {
            return Err(LoadError::Sha256Mismatch {
                path,
                expected,
                actual,
            });
        }
        let mut plugin = self.prepare(cfg, &bytes, &actual)?;
        // The host checks the settings against the plugin's declared schema itself.
        let problems = crate::settings::problems(&plugin.metadata().settings_schema, &cfg.settings)
            .map_err(|e| LoadError::BadMetadata {
                path: path.clone(),
                problem: MetadataError::Schema(e),
            })?;
        if !problems.is_empty() {
            return Err(LoadError::SettingsRejected {
                path,
                name: plugin.metadata().name.clone(),
                problems,
            });
        }
        // `init` runs here once either way, so that bad settings or assets are refused at
        // load time; its initialised state becomes every frame's image where it can.
        let init_error = |plugin: &Plugin, cause| LoadError::Init {
            path: cfg.wasm_path.clone(),
            name: plugin.metadata().name.clone(),
            cause,
        };
        let why = if !self.options.init_once {
            "the host runs init per frame (HostOptions::init_once is off)".to_string()
        } else if plugin.sandbox() != Sandbox::Pure {
            "it imports WASI: state init leaves may hold host resources of its own store"
                .to_string()
        } else {
            match self.init_and_snapshot(&plugin, &bytes) {
                Ok(Ok(pre)) => {
                    plugin.start_initialised(pre);
                    tracing::debug!(plugin = %plugin.metadata().name, "init ran once; frames start from its snapshot");
                    return Ok(plugin);
                }
                Ok(Err(e)) => e.to_string(),
                Err(cause) => return Err(init_error(&plugin, cause)),
            }
        };
        tracing::debug!(plugin = %plugin.metadata().name, "init runs on every frame: {why}");
        let (settings, assets) = plugin.init_inputs();
        let call = plugin.run(load_budget(cfg), 0, |p, store| {
            p.init(&mut *store, settings, assets)
        });
        call.log.trace(&plugin.metadata().name, None);
        call.result.map_err(|cause| init_error(&plugin, cause))?;
        plugin.init_every_frame(why);
        Ok(plugin)
    }

    /// Runs `init` once in an instrumented instance of the (pure) plugin and builds the
    /// image every frame will start from. `Err`: `init` failed (a load error, as the
    /// cause says); `Ok(Err)`: the plugin cannot be snapshotted, and `init` is to run
    /// per frame.
    fn init_and_snapshot(
        &self,
        plugin: &Plugin,
        original: &[u8],
    ) -> Result<Result<Pre, SnapshotError>, FailureCause> {
        let path = plugin.path();
        let version = plugin.wit();
        let instrumented = match snapshot::instrument(original) {
            Ok(i) => i,
            Err(e) => return Ok(Err(e)),
        };
        let pre = |bytes: &[u8], what: &str| -> Result<Pre, SnapshotError> {
            let component = self
                .compile(path, bytes, &sha256_hex(bytes))
                .map_err(|e| SnapshotError::Failed(format!("the {what} does not compile: {e}")))?;
            let mut linker = Linker::new(&self.engine);
            version
                .add_host_imports(&mut linker)
                .and_then(|()| linker.instantiate_pre(&component))
                .and_then(|p| Pre::new(version, p))
                .map_err(|e| SnapshotError::Failed(format!("the {what} does not link: {e:#}")))
        };
        let instrumented_pre = match pre(&instrumented.wasm, "instrumented component") {
            Ok(p) => p,
            Err(e) => return Ok(Err(e)),
        };
        let (settings, assets) = plugin.init_inputs();
        let budget = load_budget(plugin.config());
        let call = plugin.run_in(
            budget,
            0,
            |store| {
                let instance_pre = instrumented_pre.instance_pre();
                let instance = instance_pre.instantiate(&mut *store)?;
                let guest = wit::guest_of(version, instance_pre, &mut *store, &instance)?;
                Ok((guest, instance))
            },
            |(p, instance): &(Guest, Instance), store| {
                if let Err(e) = p.init(&mut *store, settings, assets)? {
                    return Ok(Err(e));
                }
                // Reading the state back is the host's work, not the plugin's budget.
                let _ = store.set_fuel(plugin.config().fuel_per_call);
                store.set_epoch_deadline(plugin.deadline_ticks(budget));
                Ok(Ok(instrumented.snapshot(store, *instance)))
            },
        );
        call.log.trace(&plugin.metadata().name, None);
        Ok(call
            .result?
            .and_then(|wasm| pre(&wasm, "initialised image")))
    }

    /// Checks, compiles and asks a plugin for its metadata without calling `init`
    /// (for `rgs plugin inspect`); the file's own sha256 is not checked against a pin.
    pub fn load_metadata(&self, cfg: &PluginConfig) -> Result<(String, PluginMetadata), LoadError> {
        let bytes = std::fs::read(&cfg.wasm_path).map_err(|source| LoadError::Read {
            path: cfg.wasm_path.clone(),
            source,
        })?;
        let sha = sha256_hex(&bytes);
        let p = self.prepare(cfg, &bytes, &sha)?;
        Ok((p.wit_version().to_string(), p.metadata().clone()))
    }

    /// Everything of loading but the `init` probe.
    fn prepare(&self, cfg: &PluginConfig, bytes: &[u8], sha: &str) -> Result<Plugin, LoadError> {
        let path = cfg.wasm_path.clone();
        if !wasmparser::Parser::is_component(bytes) {
            let detail = if wasmparser::Parser::is_core_wasm(bytes) {
                "it is a core module; turn it into a component (cargo xtask plugins)".to_string()
            } else {
                format!(
                    "the file does not start with the WebAssembly component header ({} bytes: {})",
                    bytes.len(),
                    hex::encode(&bytes[..bytes.len().min(8)])
                )
            };
            return Err(LoadError::NotAComponent { path, detail });
        }
        if let Err(e) = wasmparser::Validator::new_with_features(wasmparser::WasmFeatures::all())
            .validate_all(bytes)
        {
            return Err(LoadError::NotAComponent {
                path,
                detail: format!("invalid component: {e}"),
            });
        }
        let component = self.compile(&path, bytes, sha)?;
        let (wit_version, sandbox) =
            check_world(&self.engine, &component, &path, &self.options.wit_versions)?;

        let mut linker: Linker<StoreState> = Linker::new(&self.engine);
        wit_version
            .add_host_imports(&mut linker)
            .map_err(|e| LoadError::Link {
                path: path.clone(),
                message: format!("cannot define the host interface of WIT {wit_version}: {e:#}"),
            })?;
        if sandbox == Sandbox::DenyAllWasi {
            wasmtime_wasi::p2::add_to_linker_sync(&mut linker)
                .and_then(|()| add_bounded_calls(&mut linker))
                .map_err(|e| LoadError::Link {
                    path: path.clone(),
                    message: format!("cannot set up the deny-all WASI context: {e:#}"),
                })?;
        }
        let pre = linker
            .instantiate_pre(&component)
            .and_then(|p| Pre::new(wit_version, p))
            .map_err(|e| LoadError::Link {
                path: path.clone(),
                message: format!("{e:#}"),
            })?;
        let settings = serde_json::to_string(&cfg.settings).map_err(|e| LoadError::Settings {
            path: path.clone(),
            message: e.to_string(),
        })?;
        let assets = cfg
            .assets
            .iter()
            .map(|(name, bytes)| crate::Asset {
                name: name.clone(),
                bytes: bytes.clone(),
            })
            .collect();
        let mut plugin = Plugin::new(
            pre,
            cfg,
            sha,
            wit_version,
            sandbox,
            Init::EveryFrame { settings, assets },
            Arc::clone(&self.ticker),
        );
        let call = plugin.run(load_budget(cfg), 0, |p, store| p.metadata(store).map(Ok));
        call.log.trace(&path.display().to_string(), None);
        let metadata = call.result.map_err(|cause| LoadError::Metadata {
            path: path.clone(),
            cause,
        })?;
        check_metadata(&metadata).map_err(|problem| LoadError::BadMetadata {
            path: path.clone(),
            problem,
        })?;
        plugin.set_metadata(metadata);
        Ok(plugin)
    }

    /// Compiles a component, through the components this host compiled already and the
    /// precompiled cache when there is one.
    fn compile(&self, path: &Path, bytes: &[u8], sha: &str) -> Result<Component, LoadError> {
        let compiled = || self.compiled.lock().unwrap_or_else(|e| e.into_inner());
        let known = compiled()
            .iter()
            .find(|(s, _)| s == sha)
            .map(|(_, c)| c.clone());
        if let Some(c) = known {
            return Ok(c);
        }
        // Compiled without the lock held: another plugin's load need not wait for it.
        let c = self.compile_or_read(path, bytes, sha)?;
        let mut kept = compiled();
        kept.retain(|(s, _)| s != sha);
        if kept.len() >= COMPILED_KEPT {
            kept.remove(0);
        }
        kept.push((sha.to_string(), c.clone()));
        Ok(c)
    }

    /// Compiles a component, through the precompiled cache when there is one.
    fn compile_or_read(
        &self,
        path: &Path,
        bytes: &[u8],
        sha: &str,
    ) -> Result<Component, LoadError> {
        let compile = || {
            Component::from_binary(&self.engine, bytes).map_err(|e| LoadError::Compile {
                path: path.to_path_buf(),
                message: format!("{e:#}"),
            })
        };
        let Some(dir) = &self.options.cache_dir else {
            return compile();
        };
        let file = dir.join(format!("{sha}-{}.cwasm", self.engine_key));
        let sum_file = dir.join(format!("{sha}-{}.cwasm.sha256", self.engine_key));
        if let (Ok(art), Ok(sum)) = (std::fs::read(&file), std::fs::read_to_string(&sum_file)) {
            if sha256_hex(&art) == sum.trim() {
                // SAFETY: the artifact was written by `Component::serialize` of an engine with
                // the same settings (the file name carries the engine key) and its bytes match
                // the sha256 recorded next to it when it was written, so it is not truncated
                // or altered. The cache folder belongs to the vessel's runtime.
                #[allow(unsafe_code)]
                let loaded = unsafe { Component::deserialize(&self.engine, &art) };
                match loaded {
                    Ok(c) => {
                        tracing::debug!(plugin = %path.display(), cache = %file.display(), "precompiled plugin loaded from cache");
                        return Ok(c);
                    }
                    Err(e) => {
                        tracing::warn!(plugin = %path.display(), cache = %file.display(), "ignoring unusable precompiled plugin: {e}");
                    }
                }
            } else {
                tracing::warn!(cache = %file.display(), "precompiled plugin does not match its checksum; recompiling");
            }
        }
        let component = compile()?;
        let write = || -> Result<(), CacheWriteError> {
            std::fs::create_dir_all(dir)?;
            let art = component.serialize().map_err(CacheWriteError::Serialize)?;
            let tmp = dir.join(format!(
                "{sha}-{}.cwasm.tmp{}",
                self.engine_key,
                std::process::id()
            ));
            std::fs::write(&tmp, &art)?;
            std::fs::write(&sum_file, sha256_hex(&art))?;
            std::fs::rename(&tmp, &file)?;
            Ok(())
        };
        if let Err(e) = write() {
            tracing::warn!(cache = %dir.display(), "cannot write the precompiled plugin cache: {e}");
        }
        Ok(component)
    }
}

/// Why a compiled plugin could not be written to the precompiled cache (the load goes on).
#[derive(Debug, thiserror::Error)]
enum CacheWriteError {
    /// The component could not be serialized.
    #[error("{0}")]
    Serialize(wasmtime::Error),
    /// The cache folder or a file in it could not be written.
    #[error("{0}")]
    Io(std::io::Error),
}

impl From<std::io::Error> for CacheWriteError {
    fn from(e: std::io::Error) -> Self {
        CacheWriteError::Io(e)
    }
}

/// Wall-clock budget of the load-time calls (`metadata`, the `init` probe): they are
/// off the real-time path, so at least 1 s, and never less than a frame's budget.
pub const MIN_LOAD_BUDGET: Duration = Duration::from_secs(1);

fn load_budget(cfg: &PluginConfig) -> Duration {
    cfg.time_per_call.max(MIN_LOAD_BUDGET)
}

/// Checks the component's exports (an accepted WIT version) and imports (none, the host
/// interface of its version, or WASI 0.2 only).
fn check_world(
    engine: &Engine,
    component: &Component,
    path: &Path,
    accepted: &[WitVersion],
) -> Result<(WitVersion, Sandbox), LoadError> {
    let ty = component.component_type();
    let exports: Vec<String> = ty.exports(engine).map(|(n, _)| n.to_string()).collect();
    let prefix = format!("{POLICY_INTERFACE}@");
    let mut found = None;
    let mut version = None;
    for name in &exports {
        if let Some(v) = name.strip_prefix(&prefix) {
            match WitVersion::parse(v).filter(|v| accepted.contains(v)) {
                Some(v) => version = Some(v),
                None => found = Some(v.to_string()),
            }
        }
    }
    let version = match (version, found) {
        (Some(v), _) => v,
        (None, Some(found)) => {
            return Err(LoadError::UnsupportedWitVersion {
                path: path.to_path_buf(),
                interface: POLICY_INTERFACE.to_string(),
                found,
                accepted: accepted
                    .iter()
                    .map(|v| v.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
        (None, None) => {
            return Err(LoadError::MissingExport {
                path: path.to_path_buf(),
                exports: exports.join(", "),
            });
        }
    };
    let mut sandbox = Sandbox::Pure;
    for (name, _) in ty.imports(engine) {
        if version.host_imports().contains(&name) {
            continue;
        }
        if !is_allowed_wasi_import(name) {
            return Err(LoadError::ForbiddenImport {
                path: path.to_path_buf(),
                import: name.to_string(),
            });
        }
        sandbox = Sandbox::DenyAllWasi;
    }
    Ok((version, sandbox))
}
