//! `rgs`: the Reef Guidance System command-line tool.

mod commands;
mod logging;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// `rgs X.Y.Z (commit abc1234)`: the version clap prints on subcommands.
const VERSION_LINE: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("RGS_GIT_COMMIT"),
    ")"
);

/// Reef Guidance System: from reef camera frames to coral-device drop decisions.
#[derive(Debug, Parser)]
#[command(
    name = "rgs",
    version = VERSION_LINE,
    about,
    propagate_version = true,
    after_help = "Guides, by reader, in the repository's docs/ (installed: /usr/share/doc/rgs/):\n  \
                  operators.md  profiles, surveys, the console, the GPS\n  \
                  ci.md         the validator in CI, pre-commit, GitHub\n  \
                  plugins.md    writing and testing decision policies\n  \
                  python.md     the Python package and rgs-batch\n  \
                  deploy.md     the Jetson, the package, the systemd service, rgs doctor\n  \
                  models.md     the models and rgs eval\n  \
                  review.md     rgs review: verdicts, labels, agreement\n  \
                  performance.md  every figure with its machine and command"
)]
struct Cli {
    /// Log level (error, warn, info, debug, trace) or a tracing filter; RUST_LOG also works.
    #[arg(long, global = true, default_value = "warn")]
    log_level: String,
    /// Log format on stderr: `text`, or `json` (one object per line, for the vessel's log
    /// collector).
    #[arg(long, global = true, default_value = "text", value_parser = ["text", "json"])]
    log_format: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Check operational profiles (schema, meaning, referenced files, model, plugins).
    #[command(after_help = "More: docs/ci.md (formats, exit codes, pre-commit, GitHub).")]
    Validate(commands::validate::ValidateArgs),
    /// Print the JSON Schema of the profile format.
    #[command(after_help = "More: docs/operators.md (the key-by-key reference).")]
    Schema(commands::schema::SchemaArgs),
    /// Run a survey: frames to drop decisions, decision log, overlays, GeoJSON, report.
    #[command(
        after_help = "More: docs/operators.md (runs, the console, the GPS); docs/deploy.md (as a service)."
    )]
    Run(commands::run::RunArgs),
    /// Re-decide a recorded survey from its decision log with another profile's policy.
    #[command(after_help = "More: docs/operators.md (replay).")]
    Replay(commands::replay::ReplayArgs),
    /// Print the frame analysis (per-patch probabilities) of frames as JSON lines.
    #[command(after_help = "More: docs/models.md.")]
    Analyze {
        /// Take the model and its contract from this profile.
        #[arg(long, short)]
        profile: Option<PathBuf>,
        #[command(flatten)]
        args: commands::analyze::AnalyzeArgs,
    },
    /// Measure each stage on a folder of frames, against the Python research path.
    #[command(after_help = "More: docs/performance.md.")]
    Bench {
        /// Take the model and its contract from this profile.
        #[arg(long, short)]
        profile: Option<PathBuf>,
        #[command(flatten)]
        args: commands::bench::BenchArgs,
    },
    /// Measure a profile's model and policy (patch F1, deployment decisions, coverage).
    #[command(subcommand, after_help = "More: docs/models.md (rgs eval).")]
    Eval(commands::eval::EvalCmd),
    /// What this machine can run: ONNX Runtime and its execution providers, the GPU, the
    /// clock, and with --profile the provider each model gets, disk, sources, GPS, triggers.
    #[command(after_help = "More: docs/deploy.md (the Jetson's execution providers).")]
    Doctor(commands::doctor::DoctorArgs),
    /// Inspect ONNX models.
    #[command(after_help = "More: docs/models.md (the model contract).")]
    Model(commands::model::ModelArgs),
    /// Review a recorded survey: verdicts on its decisions, cell and image labels for
    /// `rgs eval` and `rgs-train`; `rgs review agreement`: reviewers' Cohen's kappa.
    #[command(after_help = "More: docs/review.md.")]
    Review(commands::review::ReviewArgs),
    /// Offload a survey folder to object storage (S3) or a folder, verified by sha256.
    #[command(after_help = "More: docs/operators.md (after the survey).")]
    Sync(commands::sync::SyncArgs),
    /// Inspect, test and scaffold decision policy plugins.
    #[command(subcommand, after_help = "More: docs/plugins.md.")]
    Plugin(commands::plugin::PluginCmd),
}

fn init_logging(level: &str, format: &str) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env()
        .or_else(|_| EnvFilter::try_new(level))
        .unwrap_or_else(|_| EnvFilter::new("warn"));
    let builder = tracing_subscriber::fmt().with_env_filter(filter);
    if format == "json" {
        builder.with_writer(std::io::stderr).json().init();
    } else {
        builder
            .with_writer(logging::EscapedStderr)
            .with_ansi(false)
            .with_target(false)
            .init();
    }
}

fn main() -> ExitCode {
    // `rgs --version` / `-V` names the commit, the WIT versions and the ONNX Runtime it
    // loads (clap's own flag, on subcommands, prints the version and commit).
    if let [_, flag] = std::env::args().collect::<Vec<_>>().as_slice()
        && (flag == "--version" || flag == "-V")
    {
        print!("{}", rgs::run::version::version_text());
        return ExitCode::SUCCESS;
    }
    let cli = Cli::parse();
    init_logging(&cli.log_level, &cli.log_format);
    let result = match &cli.command {
        Command::Validate(a) => commands::validate::run(a),
        Command::Schema(a) => commands::schema::run(a),
        Command::Run(a) => commands::run::run(a),
        Command::Replay(a) => commands::replay::run(a),
        Command::Analyze { profile, args } => commands::inference_from_profile(profile.as_deref())
            .and_then(|cfg| commands::analyze::run(args, cfg)),
        Command::Bench { profile, args } => commands::inference_from_profile(profile.as_deref())
            .and_then(|cfg| commands::bench::run(args, cfg)),
        Command::Eval(c) => commands::eval::run(c),
        Command::Doctor(a) => commands::doctor::run(a),
        Command::Model(a) => commands::model::run(a, None),
        Command::Plugin(c) => commands::plugin::run(c),
        Command::Sync(a) => commands::sync::run(a),
        Command::Review(a) => commands::review::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            if let Some(report) = commands::refusal_in(&e) {
                commands::print_refusal(report);
            }
            eprintln!("rgs: error: {}", error_chain(&e));
            ExitCode::from(2)
        }
    }
}

/// The error and its causes on one line, each said once: a cause whose text its parent
/// already quotes (a `thiserror` message that embeds its `#[source]`) is not repeated.
fn error_chain(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}
