//! The RGS engine: what the `rgs` binary and the Python package share. Load, check and plan
//! a profile ([`plan`]; [`validate`] and [`report`] for `rgs validate`), analyse a frame set
//! through the model ([`analyse`]), decide it through the policies ([`decide`]), act and
//! record it ([`actuate`], [`timed`] drops, [`record`], [`summary`]); re-decide an archived survey analysed
//! elsewhere ([`batch`]), replay a decision log ([`replay`]) and evaluate against labels
//! ([`eval`], [`metrics`]).

pub mod actuate;
pub mod admit;
pub mod analyse;
pub mod batch;
pub mod decide;
pub mod eval;
pub mod file_report;
pub mod geometry;
pub mod metrics;
pub mod plan;
pub mod progress;
pub mod record;
pub mod replay;
pub mod report;
pub mod summary;
pub mod supply;
pub mod timed;
pub mod validate;

pub use rgs_profile as profile;
