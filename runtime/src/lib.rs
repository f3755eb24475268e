//! The RGS runtime: load, check and plan a profile ([`plan`]), validate it ([`validate`]),
//! decide frame sets ([`decide`]), run a survey ([`run`]), re-decide an archived survey
//! analysed elsewhere ([`batch`]), replay and evaluate. The `rgs`
//! binary is a thin command-line layer over these modules.

pub mod batch;
pub mod decide;
pub mod eval;
pub mod metrics;
pub mod plan;
pub mod progress;
pub mod replay;
pub mod report;
pub mod run;
pub mod validate;

pub use rgs_profile as profile;
