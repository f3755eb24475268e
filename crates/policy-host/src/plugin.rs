//! A loaded plugin and its per-frame sandboxed call: a fresh store and instance, `decide`
//! (after `init` where it runs per frame), the checks, and the fail-safe decision on a fault.

use crate::bindings::{Plugin as PluginBindings, PluginPre};
use crate::config::{FailSafe, PluginConfig};
use crate::error::FailureCause;
use crate::host::{Limits, MemoryRefused, Sandbox, StoreState, Ticker};
use crate::snapshot::InitMode;
use crate::text::{MAX_OUTPUT_LOG_BYTES, bounded};
use crate::validate::check_decision;
use crate::wasi::{DenyAllWasi, HostCallRefused};
use crate::{Asset, Decision, FrameAnalysis, PluginMetadata, SideDecision};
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
    pub(crate) pre: PluginPre<StoreState>,
    pub(crate) path: PathBuf,
    pub(crate) sha256: String,
    pub(crate) wit_version: String,
    pub(crate) sandbox: Sandbox,
    pub(crate) metadata: PluginMetadata,
    /// Whether `pre` starts initialised, or `init` (with these inputs) runs per frame.
    pub(crate) init: Init,
    pub(crate) init_mode: InitMode,
    pub(crate) cfg: PluginConfig,
    pub(crate) stats: PluginStats,
    pub(crate) consecutive_failures: u32,
    pub(crate) epoch_tick: Duration,
    /// Keeps the engine's epoch ticker running while this plugin can be called, even
    /// after the [`PolicyHost`] that loaded it is dropped.
    pub(crate) _ticker: Arc<Ticker>,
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
    /// The plugin's own description.
    pub fn metadata(&self) -> &PluginMetadata {
        &self.metadata
    }

    /// The WIT version it was accepted under.
    pub fn wit_version(&self) -> &str {
        &self.wit_version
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
    /// deny-all WASI context's generators (WASI plugins only).
    pub(crate) fn run<R>(
        &self,
        budget: Duration,
        frame_index: u64,
        f: impl FnOnce(
            &PluginBindings,
            &mut Store<StoreState>,
        ) -> wasmtime::Result<Result<R, FailureCause>>,
    ) -> Result<R, FailureCause> {
        self.run_in(budget, frame_index, |store| self.pre.instantiate(store), f)
    }

    /// [`Self::run`] on the instance `instantiate` makes in the fresh store.
    pub(crate) fn run_in<I, R>(
        &self,
        budget: Duration,
        frame_index: u64,
        instantiate: impl FnOnce(&mut Store<StoreState>) -> wasmtime::Result<I>,
        f: impl FnOnce(&I, &mut Store<StoreState>) -> wasmtime::Result<Result<R, FailureCause>>,
    ) -> Result<R, FailureCause> {
        let wasi = (self.sandbox == Sandbox::DenyAllWasi)
            .then(|| DenyAllWasi::new(self.cfg.random_seed, frame_index));
        let mut store = Store::new(
            self.pre.engine(),
            StoreState {
                limits: Limits {
                    memory_limit: self.cfg.memory_limit_bytes,
                    refused: None,
                },
                wasi,
            },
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
                result = result.map_err(|cause| cause.with_stderr(&err));
            }
        }
        // Whatever the plugin said is cut and escaped here, before it is kept or printed.
        result.map_err(FailureCause::bounded)
    }

    pub(crate) fn deadline_ticks(&self, budget: Duration) -> u64 {
        let tick = self.epoch_tick().as_nanos().max(1);
        let budget = budget.as_nanos();
        (budget.div_ceil(tick) as u64).saturating_add(1)
    }

    pub(crate) fn epoch_tick(&self) -> Duration {
        self.epoch_tick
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

    /// Decides one frame: a fresh instance (initialised, or running `init` first, see
    /// [`Self::init_mode`]), `decide`, checks. Never fails: any fault gives the fail-safe
    /// decision with its cause.
    pub fn decide(&mut self, analysis: &FrameAnalysis) -> Outcome {
        let start = Instant::now();
        let init = &self.init;
        let result = self.run(self.cfg.time_per_call, analysis.frame_index, |p, store| {
            let g = p.rgs_policy_policy();
            if let Init::EveryFrame { settings, assets } = init
                && let Err(e) = g.call_init(&mut *store, settings, assets)?
            {
                return Ok(Err(FailureCause::InitFailed(e)));
            }
            Ok(g.call_decide(&mut *store, analysis)?
                .map_err(FailureCause::PluginError))
        });
        let result = result.and_then(|mut d| {
            check_decision(&d, analysis).map_err(FailureCause::bounded)?;
            // Checked to be at most MAX_REASON_BYTES; escaped, it stays one line (and
            // is cut again should escaping have made it longer).
            if crate::text::has_control(&d.reason) {
                d.reason = bounded(&d.reason, crate::MAX_REASON_BYTES);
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
    if reason.len() > crate::MAX_REASON_BYTES {
        let mut cut = crate::MAX_REASON_BYTES;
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
