//! What another local page of the runtime (`rgs review`) shares with the console, so that
//! both look and answer alike: the style sheet, the embedded-asset and JSON answers, and the
//! Host allow-list middleware ([`crate::AllowedHosts`], [`check_host`]).

pub use crate::host::check as check_host;
pub use crate::reply::{asset, error, json};

/// The console's style sheet: high contrast, large type, read on a tablet in sunlight.
pub const STYLE_CSS: &str = include_str!("../assets/style.css");
