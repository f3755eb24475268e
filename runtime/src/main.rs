//! `rgs`: the Reef Guidance System command-line tool.

mod commands;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Reef Guidance System: from reef camera frames to coral-device drop decisions.
#[derive(Debug, Parser)]
#[command(name = "rgs", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Check operational profiles (schema, meaning, referenced files).
    Validate(commands::validate::ValidateArgs),
    /// Print the JSON Schema of the profile format.
    Schema(commands::schema::SchemaArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Validate(a) => commands::validate::run(a),
        Command::Schema(a) => commands::schema::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("rgs: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
