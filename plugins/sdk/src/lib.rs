//! SDK for RGS decision-policy plugins.
//!
//! A policy is a pure function from a [`FrameAnalysis`] (per-patch class
//! probabilities of every camera) to a [`Decision`]. Write it as a type that
//! implements [`Policy`], then export it with [`register_policy!`]:
//!
//! ```ignore
//! use rgs_policy_sdk::{Asset, Decision, FrameAnalysis, FrameError, Level, Metadata, Policy};
//!
//! struct AlwaysNo;
//! impl Policy for AlwaysNo {
//!     type Error = FrameError;
//!     fn metadata() -> Metadata { /* ... */ }
//!     fn init(_settings: &str, _assets: Vec<Asset>) -> Result<Self, FrameError> { Ok(AlwaysNo) }
//!     fn decide(&mut self, frame: &FrameAnalysis) -> Result<Decision, FrameError> { /* ... */ }
//! }
//! rgs_policy_sdk::register_policy!(AlwaysNo);
//! ```
//!
//! The types here are plain Rust, so the policy logic compiles natively and is
//! unit-tested with `cargo test`; the WebAssembly bindings (WIT package
//! `rgs:policy@1.0.0`, in `plugins/wit/v1.0.0/`) are used only when the crate is
//! built for `wasm32-unknown-unknown` and turned into a component.

extern crate self as rgs_policy_sdk;

mod types;

pub use types::*;

/// Version of the WIT package this SDK targets.
pub const WIT_VERSION: &str = "1.0.0";

/// A decision policy. One value is created by [`Policy::init`] and asked to
/// decide frame after frame (the host may create a fresh one for every frame:
/// keep no state between frames that changes decisions).
pub trait Policy: Sized + 'static {
    /// Why `init` or `decide` failed. Its `Display` text is the whole message the host
    /// receives (the WIT functions' error string), so it quotes its cause, if it has one.
    type Error: std::fmt::Display;
    /// Static description: name, version, levels, settings schema, needs alpha.
    fn metadata() -> Metadata;
    /// Builds the policy from its settings (JSON object text) and assets.
    fn init(settings: &str, assets: Vec<Asset>) -> Result<Self, Self::Error>;
    /// Decides from one frame analysis.
    fn decide(&mut self, frame: &FrameAnalysis) -> Result<Decision, Self::Error>;
}

/// Generated guest bindings and the glue between them and [`Policy`].
/// Not part of the public API: used by [`register_policy!`].
#[doc(hidden)]
#[allow(unsafe_code, missing_debug_implementations, unused_qualifications)]
pub mod bindings {
    wit_bindgen::generate!({
        path: "../wit/v1.0.0",
        world: "plugin",
        pub_export_macro: true,
        export_macro_name: "__export_plugin",
        default_bindings_module: "::rgs_policy_sdk::bindings",
        runtime_path: "::rgs_policy_sdk::bindings::__rt_wit_bindgen::rt",
    });
    #[doc(hidden)]
    pub use wit_bindgen as __rt_wit_bindgen;

    use crate::types as t;
    use exports::rgs::policy::policy as w;

    thread_local! {
        static STATE: std::cell::RefCell<Option<Box<dyn std::any::Any>>> =
            const { std::cell::RefCell::new(None) };
    }

    impl From<t::Level> for w::Level {
        fn from(l: t::Level) -> w::Level {
            match l {
                t::Level::Patch => w::Level::Patch,
                t::Level::Image => w::Level::Image,
            }
        }
    }

    impl From<w::Level> for t::Level {
        fn from(l: w::Level) -> t::Level {
            match l {
                w::Level::Patch => t::Level::Patch,
                w::Level::Image => t::Level::Image,
            }
        }
    }

