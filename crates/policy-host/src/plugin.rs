//! A loaded plugin and its per-frame sandboxed call: a fresh store and instance, `decide`
//! (after `init` where it runs per frame), the checks, and the fail-safe decision on a fault.

use crate::config::{FailSafe, PluginConfig};
use crate::error::FailureCause;
use crate::log::PolicyLog;
use crate::snapshot::InitMode;
use crate::store::{MemoryRefused, Sandbox, StoreState, Ticker};
use crate::text::{MAX_OUTPUT_LOG_BYTES, bounded, has_control};
use crate::validate::{MAX_REASON_BYTES, ProfileCheckError, check_decision};
use crate::wasi::{DenyAllWasi, HostCallRefused};
use crate::wit::{Guest, Pre, WitVersion};
use crate::{
    Asset, Decision, FrameAnalysis, FrameContext, Level, PluginMetadata, SideDecision, level_name,
};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};
use wasmtime::{Store, Trap};

/// Counters of one plugin.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PluginStats {
    pub frames: u64,
    pub failures: u64,
    /// Failures by [`FailureCause::kind`].
    pub by_kind: BTreeMap<&'static str, u64>,
}

/// What one frame gave.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The decision to act on (the fail-safe one when `fail_safe`).
    pub decision: Decision,
    /// Whether `decision` is the fail-safe decision.
    pub fail_safe: bool,
    /// Why the plugin failed, when it did.
    pub cause: Option<FailureCause>,
    /// Wall-clock time of the whole call (instantiation, `init` where it runs per frame,
    /// `decide`, checks).
    pub latency: Duration,
    /// Failures in a row up to and including this frame.
    pub consecutive_failures: u32,
    /// Raised when `consecutive_failures` reached the profile's limit: report loudly.
    pub alarm: bool,
    /// What the plugin logged (WIT 1.1 `host.log`) in this frame's call, bounded.
    pub log: PolicyLog,
    /// The largest size in bytes any one linear memory of this frame's instance was created
    /// with or asked to grow to (refused or not): what `decision.limits.memory_mib` caps.
    pub peak_memory_bytes: usize,
}

/// What one call in a fresh store gave.
pub(crate) struct Call<R> {
    pub(crate) result: Result<R, FailureCause>,
    /// What the plugin logged in that store.
    pub(crate) log: PolicyLog,
    /// The largest memory it asked for ([`Outcome::peak_memory_bytes`]).
    pub(crate) peak_memory_bytes: usize,
}

/// What a frame's fresh instance starts from.
pub(crate) enum Init {
    /// The image `init` left at load: a frame runs `decide` only.
    Once,
    /// The plugin's own image: a frame runs `init` with these inputs, then `decide`.
    EveryFrame {
        settings: String,
        assets: Vec<Asset>,
    },
}

impl Init {
    /// The inputs of `init` (empty once the plugin is initialised).
    pub(crate) fn settings_and_assets(&self) -> (&str, &[Asset]) {
        match self {
            Init::Once => ("", &[]),
            Init::EveryFrame { settings, assets } => (settings, assets),
        }
    }
}

/// A loaded, checked, pre-instantiated plugin.
pub struct Plugin {
    pre: Pre,
    path: PathBuf,
    sha256: String,
    wit_version: WitVersion,
    sandbox: Sandbox,
    metadata: PluginMetadata,
    /// Whether `pre` starts initialised, or `init` (with these inputs) runs per frame.
    init: Init,
    init_mode: InitMode,
    cfg: PluginConfig,
    stats: PluginStats,
    consecutive_failures: u32,
    /// The engine's epoch ticker: its period turns budgets into deadlines, and holding it
    /// keeps it running while this plugin can be called, even after the
    /// [`crate::PolicyHost`] that loaded it is dropped.
    ticker: Arc<Ticker>,
}

