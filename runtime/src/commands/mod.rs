//! One module per `rgs` subcommand.

pub mod analyze;
pub mod bench;
pub mod doctor;
pub mod eval;
pub mod model;
pub mod model_pin;
pub mod plugin;
pub mod plugin_registry;
pub mod replay;
pub mod review;
pub mod run;
pub mod schema;
pub mod sync;
pub mod validate;

use anyhow::Result;
use rgs_engine::decide::PolicyLoadError;
use rgs_engine::file_report::FileReport;
use rgs_engine::plan::{PlanError, RunPlan};
use rgs_engine::report::{self, Format};
use rgs_profile::ProfileInput;
use std::io::IsTerminal;
use std::path::Path;

/// Loads, checks and plans the profile of a command that runs one (`-` reads standard
/// input). A profile the validator refuses stops here: its report (file:line:column, key
/// path, the line) goes to stderr as `rgs validate` prints it, and the error says so once.
pub fn plan_profile(path: &Path) -> Result<RunPlan> {
    admit_plan(rgs_engine::plan::prepare(&ProfileInput::from_arg(path)))
}

/// [`plan_profile`] for `rgs run`, which reads the cameras: their sources are checked too
/// ([`rgs_engine::plan::prepare_to_survey`]).
pub fn plan_survey(path: &Path) -> Result<RunPlan> {
    admit_plan(rgs_engine::plan::prepare_to_survey(
        &ProfileInput::from_arg(path),
    ))
}

fn admit_plan(planned: Result<RunPlan, PlanError>) -> Result<RunPlan> {
    match planned {
        Ok(plan) => {
            for w in &plan.warnings {
                tracing::warn!(profile = %plan.source, key = %w.path, "{}", w.message);
            }
            Ok(plan)
        }
        Err(PlanError::Rejected(report)) => {
            print_refusal(&report);
            Err(PlanError::Rejected(report).into())
        }
        Err(e) => Err(e.into()),
    }
}

/// A refused profile's report on stderr, as `rgs validate` prints it.
pub fn print_refusal(report: &FileReport) {
    let color = std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none();
    eprint!(
        "{}",
        report::render(Format::Human, std::slice::from_ref(report), color)
    );
}

/// The report of a profile that a later stage of the door refused (its policies: level, α,
/// settings, WIT version; [`rgs_engine::admit`]), when `e` is one: printed by `main` before
/// the error, as [`plan_profile`] prints the earlier stages' reports.
pub fn refusal_in(e: &anyhow::Error) -> Option<&FileReport> {
    use rgs_engine::eval::EvalError;
    use rgs_engine::replay::ReplayError;
    // the commands' errors wrap PolicyLoadError transparently (its text, its source), so it
    // is found by the wrapper's type, not as a cause of its own
    e.chain().find_map(|cause| {
        let policies = cause
            .downcast_ref::<PolicyLoadError>()
            .or_else(|| match cause.downcast_ref::<rgs::run::RunError>() {
                Some(rgs::run::RunError::Policies(p)) => Some(p),
                _ => None,
            })
            .or_else(|| match cause.downcast_ref::<ReplayError>() {
                Some(ReplayError::Policies(p)) => Some(p),
                _ => None,
            })
            .or_else(|| match cause.downcast_ref::<EvalError>() {
                Some(EvalError::Policies(p)) => Some(p),
                _ => None,
            });
        match policies? {
            PolicyLoadError::Refused(report) => Some(&**report),
            PolicyLoadError::Host(_) => None,
        }
    })
}

/// [`plan_profile`] and the door's plugin stage ([`rgs_engine::admit`]: the policies
/// loaded, checked against the profile, dropped) for commands that take `--profile` but
/// decide nothing (`analyze`, `bench`, `doctor`, `plugin test`): a profile that `rgs run`
/// refuses is refused by them too, with the same findings.
pub fn admitted_profile(path: &Path) -> Result<RunPlan> {
    let plan = plan_profile(path)?;
    rgs_engine::decide::Policies::load(&plan)?;
    Ok(plan)
}

/// A decision log given as a path or as the URI of a synced survey's log (`s3://...`,
/// `file://...`): the latter is fetched once into the sync cache and checked against its
/// survey's manifest.
pub fn local_log(arg: &Path) -> Result<std::path::PathBuf> {
    let text = arg.to_string_lossy();
    if !rgs_sync::is_uri(&text) {
        return Ok(arg.to_path_buf());
    }
    let local = rgs_sync::fetch(&text, &rgs_sync::cache_dir())
        .map_err(|e| anyhow::anyhow!("{text}: {e}"))?;
    tracing::info!(uri = %text, local = %local.display(), "decision log fetched");
    Ok(local)
}

/// The inference configuration of a profile, for commands that take `--profile`.
pub fn inference_from_profile(path: Option<&Path>) -> Result<Option<rgs_infer::InferenceConfig>> {
    let Some(path) = path else { return Ok(None) };
    Ok(Some(admitted_profile(path)?.inference))
}