    /// `metadata` export.
    pub fn metadata<P: crate::Policy>() -> w::PluginMetadata {
        let m = P::metadata();
        w::PluginMetadata {
            name: m.name,
            version: m.version,
            levels: m.levels.into_iter().map(w::Level::from).collect(),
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

    /// `decide` export: decides with the value `init` built. The `String` error is the WIT
    /// `decide` function's `result<decision, string>`.
    pub fn decide<P: crate::Policy>(a: w::FrameAnalysis) -> Result<w::Decision, String> {
        let frame = t::FrameAnalysis {
            frame_index: a.frame_index,
            timestamp_ns: a.timestamp_ns,
            level: a.level.into(),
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
            p.decide(&frame).map_err(|e| e.to_string())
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
}

/// Exports a [`Policy`] implementation as the component's `rgs:policy/policy@1.0.0`
/// interface. Use once per plugin crate (built as a `cdylib`). On non-wasm
/// targets it expands to nothing, so the crate's unit tests run natively.
#[macro_export]
macro_rules! register_policy {
    ($policy:ty) => {
        #[cfg(target_arch = "wasm32")]
        #[allow(unsafe_code)]
        mod __rgs_policy_export {
            use super::*;
            struct Export;
            impl $crate::bindings::exports::rgs::policy::policy::Guest for Export {
                fn metadata() -> $crate::bindings::exports::rgs::policy::policy::PluginMetadata {
                    $crate::bindings::metadata::<$policy>()
                }
                fn init(
                    settings: ::std::string::String,
                    assets: ::std::vec::Vec<$crate::bindings::exports::rgs::policy::policy::Asset>,
                ) -> ::std::result::Result<(), ::std::string::String> {
                    $crate::bindings::init::<$policy>(settings, assets)
                }
                fn decide(
                    analysis: $crate::bindings::exports::rgs::policy::policy::FrameAnalysis,
                ) -> ::std::result::Result<
                    $crate::bindings::exports::rgs::policy::policy::Decision,
                    ::std::string::String,
                > {
                    $crate::bindings::decide::<$policy>(analysis)
                }
            }
            $crate::bindings::__export_plugin!(Export with_types_in $crate::bindings);
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;
    use bindings::exports::rgs::policy::policy as w;

    /// Fails `init` with settings other than `ok`, and every `decide`.
    struct Refuses;

    impl Policy for Refuses {
        type Error = FrameError;
        fn metadata() -> Metadata {
            Metadata {
                name: "refuses".to_string(),
                version: "0".to_string(),
                levels: vec![Level::Image],
                settings_schema: "{}".to_string(),
                needs_alpha: true,
            }
        }
        fn init(settings: &str, _assets: Vec<Asset>) -> Result<Self, FrameError> {
            match settings {
                "ok" => Ok(Refuses),
                _ => Err(FrameError::NoCameras),
            }
        }
        fn decide(&mut self, frame: &FrameAnalysis) -> Result<Decision, FrameError> {
            frame.require_alpha()?;
            Err(FrameError::AlphaNotFinite(f32::NAN))
        }
    }

    fn analysis(alpha: Option<f32>) -> w::FrameAnalysis {
        w::FrameAnalysis {
            frame_index: 0,
            timestamp_ns: None,
            level: w::Level::Image,
            classes: vec!["deploy".to_string()],
            alpha,
            cameras: Vec::new(),
        }
    }

    #[test]
    fn the_wit_error_string_is_the_errors_message() {
        assert_eq!(
            bindings::init::<Refuses>("no".to_string(), Vec::new()),
            Err("frame analysis has no cameras".to_string())
        );
        assert_eq!(
            bindings::decide::<Refuses>(analysis(Some(0.5))).map(|_| ()),
            Err("decide called before a successful init".to_string())
        );
        assert_eq!(
            bindings::init::<Refuses>("ok".to_string(), Vec::new()),
            Ok(())
        );
        assert_eq!(
            bindings::decide::<Refuses>(analysis(None)).map(|_| ()),
            Err("this policy needs alpha, and the frame analysis has none".to_string())
        );
        assert_eq!(
            bindings::decide::<Refuses>(analysis(Some(0.5))).map(|_| ()),
            Err("alpha is not finite (NaN)".to_string())
        );
    }

    #[test]
    fn levels_convert_both_ways() {
        for l in [Level::Patch, Level::Image] {
            assert_eq!(Level::from(w::Level::from(l)), l);
        }
        assert_eq!(
            bindings::metadata::<Refuses>().levels,
            vec![w::Level::Image]
        );
    }
}
