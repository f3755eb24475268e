//! WIT `rgs:policy@1.0.0` (`plugins/wit/v1.0.0`, frozen): its generated bindings and their
//! conversions to the host's types. Frozen with its WIT: a 1.0 plugin's bytes in, the
//! same calls out, whatever later versions add.

use crate::store::StoreState;
use rgs_policy_types as t;
use wasmtime::Store;

#[allow(missing_debug_implementations, unused_qualifications)]
mod bindings {
    wasmtime::component::bindgen!({
        path: "../../plugins/wit/v1.0.0",
        world: "plugin",
    });
}

use bindings::exports::rgs::policy::policy as w;
pub(crate) use bindings::{Plugin, PluginIndices};

/// The pre-instantiated world.
pub(crate) type Pre = bindings::PluginPre<StoreState>;

shared_since_v1_0!();

fn analysis(a: &t::FrameAnalysis) -> w::FrameAnalysis {
    w::FrameAnalysis {
        frame_index: a.frame_index,
        timestamp_ns: a.timestamp_ns,
        level: level_to_wit(a.level),
        classes: a.classes.clone(),
        alpha: a.alpha,
        cameras: cameras(&a.cameras),
    }
}

pub(crate) fn decide(
    g: &Plugin,
    store: &mut Store<StoreState>,
    a: &t::FrameAnalysis,
) -> wasmtime::Result<Result<t::Decision, crate::FailureCause>> {
    Ok(g.rgs_policy_policy()
        .call_decide(store, &analysis(a))?
        .map(decision)
        .map_err(crate::FailureCause::PluginError))
}
