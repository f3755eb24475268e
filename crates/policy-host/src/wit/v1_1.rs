//! WIT `rgs:policy@1.1.0` (`plugins/wit/v1.1.0`): its generated bindings, their conversions
//! to the host's types, and the host interface (`host.log`).

use crate::log::PolicyLog;
use crate::store::StoreState;
use rgs_policy_types as t;
use wasmtime::component::{Linker, WasmStr};
use wasmtime::{Store, StoreContextMut};

#[allow(missing_debug_implementations, unused_qualifications)]
mod bindings {
    wasmtime::component::bindgen!({
        path: "../../plugins/wit/v1.1.0",
        world: "plugin",
    });
}

use bindings::exports::rgs::policy::policy as w;
use bindings::rgs::policy::host::LogLevel;
pub(crate) use bindings::{Plugin, PluginIndices};

/// The pre-instantiated world.
pub(crate) type Pre = bindings::PluginPre<StoreState>;

/// The import name of the host interface.
pub(crate) const HOST_INTERFACE: &str = "rgs:policy/host@1.1.0";

shared_since_v1_0!();

fn analysis(a: &t::FrameAnalysis, c: &t::FrameContext) -> w::FrameAnalysis {
    w::FrameAnalysis {
        frame_index: a.frame_index,
        timestamp_ns: a.timestamp_ns,
        level: level_to_wit(a.level),
        classes: a.classes.clone(),
        alpha: a.alpha,
        cameras: cameras(&a.cameras),
        context: w::FrameContext {
            position: c.position.map(|p| w::Position {
                latitude: p.latitude,
                longitude: p.longitude,
                age_ms: p.age_ms,
            }),
            speed_over_ground_mps: c.speed_over_ground_mps,
            depth_m: c.depth_m,
            altitude_m: c.altitude_m,
            latency_budget_ms: c.latency_budget_ms,
        },
    }
}

pub(crate) fn decide(
    g: &Plugin,
    store: &mut Store<StoreState>,
    a: &t::FrameAnalysis,
    c: &t::FrameContext,
) -> wasmtime::Result<Result<t::Decision, crate::FailureCause>> {
    Ok(g.rgs_policy_policy()
        .call_decide(store, &analysis(a, c))?
        .map(decision)
        .map_err(crate::FailureCause::PluginError))
}

/// Defines `host.log`: the message is read from the guest's memory in place and only its
/// first [`crate::log::MAX_LOG_MESSAGE_BYTES`] are copied (escaped), so a plugin cannot
/// make the host allocate what it likes; past [`crate::log::MAX_LOG_LINES`] lines a call
/// only counts.
pub(crate) fn add_host(linker: &mut Linker<StoreState>) -> wasmtime::Result<()> {
    linker.instance(HOST_INTERFACE)?.func_wrap(
        "log",
        |mut store: StoreContextMut<'_, StoreState>, (level, message): (LogLevel, WasmStr)| {
            let level = match level {
                LogLevel::Debug => t::LogLevel::Debug,
                LogLevel::Info => t::LogLevel::Info,
                LogLevel::Warn => t::LogLevel::Warn,
                LogLevel::Error => t::LogLevel::Error,
            };
            if store.data().log.is_full() {
                store.data_mut().log.count_dropped();
                return Ok(());
            }
            let text = PolicyLog::bounded_message(&message.to_str(&store)?);
            store.data_mut().log.push(level, text);
            Ok(())
        },
    )
}