impl std::fmt::Debug for Plugin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Plugin")
            .field("path", &self.path)
            .field("sha256", &self.sha256)
            .field("wit_version", &self.wit_version)
            .field("sandbox", &self.sandbox)
            .field("init_mode", &self.init_mode)
            .field("metadata", &self.metadata)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl Plugin {
    /// A pre-instantiated component `cfg` names, accepted under `wit_version` with what its
    /// imports ask (`sandbox`), before its first call: its metadata is not asked yet, and
    /// `init` (with `init`'s inputs) runs in every frame's instance until
    /// [`Self::start_initialised`].
    pub(crate) fn new(
        pre: Pre,
        cfg: &PluginConfig,
        sha256: &str,
        wit_version: WitVersion,
        sandbox: Sandbox,
        init: Init,
        ticker: Arc<Ticker>,
    ) -> Plugin {
        Plugin {
            pre,
            path: cfg.wasm_path.clone(),
            sha256: sha256.to_string(),
            wit_version,
            sandbox,
            metadata: PluginMetadata {
                name: String::new(),
                version: String::new(),
                levels: Vec::new(),
                settings_schema: String::new(),
                needs_alpha: false,
            },
            init,
            init_mode: InitMode::EveryFrame {
                why: "not initialised yet".to_string(),
            },
            cfg: cfg.clone(),
            stats: PluginStats::default(),
            consecutive_failures: 0,
            ticker,
        }
    }

    /// Sets the metadata the plugin gave (checked).
    pub(crate) fn set_metadata(&mut self, metadata: PluginMetadata) {
        self.metadata = metadata;
    }

    /// From now on every frame's instance starts from `pre`, the image `init` left: a frame
    /// runs `decide` only.
    pub(crate) fn start_initialised(&mut self, pre: Pre) {
        self.pre = pre;
        self.init = Init::Once;
        self.init_mode = InitMode::Once;
    }

    /// `init` stays in every frame's instance, for the reason given.
    pub(crate) fn init_every_frame(&mut self, why: String) {
        self.init_mode = InitMode::EveryFrame { why };
    }

    /// The inputs of `init` (empty once the plugin is initialised).
    pub(crate) fn init_inputs(&self) -> (&str, &[Asset]) {
        self.init.settings_and_assets()
    }

    /// The component file.
    pub(crate) fn path(&self) -> &std::path::Path {
        &self.path
    }

    /// The plugin's own description.
    pub fn metadata(&self) -> &PluginMetadata {
        &self.metadata
    }

    /// The WIT version it was accepted under (`1.1.0`).
    pub fn wit_version(&self) -> &'static str {
        self.wit_version.as_str()
    }

    /// The WIT version it was accepted under.
    pub fn wit(&self) -> WitVersion {
        self.wit_version
    }

    /// What its imports ask of the host (none, or the deny-all WASI context).
    pub fn sandbox(&self) -> Sandbox {
        self.sandbox
    }

    /// Whether `init` ran once at load (frames start from its image) or runs per frame.
    pub fn init_mode(&self) -> &InitMode {
        &self.init_mode
    }

    /// sha256 of the component file.
    pub fn sha256(&self) -> &str {
        &self.sha256
    }

    /// The config it was loaded with.
    pub fn config(&self) -> &PluginConfig {
        &self.cfg
    }

    /// Counters so far.
    pub fn stats(&self) -> &PluginStats {
        &self.stats
    }

    /// Runs `f` on a fresh instance in a fresh, limited store; `frame_index` seeds the
    /// deny-all WASI context's generators (WASI plugins only). Returns what the plugin
    /// logged in that store and the largest memory it asked for beside the result.
    pub(crate) fn run<R>(
        &self,
        budget: Duration,
        frame_index: u64,
        f: impl FnOnce(&Guest, &mut Store<StoreState>) -> wasmtime::Result<Result<R, FailureCause>>,
    ) -> Call<R> {
        self.run_in(budget, frame_index, |store| self.pre.instantiate(store), f)
    }

    /// [`Self::run`] on the instance `instantiate` makes in the fresh store.
    pub(crate) fn run_in<I, R>(
        &self,
        budget: Duration,
        frame_index: u64,
        instantiate: impl FnOnce(&mut Store<StoreState>) -> wasmtime::Result<I>,
        f: impl FnOnce(&I, &mut Store<StoreState>) -> wasmtime::Result<Result<R, FailureCause>>,
    ) -> Call<R> {
        let wasi = (self.sandbox == Sandbox::DenyAllWasi)
            .then(|| DenyAllWasi::new(self.cfg.random_seed, frame_index));
        let mut store = Store::new(
            self.pre.engine(),
            StoreState::new(self.cfg.memory_limit_bytes, wasi),
        );
        store.limiter(|s| &mut s.limits);
        // Fuel is enabled on the engine, so this cannot fail.
        let _ = store.set_fuel(self.cfg.fuel_per_call);
        store.set_epoch_deadline(self.deadline_ticks(budget));
        store.epoch_deadline_trap();
        let result = instantiate(&mut store)
            .map_err(|e| (true, e))
            .and_then(|inst| f(&inst, &mut store).map_err(|e| (false, e)));
        let mut result = match result {
            Ok(r) => r,
            Err((instantiating, e)) => Err(self.classify(&store, instantiating, budget, e)),
        };
        if let Some(w) = &store.data().wasi {
            let (out, err) = w.output();
            let name = &self.metadata.name;
            if !out.is_empty() {
                tracing::debug!(plugin = %name, frame = frame_index, "plugin stdout: {}", bounded(out.trim_end(), MAX_OUTPUT_LOG_BYTES));
            }
            if !err.is_empty() {
                tracing::debug!(plugin = %name, frame = frame_index, "plugin stderr: {}", bounded(err.trim_end(), MAX_OUTPUT_LOG_BYTES));
                let calling = store.data().calling;
                result = result.map_err(|cause| cause.with_stderr(&err, calling));
            }
        }
        let log = std::mem::take(&mut store.data_mut().log);
        // Whatever the plugin said is cut and escaped here, before it is kept or printed.
        Call {
            result: result.map_err(FailureCause::bounded),
            log,
            peak_memory_bytes: store.data().limits.peak,
        }
    }

    pub(crate) fn deadline_ticks(&self, budget: Duration) -> u64 {
        let tick = self.epoch_tick().as_nanos().max(1);
        let budget = budget.as_nanos();
        (budget.div_ceil(tick) as u64).saturating_add(1)
    }

    pub(crate) fn epoch_tick(&self) -> Duration {
        self.ticker.tick()
    }

    pub(crate) fn classify(
        &self,
        store: &Store<StoreState>,
        instantiating: bool,
        budget: Duration,
        e: wasmtime::Error,
    ) -> FailureCause {
        if let Some((requested, limit)) = store.data().limits.refused {
            return FailureCause::MemoryLimit { requested, limit };
        }
        if let Some(m) = e.downcast_ref::<MemoryRefused>() {
            return FailureCause::MemoryLimit {
                requested: m.requested,
                limit: m.limit,
            };
        }
        if let Some(h) = e.downcast_ref::<HostCallRefused>() {
            return FailureCause::HostLimit(h.0.clone());
        }
        match e.downcast_ref::<Trap>() {
            Some(Trap::Interrupt) => FailureCause::Timeout { budget },
            Some(Trap::OutOfFuel) => FailureCause::FuelExhausted {
                fuel: self.cfg.fuel_per_call,
            },
            Some(Trap::StackOverflow) => FailureCause::StackOverflow,
            Some(t) => FailureCause::Trap(t.to_string()),
            None if instantiating => FailureCause::Instantiate(format!("{e:#}")),
            None => FailureCause::Trap(format!("{e:#}")),
        }
    }

    /// What `rgs validate` checks of a profile's use of this plugin (settings were
    /// already validated by the plugin's `init` at load).
    pub fn check_profile(&self, level: Level, alpha: Option<f32>) -> Result<(), ProfileCheckError> {
        let m = self.metadata();
        if !m.levels.contains(&level) {
            return Err(ProfileCheckError::Level {
                plugin: m.name.clone(),
                level: level_name(level),
                supported: m
                    .levels
                    .iter()
                    .map(|l| level_name(*l))
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
        match alpha {
            None if m.needs_alpha => Err(ProfileCheckError::AlphaMissing {
                plugin: m.name.clone(),
            }),
            Some(a) if !(0.0..=1.0).contains(&a) => Err(ProfileCheckError::AlphaRange {
                plugin: m.name.clone(),
                alpha: a,
            }),
            _ => Ok(()),
        }
    }

    /// [`Self::decide_in`] with no context (nothing known of the boat).
    pub fn decide(&mut self, analysis: &FrameAnalysis) -> Outcome {
        self.decide_in(analysis, &FrameContext::default())
    }

    /// Decides one frame set: a fresh instance (initialised, or running `init` first, see
    /// [`Self::init_mode`]), `decide` (given `context` from WIT 1.1 on), checks. Never
    /// fails: any fault gives the fail-safe decision with its cause. What the plugin
    /// logged is in the outcome (and written to `tracing`).
    pub fn decide_in(&mut self, analysis: &FrameAnalysis, context: &FrameContext) -> Outcome {
        let start = Instant::now();
        let init = &self.init;
        let call = self.run(self.cfg.time_per_call, analysis.frame_index, |g, store| {
            if let Init::EveryFrame { settings, assets } = init
                && let Err(e) = g.init(&mut *store, settings, assets)?
            {
                return Ok(Err(e));
            }
            g.decide(&mut *store, analysis, context)
        });
        let Call {
            result,
            log,
            peak_memory_bytes,
        } = call;
        log.trace(&self.metadata.name, Some(analysis.frame_index));
        let result = result.and_then(|mut d| {
            check_decision(&d, analysis).map_err(FailureCause::bounded)?;
            // Checked to be at most MAX_REASON_BYTES; escaped, it stays one line (and
            // is cut again should escaping have made it longer).
            if has_control(&d.reason) {
                d.reason = bounded(&d.reason, MAX_REASON_BYTES);
            }
            Ok(d)
        });
        let latency = start.elapsed();
        self.stats.frames += 1;
        match result {
            Ok(decision) => {
                self.consecutive_failures = 0;
                Outcome {
                    decision,
                    fail_safe: false,
                    cause: None,
                    latency,
                    consecutive_failures: 0,
                    alarm: false,
                    log,
                    peak_memory_bytes,
                }
            }
            Err(cause) => {
                self.stats.failures += 1;
                *self.stats.by_kind.entry(cause.kind()).or_insert(0) += 1;
                self.consecutive_failures = self.consecutive_failures.saturating_add(1);
                let n = self.consecutive_failures;
                let alarm = n >= self.cfg.max_consecutive_failures.max(1);
                let name = &self.metadata.name;
                if alarm {
                    tracing::error!(
                        plugin = %name, frame = analysis.frame_index, kind = cause.kind(),
                        consecutive = n,
                        "POLICY PLUGIN FAILING: {n} frames in a row got the fail-safe decision; last cause: {cause}"
                    );
                } else {
                    tracing::warn!(
                        plugin = %name, frame = analysis.frame_index, kind = cause.kind(),
                        "policy plugin failed, fail-safe decision used: {cause}"
                    );
                }
                Outcome {
                    decision: fail_safe_decision(self.cfg.fail_safe, analysis, &cause),
                    fail_safe: true,
                    cause: Some(cause),
                    latency,
                    consecutive_failures: n,
                    alarm,
                    log,
                    peak_memory_bytes,
                }
            }
        }
    }
}

/// The decision given on a fault: the same answer for the vessel and every side.
pub fn fail_safe_decision(
    fs: FailSafe,
    analysis: &FrameAnalysis,
    cause: &FailureCause,
) -> Decision {
    let deploy = fs == FailSafe::Deploy;
    let score = if deploy { 1.0 } else { 0.0 };
    let mut sides: Vec<SideDecision> = Vec::new();
    for c in &analysis.cameras {
        if !sides.iter().any(|s| s.side == c.side) {
            sides.push(SideDecision {
                side: c.side.clone(),
                deploy,
                score,
            });
        }
    }
    if sides.len() < 2 {
        sides.clear();
    }
    let mut reason = format!(
        "fail-safe ({}): {cause}",
        if deploy { "deploy" } else { "no deploy" }
    );
    if reason.len() > MAX_REASON_BYTES {
        let mut cut = MAX_REASON_BYTES;
        while !reason.is_char_boundary(cut) {
            cut -= 1;
        }
        reason.truncate(cut);
    }
    Decision {
        deploy,
        score,
        sides,
        coverage: None,
        reason,
    }
}
