//! The RGS runtime: profile validation, the mapping of a profile onto inference and
//! policies, the survey loop and replay. The `rgs` binary is a thin command-line layer over
//! these modules.

pub mod eval;
pub mod metrics;
pub mod pipeline;
pub mod replay;
pub mod report;
pub mod survey;
pub mod validate;

pub use rgs_profile as profile;
