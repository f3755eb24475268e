//! `rgs replay LOG --profile P`: re-decide a recorded survey with another α, policy or
//! plugin; prints where decisions differ.

use anyhow::Result;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `rgs replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// The recorded decision log.
    pub log: PathBuf,
    /// The profile whose policy re-decides.
    #[arg(long, short)]
    pub profile: PathBuf,
    /// Write the re-decided records to this new log.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Runs `rgs replay`.
pub fn run(args: &ReplayArgs) -> Result<ExitCode> {
    let profile = super::load_profile(&args.profile)?;
    let rep = rgs::replay::replay(&args.log, &profile, &args.profile, args.out.as_deref())?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rep)?);
    } else {
        println!(
            "replayed {} frame sets ({} re-decided, {} without analysis kept as recorded)",
            rep.records, rep.redecided, rep.without_analysis
        );
        println!(
            "deploy decisions: {} recorded, {} replayed; {} changed deploy, {} not bit-identical",
            rep.deploys_recorded, rep.deploys_replayed, rep.deploy_changed, rep.not_identical
        );
        for d in &rep.differences {
            println!(
                "  seq {:>6}: {} {:.4} -> {} {:.4}  ({})",
                d.seq,
                if d.recorded.0 {
                    "deploy   "
                } else {
                    "no-deploy"
                },
                d.recorded.1,
                if d.replayed.0 {
                    "deploy   "
                } else {
                    "no-deploy"
                },
                d.replayed.1,
                d.reason
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
