//! The plugin-facing types of RGS decision policies: what a policy is given (a
//! [`FrameAnalysis`] and its [`FrameContext`]), what it answers ([`Decision`]), how it
//! describes itself ([`Metadata`]) and what it may log ([`LogLevel`]).
//!
//! Plain Rust, independent of any WIT version: the policy host (`rgs-policy-host`)
//! converts each WIT version's generated types to and from these (one module per
//! version), and the SDK (`rgs-sdk`) hands them to a policy. A type a WIT version lacks
//! is given empty (a 1.0 plugin gets no context).
//!
//! The types of WIT 1.0 are those of the frozen 1.0 SDK (`plugins/sdk/src/types.rs`,
//! compiled here as [`v1_0`] and re-exported): one text, so the two cannot drift.

#[path = "../../sdk/src/types.rs"]
pub mod v1_0;

pub use v1_0::*;

/// A position fix (WIT 1.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Position {
    /// Degrees, north positive (WGS 84).
    pub latitude: f64,
    /// Degrees, east positive (WGS 84).
    pub longitude: f64,
    /// Milliseconds between the fix and the frame set's capture time, when known.
    pub age_ms: Option<u64>,
}

/// What the boat knew when a frame set was taken (WIT 1.1; a 1.0 plugin is given none).
/// Each part is `None` when unknown.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameContext {
    /// Where the frame set was taken (GPS, or the frames' own EXIF tags).
    pub position: Option<Position>,
    /// Speed over ground, m/s.
    pub speed_over_ground_mps: Option<f32>,
    /// Water depth under the boat, metres.
    pub depth_m: Option<f32>,
    /// Camera height above the seabed, metres.
    pub altitude_m: Option<f32>,
    /// Milliseconds from capture to the moment the spot leaves the view.
    pub latency_budget_ms: Option<u32>,
}

/// Severity of a line a policy logs (WIT 1.1 `host.log`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum LogLevel {
    /// Detail for the researcher.
    Debug,
    /// What the policy is doing.
    Info,
    /// Something the operator should notice.
    Warn,
    /// Something wrong (the decision still stands).
    Error,
}

impl LogLevel {
    /// Lowercase name, as the decision log writes it.
    pub fn as_str(self) -> &'static str {
        match self {
            LogLevel::Debug => "debug",
            LogLevel::Info => "info",
            LogLevel::Warn => "warn",
            LogLevel::Error => "error",
        }
    }
}
