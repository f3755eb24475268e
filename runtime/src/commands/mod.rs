//! One module per `rgs` subcommand.

pub mod analyze;
pub mod bench;
pub mod doctor;
pub mod eval;
pub mod model;
pub mod plugin;
pub mod replay;
pub mod run;
pub mod schema;
pub mod validate;

use anyhow::Result;
use rgs_engine::plan::{PlanError, RunPlan};
use rgs_engine::report::{self, Format};
use rgs_profile::ProfileInput;
use std::io::IsTerminal;
use std::path::Path;

/// Loads, checks and plans the profile of a command that runs one (`-` reads standard
/// input). A profile the validator refuses stops here: its report (file:line:column, key
/// path, the line) goes to stderr as `rgs validate` prints it, and the error says so once.
pub fn plan_profile(path: &Path) -> Result<RunPlan> {
    match rgs_engine::plan::prepare(&ProfileInput::from_arg(path)) {
        Ok(plan) => {
            for w in &plan.warnings {
                tracing::warn!(profile = %plan.source, key = %w.path, "{}", w.message);
            }
            Ok(plan)
        }
        Err(PlanError::Rejected(report)) => {
            let color = std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none();
            eprint!(
                "{}",
                report::render(Format::Human, std::slice::from_ref(&*report), color)
            );
            Err(PlanError::Rejected(report).into())
        }
        Err(e) => Err(e.into()),
    }
}

/// The inference configuration of a profile, for commands that take `--profile`.
pub fn inference_from_profile(path: Option<&Path>) -> Result<Option<rgs_infer::InferenceConfig>> {
    let Some(path) = path else { return Ok(None) };
    Ok(Some(plan_profile(path)?.inference))
}
