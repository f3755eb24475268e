//! One module per `rgs` subcommand.

pub mod analyze;
pub mod bench;
pub mod eval;
pub mod model;
pub mod plugin;
pub mod replay;
pub mod run;
pub mod schema;
pub mod validate;

use anyhow::{Context, Result, bail};
use std::path::Path;

/// Reads and parses a profile for a command that needs one (errors name the file and
/// point at `rgs validate`).
pub fn load_profile(path: &Path) -> Result<rgs_profile::Profile> {
    let src =
        rgs_profile::read_file(path).with_context(|| format!("reading {}", path.display()))?;
    let text = match src.text {
        Ok(t) => t,
        Err(d) => bail!("{}: {}", path.display(), d.message),
    };
    let parsed = rgs_profile::parse(&text).map_err(|d| {
        let at = d
            .position
            .map(|p| format!(":{}:{}", p.line, p.column))
            .unwrap_or_default();
        anyhow::anyhow!(
            "{}{at}: {} (run `rgs validate {}` for every problem)",
            path.display(),
            d.message,
            path.display()
        )
    })?;
    Ok(parsed.profile)
}

/// The inference configuration of a profile, for commands that take `--profile`.
pub fn inference_from_profile(path: Option<&Path>) -> Result<Option<rgs_infer::InferenceConfig>> {
    let Some(path) = path else { return Ok(None) };
    let profile = load_profile(path)?;
    let base = path.parent().unwrap_or(Path::new("."));
    Ok(Some(rgs::pipeline::inference_config(&profile, base)))
}
