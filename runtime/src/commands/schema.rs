//! `rgs schema`: prints the profile's JSON Schema, or its key-by-key reference.

use anyhow::{Context, Result, bail};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `rgs schema`.
#[derive(Debug, clap::Args)]
pub struct SchemaArgs {
    /// Write to this file instead of standard output. With `--reference` and a file that
    /// holds the reference's marks (`docs/operators.md`), only the text between them is
    /// replaced.
    #[arg(long, short)]
    pub output: Option<PathBuf>,
    /// The key-by-key reference of a profile (Markdown, generated from the schema) instead
    /// of the schema itself.
    #[arg(long)]
    pub reference: bool,
}

/// Runs `rgs schema`.
pub fn run(args: &SchemaArgs) -> Result<ExitCode> {
    let text = if args.reference {
        rgs::profile::reference::profile_reference()
    } else {
        rgs::profile::schema::profile_schema_text()
    };
    match &args.output {
        Some(p) if args.reference && p.exists() => {
            let doc =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            let Some(new) = rgs::profile::reference::splice(&doc, &text) else {
                bail!(
                    "{} has no `{}` ... `{}` marks to put the reference between",
                    p.display(),
                    rgs::profile::reference::BEGIN_MARK,
                    rgs::profile::reference::END_MARK
                );
            };
            std::fs::write(p, new).with_context(|| format!("writing {}", p.display()))?
        }
        Some(p) => std::fs::write(p, text).with_context(|| format!("writing {}", p.display()))?,
        None => std::io::stdout()
            .lock()
            .write_all(text.as_bytes())
            .context("writing to standard output")?,
    }
    Ok(ExitCode::SUCCESS)
}
