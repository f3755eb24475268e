//! `rgs bench (--profile P | --model M ...) FRAMES_DIR`: per-stage median and p95 (read,
//! decode, tile+resize+normalize, inference, total), frames/s, peak RSS, the provider, and the
//! Python research path on the same frames and model in the same run, as a ratio.

mod measure;
mod report;

use super::analyze::ModelFlags;
use anyhow::Result;
use measure::{BenchOptions, BenchStep};
use rgs_engine::progress::Progress;
use rgs_infer::InferenceConfig;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `rgs bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Directory of frames (JPEG, PNG, TIFF).
    pub frames_dir: PathBuf,
    #[command(flatten)]
    pub model: ModelFlags,
    /// Measured passes over the frames (after one warm-up pass).
    #[arg(long, default_value_t = 3)]
    pub passes: usize,
    /// Skip the Python research path.
    #[arg(long)]
    pub no_python: bool,
    /// Skip measuring the other JPEG decode choice (DCT scaling toggled).
    #[arg(long)]
    pub no_compare_dct: bool,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Decode workers of the pipeline (default: every core on the CPU provider, all but one
    /// with a GPU).
    #[arg(long)]
    pub workers: Option<usize>,
    /// Frames in flight in the pipeline (default: workers + 1).
    #[arg(long)]
    pub depth: Option<usize>,
    /// Progress on stderr, a display per stage.
    #[arg(long, value_enum, default_value_t = rgs_engine::progress::Mode::Auto)]
    pub progress: rgs_engine::progress::Mode,
}

/// Runs `rgs bench`.
pub fn run(args: &BenchArgs, cfg_from_profile: Option<InferenceConfig>) -> Result<ExitCode> {
    let cfg = match args.model.config(cfg_from_profile) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("rgs bench: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    let opts = BenchOptions {
        passes: args.passes,
        python: !args.no_python,
        compare_dct: !args.no_compare_dct,
        workers: args.workers,
        depth: args.depth,
    };
    let mut bar: Option<Progress> = None;
    let mut observe = |step: BenchStep| match step {
        BenchStep::Stage { name, units } => {
            if let Some(b) = bar.take() {
                b.finish();
            }
            bar = Some(if units > 0 {
                Progress::new(args.progress, Some(units), name)
            } else {
                Progress::working(args.progress, name)
            });
        }
        BenchStep::Done => {
            if let Some(b) = &bar {
                b.inc(1);
            }
        }
    };
    let result = measure::run(&cfg, &args.frames_dir, &opts, &mut observe);
    if let Some(b) = bar.take() {
        b.finish();
    }
    match result {
        Ok(report) => {
            if args.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{report}");
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => {
            eprintln!("rgs bench: {e}");
            Ok(ExitCode::from(2))
        }
    }
}
