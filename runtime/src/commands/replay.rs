//! `rgs replay LOG --profile P`: re-decide a recorded survey with another α, policy or
//! plugin; prints where decisions differ.

use anyhow::Result;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `rgs replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// The recorded decision log: a path, or a synced survey's (`s3://BUCKET/PREFIX/SURVEY/decisions.jsonl`,
    /// fetched once and checked against the survey's manifest).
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
    /// Exit 1 when any re-decided decision is not bit-identical to the recorded one.
    #[arg(long)]
    pub check: bool,
    /// Progress on stderr (count, rate): auto (when a terminal), always, never.
    #[arg(long, value_enum, default_value_t = rgs_engine::progress::Mode::Auto)]
    pub progress: rgs_engine::progress::Mode,
}

/// Runs `rgs replay`: exit 0, or with `--check` 1 when a decision differs; 2 when it could
/// not run.
pub fn run(args: &ReplayArgs) -> Result<ExitCode> {
    let plan = super::plan_profile(&args.profile)?;
    let progress = rgs_engine::progress::Progress::new(args.progress, None, "frame sets");
    let log = super::local_log(&args.log)?;
    let rep = rgs_engine::replay::replay_with(&log, &plan, args.out.as_deref(), &progress)?;
    progress.finish();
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
    if args.check && !rep.identical() {
        eprintln!(
            "rgs replay: exit 1 (--check): {} of {} re-decided frame sets differ from the log",
            rep.not_identical, rep.redecided
        );
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}
