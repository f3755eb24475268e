//! WIT `rgs:policy@1.1.0` (`plugins/wit/v1.1.0`): the generated guest bindings and the glue
//! between them and [`crate::Policy`]. Not part of the public API: used by
//! [`crate::register_policy!`].

wit_bindgen::generate!({
    path: "../wit/v1.1.0",
    world: "plugin",
    pub_export_macro: true,
    export_macro_name: "__export_plugin",
    default_bindings_module: "::rgs_sdk::bindings",
    runtime_path: "::rgs_sdk::bindings::__rt_wit_bindgen::rt",
});
#[doc(hidden)]
pub use wit_bindgen as __rt_wit_bindgen;

use exports::rgs::policy::policy as w;
use rgs::policy::host;
use rgs_policy_types as t;

thread_local! {
    static STATE: std::cell::RefCell<Option<Box<dyn std::any::Any>>> =
        const { std::cell::RefCell::new(None) };
}

fn level_to_wit(l: t::Level) -> w::Level {
    match l {
        t::Level::Patch => w::Level::Patch,
        t::Level::Image => w::Level::Image,
    }
}

fn level_from_wit(l: w::Level) -> t::Level {
    match l {
        w::Level::Patch => t::Level::Patch,
        w::Level::Image => t::Level::Image,
    }
}

/// Sends a line to the host's `log` import (see [`crate::log`]).
#[cfg_attr(not(target_arch = "wasm32"), allow(dead_code))]
pub(crate) fn log(level: t::LogLevel, message: &str) {
    let level = match level {
        t::LogLevel::Debug => host::LogLevel::Debug,
        t::LogLevel::Info => host::LogLevel::Info,
        t::LogLevel::Warn => host::LogLevel::Warn,
        t::LogLevel::Error => host::LogLevel::Error,
    };
    host::log(level, message);
}

/// `metadata` export.
pub fn metadata<P: crate::Policy>() -> w::PluginMetadata {
    let m = P::metadata();
    w::PluginMetadata {
        name: m.name,
        version: m.version,
        levels: m.levels.into_iter().map(level_to_wit).collect(),
        settings_schema: m.settings_schema,
        needs_alpha: m.needs_alpha,
    }
}

/// `init` export: builds and keeps the policy value. The `String` error is the WIT
/// `init` function's `result<_, string>`.
pub fn init<P: crate::Policy>(settings: String, assets: Vec<w::Asset>) -> Result<(), String> {
    let assets = assets
        .into_iter()
        .map(|a| t::Asset {
            name: a.name,
            bytes: a.bytes,
        })
        .collect();
    let p = P::init(&settings, assets).map_err(|e| e.to_string())?;
    STATE.with(|s| *s.borrow_mut() = Some(Box::new(p)));
    Ok(())
}

/// `decide` export: decides with the value `init` built, through
/// [`crate::Policy::decide_in`]. The `String` error is the WIT `decide` function's
/// `result<decision, string>`.
pub fn decide<P: crate::Policy>(a: w::FrameAnalysis) -> Result<w::Decision, String> {
    let c = a.context;
    let context = t::FrameContext {
        position: c.position.map(|p| t::Position {
            latitude: p.latitude,
            longitude: p.longitude,
            age_ms: p.age_ms,
        }),
        speed_over_ground_mps: c.speed_over_ground_mps,
        depth_m: c.depth_m,
        altitude_m: c.altitude_m,
        latency_budget_ms: c.latency_budget_ms,
    };
    let frame = t::FrameAnalysis {
        frame_index: a.frame_index,
        timestamp_ns: a.timestamp_ns,
        level: level_from_wit(a.level),
        classes: a.classes,
        alpha: a.alpha,
        cameras: a
            .cameras
            .into_iter()
            .map(|c| t::Camera {
                id: c.id,
                side: c.side,
                rows: c.rows,
                cols: c.cols,
                probs: c.probs,
            })
            .collect(),
    };
    let d = STATE.with(|s| {
        let mut s = s.borrow_mut();
        let p = s
            .as_mut()
            .and_then(|b| b.downcast_mut::<P>())
            .ok_or_else(|| "decide called before a successful init".to_string())?;
        p.decide_in(&frame, &context).map_err(|e| e.to_string())
    })?;
    Ok(w::Decision {
        deploy: d.deploy,
        score: d.score,
        sides: d
            .sides
            .into_iter()
            .map(|s| w::SideDecision {
                side: s.side,
                deploy: s.deploy,
                score: s.score,
            })
            .collect(),
        coverage: d.coverage,
        reason: d.reason,
    })
}
