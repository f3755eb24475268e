//! `rgs schema`: prints the profile's JSON Schema.

use anyhow::{Context, Result};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `rgs schema`.
#[derive(Debug, clap::Args)]
pub struct SchemaArgs {
    /// Write the schema to this file instead of standard output.
    #[arg(long, short)]
    pub output: Option<PathBuf>,
}

/// Runs `rgs schema`.
pub fn run(args: &SchemaArgs) -> Result<ExitCode> {
    let text = rgs::profile::schema::profile_schema_text();
    match &args.output {
        Some(p) => std::fs::write(p, text).with_context(|| format!("writing {}", p.display()))?,
        None => std::io::stdout()
            .lock()
            .write_all(text.as_bytes())
            .context("writing the schema to standard output")?,
    }
    Ok(ExitCode::SUCCESS)
}
