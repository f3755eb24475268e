//! `init` once per run: the initialised guest as the image of every frame's instance.
//!
//! A pure plugin (one that imports nothing) is instrumented with wasmtime's
//! pre-initializer ([`wasmtime_wizer`]): the instrumented component exports, beside the
//! policy interface, accessors of every core instance's linear memories and mutable
//! globals. The host instantiates it once, calls `init` with the profile's settings and
//! assets, reads the initialised state through the accessors, and rewrites the original
//! component so that its data segments are that memory and its globals start at their
//! initialised values. That component is compiled once; every frame then instantiates
//! it afresh (wasmtime maps the memory image copy-on-write, and the pooling allocator
//! resets the slot when the instance ends), so a frame starts from exactly the state
//! `init` left, and nothing one frame writes reaches the next.
//!
//! A plugin that imports WASI (a Python or JavaScript runtime) is not snapshotted: its
//! `init` may hold host resources (stream handles, say) that live in the store of the
//! instance it ran in and would dangle in another, so such a plugin keeps calling
//! `init` on every frame ([`InitMode::EveryFrame`]), as does a component the
//! pre-initializer cannot instrument.

use std::future::Future;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::pin::pin;
use std::task::{Context, Poll, Waker};
use wasmtime::component::{Instance, WasmList};
use wasmtime::{AsContextMut, Store};
use wasmtime_wizer::{ComponentContext, ComponentInstanceState, Wizer};

/// How a loaded plugin's `init` runs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum InitMode {
    /// Once, at load: every frame's fresh instance starts from the memory and globals
    /// `init` left (a copy-on-write image), and only `decide` runs per frame.
    Once,
    /// In every frame's fresh instance, before `decide` (the behaviour before snapshots),
    /// because the plugin cannot be snapshotted: `why` says what stood in the way.
    EveryFrame {
        /// Why the plugin is not snapshotted.
        why: String,
    },
}

impl InitMode {
    /// Short description, for inspection output and logs.
    pub fn describe(&self) -> String {
        match self {
            InitMode::Once => "once per run (fresh instances from the initialised image)".into(),
            InitMode::EveryFrame { why } => format!("on every frame ({why})"),
        }
    }
}

/// Why a plugin could not be snapshotted (it then runs `init` on every frame).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SnapshotError {
    /// The pre-initializer does not support something in the component.
    #[error("the pre-initializer cannot instrument it: {0}")]
    Unsupported(String),
    /// Reading the initialised state back from the instance failed.
    #[error("cannot read the initialised state: {0}")]
    Read(String),
    /// The pre-initializer failed on this component (a bug there, contained here).
    #[error("the pre-initializer failed: {0}")]
    Failed(String),
}

/// A component instrumented to expose its initialised state, with what the
/// pre-initializer learnt of the original to rewrite it afterwards.
pub(crate) struct Instrumented<'a> {
    wizer: Wizer,
    cx: ComponentContext<'a>,
    /// The instrumented component: the original plus the state accessors.
    pub(crate) wasm: Vec<u8>,
}

/// Instruments `original` (a valid component) for a snapshot.
pub(crate) fn instrument(original: &[u8]) -> Result<Instrumented<'_>, SnapshotError> {
    let wizer = Wizer::new();
    let (cx, wasm) = contained(|| wizer.instrument_component(original))?
        .map_err(|e| SnapshotError::Unsupported(format!("{e:#}")))?;
    Ok(Instrumented { wizer, cx, wasm })
}

impl Instrumented<'_> {
    /// The original component rewritten to start in the state `instance` (an instance of
    /// [`Self::wasm`] whose `init` returned) is in now.
    pub(crate) fn snapshot<T: Send + 'static>(
        &self,
        store: &mut Store<T>,
        instance: Instance,
    ) -> Result<Vec<u8>, SnapshotError> {
        let mut state = State {
            store,
            instance,
            error: None,
        };
        let rewritten = contained(|| {
            // Every accessor call completes synchronously, so the future is ready at its
            // first poll.
            let future = pin!(self.wizer.snapshot_component(&self.cx, &mut state));
            match future.poll(&mut Context::from_waker(Waker::noop())) {
                Poll::Ready(r) => Some(r),
                Poll::Pending => None,
            }
        })?;
        if let Some(e) = state.error {
            return Err(SnapshotError::Read(e));
        }
        match rewritten {
            Some(Ok(wasm)) => Ok(wasm),
            Some(Err(e)) => Err(SnapshotError::Failed(format!("{e:#}"))),
            None => Err(SnapshotError::Failed(
                "the snapshot did not complete synchronously".into(),
            )),
        }
    }
}

/// Runs a pre-initializer step, turning a panic in it into an error: a plugin's
/// shape must never bring the host down.
fn contained<R>(f: impl FnOnce() -> R) -> Result<R, SnapshotError> {
    catch_unwind(AssertUnwindSafe(f)).map_err(|p| {
        let what = p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "panic".to_string());
        SnapshotError::Failed(what)
    })
}

/// The instrumented instance, read through its accessor exports; the first failure is
/// kept (the pre-initializer's interface has no errors) and the snapshot discarded.
struct State<'a, T: 'static> {
    store: &'a mut Store<T>,
    instance: Instance,
    error: Option<String>,
}

impl<T: Send + 'static> State<'_, T> {
    /// Calls the accessor `func` of the exported instance `instance` (no parameters).
    fn call<R: wasmtime::component::ComponentType + wasmtime::component::Lift + 'static>(
        &mut self,
        instance: &str,
        func: &str,
    ) -> Option<R> {
        if self.error.is_some() {
            return None;
        }
        let mut store = self.store.as_context_mut();
        let result = (|| {
            let (_, iface) = self
                .instance
                .get_export(&mut store, None, instance)
                .ok_or_else(|| format!("no export `{instance}`"))?;
            let (_, f) = self
                .instance
                .get_export(&mut store, Some(&iface), func)
                .ok_or_else(|| format!("no export `{instance}#{func}`"))?;
            let f = self
                .instance
                .get_typed_func::<(), (R,)>(&mut store, f)
                .map_err(|e| format!("`{instance}#{func}`: {e:#}"))?;
            f.call(&mut store, ())
                .map(|(r,)| r)
                .map_err(|e| format!("`{instance}#{func}`: {e:#}"))
        })();
        match result {
            Ok(r) => Some(r),
            Err(e) => {
                self.error = Some(e);
                None
            }
        }
    }
}

impl<T: Send + 'static> ComponentInstanceState for State<'_, T> {
    async fn call_func_ret_list_u8(
        &mut self,
        instance: &str,
        func: &str,
        contents: impl FnOnce(&[u8]) + Send,
    ) {
        if let Some(list) = self.call::<WasmList<u8>>(instance, func) {
            contents(list.as_le_slice(&*self.store));
        }
    }

    async fn call_func_ret_s32(&mut self, instance: &str, func: &str) -> i32 {
        self.call(instance, func).unwrap_or_default()
    }

    async fn call_func_ret_s64(&mut self, instance: &str, func: &str) -> i64 {
        self.call(instance, func).unwrap_or_default()
    }

    async fn call_func_ret_f32(&mut self, instance: &str, func: &str) -> u32 {
        self.call::<f32>(instance, func)
            .map(f32::to_bits)
            .unwrap_or_default()
    }

    async fn call_func_ret_f64(&mut self, instance: &str, func: &str) -> u64 {
        self.call::<f64>(instance, func)
            .map(f64::to_bits)
            .unwrap_or_default()
    }
}
