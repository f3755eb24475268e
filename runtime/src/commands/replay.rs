//! `rgs replay LOG --profile P`: re-decide a recorded survey with another α, policy or
//! plugin (`--reanalyse`: another model, run again on the logged frames); lists the decisions
//! that changed and where decisions differ.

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
    /// Run the profile's model again on each record's frames (their logged paths, relative
    /// ones from the current folder) before deciding: what another model would have decided.
    #[arg(long)]
    pub reanalyse: bool,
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
    let rep = rgs_engine::replay::replay_with(
        &log,
        &plan,
        args.out.as_deref(),
        args.reanalyse,
        &progress,
    )?;
    progress.finish();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rep)?);
    } else {
        print_text(&rep, args.reanalyse);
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

fn print_text(rep: &rgs_engine::replay::ReplayReport, reanalysed: bool) {
    println!(
        "replayed {} frame sets ({} re-decided, {} without analysis kept as recorded)",
        rep.records, rep.redecided, rep.without_analysis
    );
    if reanalysed {
        println!(
            "re-analysed {} frame sets with the profile's model: {} patches changed class",
            rep.reanalysed, rep.patches_changed
        );
    } else if rep.other_model > 0 {
        println!(
            "note: {} frame sets were logged with another model than the profile's: they are \
             re-decided on that model's analyses; --reanalyse runs the profile's model on their frames",
            rep.other_model
        );
    }
    println!(
        "deploy decisions: {} recorded, {} replayed; {} changed deploy, {} not bit-identical",
        rep.deploys_recorded, rep.deploys_replayed, rep.deploy_changed, rep.not_identical
    );
    if !rep.changed.is_empty() {
        println!("changed decisions ({}):", rep.changed.len());
        for d in &rep.changed {
            print_difference(d);
        }
    }
    let rest: Vec<_> = rep
        .differences
        .iter()
        .filter(|d| d.recorded.0 == d.replayed.0)
        .collect();
    if !rest.is_empty() {
        println!("same decision, other score, reason or sides (of the first 50 differences):");
        for d in rest {
            print_difference(d);
        }
    }
}

fn print_difference(d: &rgs_engine::replay::Difference) {
    let word = |deploy: bool| if deploy { "deploy   " } else { "no-deploy" };
    let patches = d
        .patches_changed
        .map(|n| format!(", {n} patches changed class"))
        .unwrap_or_default();
    println!(
        "  seq {:>6}: {} {:.4} -> {} {:.4}  ({}{})  {}",
        d.seq,
        word(d.recorded.0),
        d.recorded.1,
        word(d.replayed.0),
        d.replayed.1,
        d.reason,
        patches,
        d.frames.join(", ")
    );
}
