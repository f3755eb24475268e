//! SDK for RGS decision-policy plugins, WIT `rgs:policy@1.1.0`.
//!
//! A policy is a pure function from a [`FrameAnalysis`] (per-patch class probabilities of
//! every camera) and its [`FrameContext`] (what the boat knew: position, speed over
//! ground, depth, altitude, the latency budget) to a [`Decision`]. Write it as a type that
//! implements [`Policy`], then export it with [`register_policy!`]:
//!
//! ```ignore
//! use rgs_sdk::{Asset, Decision, FrameAnalysis, FrameError, Level, Metadata, Policy};
//!
//! struct AlwaysNo;
//! impl Policy for AlwaysNo {
//!     type Error = FrameError;
//!     fn metadata() -> Metadata { /* ... */ }
//!     fn init(_settings: &str, _assets: Vec<Asset>) -> Result<Self, FrameError> { Ok(AlwaysNo) }
//!     fn decide(&mut self, frame: &FrameAnalysis) -> Result<Decision, FrameError> {
//!         rgs_sdk::log::info(format!("frame {}: holding", frame.frame_index));
//!         /* ... */
//!     }
//! }
//! rgs_sdk::register_policy!(AlwaysNo);
//! ```
//!
//! Settings (the JSON object text `init` gets) parse into a type of the plugin's own with
//! [`settings::parse`], whose errors name the setting and what was expected.
//!
//! The types ([`rgs_policy_types`], shared with the policy host) are plain Rust, so the
//! policy logic compiles natively and is unit-tested with `cargo test`; the WebAssembly
//! bindings (`plugins/wit/v1.1.0/`) are used only when the crate is built for
//! `wasm32-unknown-unknown` and turned into a component.
//!
//! The built-in plugins are built for the frozen WIT 1.0.0 with the frozen 1.0 SDK
//! (`rgs-policy-sdk`, `plugins/sdk/`), so that their pinned bytes never move; the host
//! runs both versions.

extern crate self as rgs_sdk;

pub mod log;
mod policy;
pub mod settings;

pub use policy::Policy;
pub use rgs_policy_types::*;
/// serde, for a settings type: `#[derive(rgs_sdk::serde::Deserialize)]` with
/// `#[serde(crate = "rgs_sdk::serde")]`, parsed by [`settings::parse`].
pub use serde;

/// Version of the WIT package this SDK builds plugins for.
pub const WIT_VERSION: &str = "1.1.0";

/// Generated guest bindings and the glue between them and [`Policy`].
/// Not part of the public API: used by [`register_policy!`].
#[doc(hidden)]
#[allow(unsafe_code, missing_debug_implementations, unused_qualifications)]
pub mod bindings;

/// Exports a [`Policy`] implementation as the component's `rgs:policy/policy@1.1.0`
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

    /// Refuses `init` with settings other than `ok`; decides from the context's speed.
    struct BySpeed;

    impl Policy for BySpeed {
        type Error = FrameError;
        fn metadata() -> Metadata {
            Metadata {
                name: "by-speed".to_string(),
                version: "0".to_string(),
                levels: vec![Level::Image],
                settings_schema: "{}".to_string(),
                needs_alpha: false,
            }
        }
        fn init(settings: &str, _assets: Vec<Asset>) -> Result<Self, FrameError> {
            match settings {
                "ok" => Ok(BySpeed),
                _ => Err(FrameError::NoCameras),
            }
        }
        fn decide(&mut self, _frame: &FrameAnalysis) -> Result<Decision, FrameError> {
            Err(FrameError::NoAlpha)
        }
        fn decide_in(
            &mut self,
            frame: &FrameAnalysis,
            context: &FrameContext,
        ) -> Result<Decision, FrameError> {
            let slow = context.speed_over_ground_mps.is_some_and(|v| v < 1.5);
            log::info(format!("frame {}: slow {slow}", frame.frame_index));
            Ok(Decision {
                deploy: slow,
                score: 0.5,
                sides: Vec::new(),
                coverage: None,
                reason: format!("sog {:?}", context.speed_over_ground_mps),
            })
        }
    }

    fn analysis(sog: Option<f32>) -> w::FrameAnalysis {
        w::FrameAnalysis {
            frame_index: 7,
            timestamp_ns: None,
            level: w::Level::Image,
            classes: vec!["deploy".to_string()],
            alpha: None,
            cameras: Vec::new(),
            context: w::FrameContext {
                position: Some(w::Position {
                    latitude: -17.5,
                    longitude: -149.8,
                    age_ms: Some(120),
                }),
                speed_over_ground_mps: sog,
                depth_m: None,
                altitude_m: None,
                latency_budget_ms: Some(900),
            },
        }
    }

    #[test]
    fn the_glue_hands_the_context_to_decide_in() {
        assert_eq!(
            bindings::init::<BySpeed>("no".to_string(), Vec::new()),
            Err("frame analysis has no cameras".to_string())
        );
        assert_eq!(
            bindings::decide::<BySpeed>(analysis(Some(1.0))).map(|_| ()),
            Err("decide called before a successful init".to_string())
        );
        assert_eq!(
            bindings::init::<BySpeed>("ok".to_string(), Vec::new()),
            Ok(())
        );
        let _ = log::take();
        let d = bindings::decide::<BySpeed>(analysis(Some(1.0))).expect("decides");
        assert!(d.deploy);
        assert_eq!(d.reason, "sog Some(1.0)");
        let d = bindings::decide::<BySpeed>(analysis(Some(2.5))).expect("decides");
        assert!(!d.deploy);
        assert_eq!(
            log::take(),
            vec![
                (LogLevel::Info, "frame 7: slow true".to_string()),
                (LogLevel::Info, "frame 7: slow false".to_string())
            ]
        );
    }

    #[test]
    fn metadata_levels_convert() {
        assert_eq!(
            bindings::metadata::<BySpeed>().levels,
            vec![w::Level::Image]
        );
        assert_eq!(bindings::metadata::<BySpeed>().name, "by-speed");
    }
}
