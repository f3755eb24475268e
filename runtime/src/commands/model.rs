//! `rgs model inspect MODEL [--profile P]`: what the runtime sees of a model (inputs, outputs,
//! metadata, the providers this ONNX Runtime has) and, with a profile, the contract check.
//! Exit 0, 1 when the contract check finds an error, 2 when the model cannot be opened.

use anyhow::Result;
use rgs_infer::{InferenceConfig, Severity};
use std::path::PathBuf;
use std::process::ExitCode;

/// `rgs model ...`.
#[derive(Debug, clap::Args)]
pub struct ModelArgs {
    #[command(subcommand)]
    pub command: ModelCommand,
}

/// Subcommands of `rgs model`.
#[derive(Debug, clap::Subcommand)]
pub enum ModelCommand {
    /// Prints the model's inputs, outputs, metadata and the providers available.
    Inspect(InspectArgs),
    /// Writes a new profile that runs this model instead of the profile's own (path and
    /// sha256 pinned; the new profile must pass `rgs validate`).
    Pin(super::model_pin::PinArgs),
}

/// Arguments of `rgs model inspect`.
#[derive(Debug, clap::Args)]
pub struct InspectArgs {
    /// The ONNX model.
    pub model: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// The ONNX Runtime library (after ORT_DYLIB_PATH, before the project-local default).
    #[arg(long)]
    pub onnxruntime: Option<PathBuf>,
}

/// Runs `rgs model ...`.
pub fn run(args: &ModelArgs, cfg_from_profile: Option<InferenceConfig>) -> Result<ExitCode> {
    let a = match &args.command {
        ModelCommand::Inspect(a) => a,
        ModelCommand::Pin(p) => return super::model_pin::run(p),
    };
    let dylib = a
        .onnxruntime
        .clone()
        .or_else(|| cfg_from_profile.as_ref().and_then(|c| c.dylib_path.clone()));
    let info = match rgs_infer::describe(&a.model, dylib.as_deref()) {
        Ok(i) => i,
        Err(e) => {
            eprintln!("rgs model inspect: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    let findings = cfg_from_profile
        .as_ref()
        .map(|cfg| rgs_infer::check_contract(&info, cfg));
    if a.json {
        let v = serde_json::json!({ "model": info, "contract": findings });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!("model {}", info.path.display());
        println!("  sha256 {}", info.sha256);
        if let Some(p) = &info.producer {
            println!("  producer {p}");
        }
        for (kind, list) in [("input", &info.inputs), ("output", &info.outputs)] {
            for t in list {
                let dims: Vec<String> = t
                    .shape
                    .iter()
                    .zip(t.dim_names.iter().chain(std::iter::repeat(&String::new())))
                    .map(|(d, n)| {
                        if *d < 0 {
                            if n.is_empty() {
                                "?".to_string()
                            } else {
                                n.clone()
                            }
                        } else {
                            d.to_string()
                        }
                    })
                    .collect();
                println!(
                    "  {kind} {} {} [{}]",
                    t.name,
                    t.element_type,
                    dims.join(", ")
                );
            }
        }
        if info.metadata.is_empty() {
            println!("  metadata: none");
        }
        for (k, v) in &info.metadata {
            println!("  metadata {k} = {v}");
        }
        println!(
            "  providers available: {}",
            info.providers_available.join(", ")
        );
        println!(
            "  onnxruntime {} ({})",
            info.onnxruntime,
            info.onnxruntime_path.display()
        );
        if let Some(fs) = &findings {
            if fs.is_empty() {
                println!("  contract: ok");
            }
            for f in fs {
                println!("  contract {f}");
            }
        }
    }
    let errors = findings.is_some_and(|fs| fs.iter().any(|f| f.severity == Severity::Error));
    Ok(if errors {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
