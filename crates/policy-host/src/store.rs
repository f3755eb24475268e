//! What every frame's fresh store carries and the host enforces on it: the memory cap (a
//! refused growth is remembered as the trap's cause, the largest memory asked for as the
//! call's peak), the deny-all WASI context of a plugin that imports WASI, the export in
//! flight, and the epoch ticker that turns wall-clock budgets into deadlines.

use crate::log::PolicyLog;
use crate::wasi::DenyAllWasi;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;
use wasmtime::Engine;

/// The thread that advances the engine's epoch every tick (the unit of store deadlines). It
/// stops when dropped.
pub(crate) struct Ticker {
    tick: Duration,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl Ticker {
    /// Starts advancing `engine`'s epoch every `tick`.
    pub(crate) fn start(engine: &Engine, tick: Duration) -> std::io::Result<Ticker> {
        let stop = Arc::new(AtomicBool::new(false));
        let (engine, stopped) = (engine.clone(), stop.clone());
        let handle = std::thread::Builder::new()
            .name("rgs-policy-epoch".to_string())
            .spawn(move || {
                while !stopped.load(Ordering::Relaxed) {
                    std::thread::sleep(tick);
                    engine.increment_epoch();
                }
            })?;
        Ok(Ticker {
            tick,
            stop,
            handle: Some(handle),
        })
    }

    /// The period of the epoch.
    pub(crate) fn tick(&self) -> Duration {
        self.tick
    }
}

impl Drop for Ticker {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// What a plugin's imports ask of the host.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sandbox {
    /// It imports nothing but the host's own interface of its WIT version (plugins built
    /// with the SDK: WIT 1.1's `log`): no WASI at all.
    Pure,
    /// It imports WASI 0.2 interfaces only (a Python or JavaScript runtime): it runs
    /// in the deny-all WASI context of [`crate::wasi`].
    DenyAllWasi,
}

impl Sandbox {
    /// Lowercase name, for inspection output.
    pub fn name(self) -> &'static str {
        match self {
            Sandbox::Pure => "pure (no WASI imports)",
            Sandbox::DenyAllWasi => {
                "deny-all WASI 0.2 (no files, no network, fixed clock, seeded random)"
            }
        }
    }
}

/// An export of `rgs:policy/policy` the host calls.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Export {
    Metadata,
    Init,
    Decide,
}

impl Export {
    /// Its WIT name.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Export::Metadata => "metadata",
            Export::Init => "init",
            Export::Decide => "decide",
        }
    }
}

/// Per-store state: the memory cap and, for WASI plugins, their deny-all context.
pub(crate) struct StoreState {
    pub(crate) limits: Limits,
    pub(crate) wasi: Option<DenyAllWasi>,
    /// What the plugin logged through `host.log` (WIT 1.1) in this store.
    pub(crate) log: PolicyLog,
    /// The export called last in this store (the one in flight when it trapped).
    pub(crate) calling: Option<Export>,
}

impl StoreState {
    /// A store's state: memory capped at `memory_limit` bytes, and the WASI context of a
    /// plugin that imports WASI.
    pub(crate) fn new(memory_limit: usize, wasi: Option<DenyAllWasi>) -> StoreState {
        StoreState {
            limits: Limits {
                memory_limit,
                refused: None,
                peak: 0,
            },
            wasi,
            log: PolicyLog::default(),
            calling: None,
        }
    }
}

impl wasmtime_wasi::WasiView for StoreState {
    fn ctx(&mut self) -> wasmtime_wasi::WasiCtxView<'_> {
        // Only the linker of a WASI plugin calls this, and its stores always carry a
        // context; a fresh deny-all one is the safe answer should that ever change.
        let w = self.wasi.get_or_insert_with(|| DenyAllWasi::new(0, 0));
        wasmtime_wasi::WasiCtxView {
            ctx: &mut w.ctx,
            table: &mut w.table,
        }
    }
}

/// The memory cap of one store, and the largest memory asked for in it.
pub(crate) struct Limits {
    pub(crate) memory_limit: usize,
    /// Set when a growth was refused (the trap's cause).
    pub(crate) refused: Option<(usize, usize)>,
    /// The largest size in bytes any one linear memory of the store was created with or
    /// asked to grow to, refused or not: what the cap (per memory) is compared with.
    pub(crate) peak: usize,
}

/// A memory growth past the cap (the error the limiter raises).
#[derive(Debug)]
pub(crate) struct MemoryRefused {
    pub(crate) requested: usize,
    pub(crate) limit: usize,
}

impl std::fmt::Display for MemoryRefused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "memory growth to {} bytes refused (cap {} bytes)",
            self.requested, self.limit
        )
    }
}

impl std::error::Error for MemoryRefused {}

impl wasmtime::ResourceLimiter for Limits {
    fn memory_growing(
        &mut self,
        _current: usize,
        desired: usize,
        _maximum: Option<usize>,
    ) -> wasmtime::Result<bool> {
        // Called when a memory is created too (from 0 to its initial size).
        self.peak = self.peak.max(desired);
        if desired > self.memory_limit {
            self.refused = Some((desired, self.memory_limit));
            return Err(wasmtime::Error::new(MemoryRefused {
                requested: desired,
                limit: self.memory_limit,
            }));
        }
        Ok(true)
    }

    fn table_growing(
        &mut self,
        _current: usize,
        desired: usize,
        _maximum: Option<usize>,
    ) -> wasmtime::Result<bool> {
        Ok(desired <= 100_000)
    }
}
