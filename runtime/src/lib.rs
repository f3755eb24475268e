//! The RGS runtime: profile validation now; inference, decisions and the survey loop as
//! they land. The `rgs` binary is a thin command-line layer over these modules.

pub mod report;
pub mod validate;

pub use rgs_profile as profile;
