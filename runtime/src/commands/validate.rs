//! `rgs validate PROFILE...`: exit 0 when every profile is valid, 1 when one is not, 2 when
//! the check could not run (unreadable file, bad arguments).

use anyhow::{Context, Result};
use rgs_engine::report::{self, Format};
use rgs_engine::validate::{self, ValidateOptions};
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;

/// When to colour human output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Color {
    /// When standard output is a terminal and NO_COLOR is unset.
    Auto,
    /// Always.
    Always,
    /// Never.
    Never,
}

/// Arguments of `rgs validate`.
#[derive(Debug, clap::Args)]
pub struct ValidateArgs {
    /// Profile files or directories (every *.yaml / *.yml under them); `-` reads stdin.
    #[arg(required = true)]
    pub paths: Vec<PathBuf>,
    /// Output format.
    #[arg(long, short, value_enum, default_value_t = Format::Human)]
    pub format: Format,
    /// Colour for the human format.
    #[arg(long, value_enum, default_value_t = Color::Auto)]
    pub color: Color,
    /// Check only YAML and the profile's shape (what the JSON Schema checks); open no
    /// referenced file.
    #[arg(long)]
    pub schema_only: bool,
    /// Do not check that the cameras' folders, lists and bags exist: for a machine that is
    /// not the boat (CI, pre-commit). `rgs run` checks them at start.
    #[arg(long)]
    pub no_sources: bool,
    /// Never touch the network: an `oci://` plugin (or its signature) must already be in
    /// the plugin cache (`RGS_PLUGIN_CACHE`, else `~/.cache/rgs/plugins`). `RGS_OFFLINE=1`
    /// does the same for every command.
    #[arg(long)]
    pub offline: bool,
    /// The ONNX Runtime library for the model checks (after ORT_DYLIB_PATH, before the
    /// project-local default).
    #[arg(long)]
    pub onnxruntime: Option<PathBuf>,
}

/// Runs `rgs validate`.
pub fn run(args: &ValidateArgs) -> Result<ExitCode> {
    let inputs = match validate::expand_inputs(&args.paths) {
        Ok(i) => i,
        Err(e) => {
            eprintln!("rgs validate: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    let opts = ValidateOptions {
        schema_only: args.schema_only,
        ort_dylib: args.onnxruntime.clone(),
        no_sources: args.no_sources,
        offline: args.offline,
    };
    let mut reports = Vec::with_capacity(inputs.len());
    // Each distinct model and plugin is checked once per run (keyed by sha256).
    let mut cache = validate::CheckCache::default();
    for input in &inputs {
        match validate::validate_input(input, &opts, &mut cache) {
            Ok(report) => reports.push(report),
            Err(e) => {
                eprintln!("rgs validate: {e}");
                return Ok(ExitCode::from(2));
            }
        }
    }
    let loads = cache.loads;
    tracing::info!(
        profiles = reports.len(),
        models_described = loads.models,
        sessions_built = loads.sessions,
        plugins_loaded = loads.plugins,
        "validate: checks done"
    );
    let color = match args.color {
        Color::Always => true,
        Color::Never => false,
        Color::Auto => std::io::stdout().is_terminal() && std::env::var_os("NO_COLOR").is_none(),
    };
    let text = report::render(args.format, &reports, color);
    std::io::stdout()
        .lock()
        .write_all(text.as_bytes())
        .context("writing the report")?;
    Ok(if reports.iter().all(|r| r.is_valid()) {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
