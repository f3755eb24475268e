//! The RGS runtime: `rgs run`'s survey loop ([`run`]: frame sources, the model and the
//! policies on every frame set, dispensers, products, the live console, the service). Load,
//! check and plan, analysis, decisions and the decision records are `rgs-engine`'s, shared
//! with the Python package. The `rgs` binary is a thin command-line layer over both.

pub mod run;

pub use rgs_profile as profile;
