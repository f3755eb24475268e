//! `rgs review SURVEY --reviewer NAME`: the review page of a recorded survey (verdicts on its
//! decisions, cell corrections, image labels, saved crash-safe as the label files `rgs eval`
//! and `rgs-train` read); `rgs review agreement DIR_A DIR_B`: two reviewers' agreement with
//! each other and with the model (Cohen's kappa). See docs/review.md.

use anyhow::{Context, Result, bail};
use rgs_review::order::Order;
use rgs_review::server::{Review, Server};
use rgs_review::store::Store;
use rgs_review::survey::{Survey, SurveyOptions};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

/// `--order`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum OrderArg {
    /// Survey order.
    Time,
    /// The decisions whose score is nearest α first.
    Uncertainty,
    /// The frames of highest mean patch entropy first.
    Entropy,
}

/// `--format` of `rgs review agreement`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AgreementFormat {
    /// Tables for people.
    Table,
    /// One JSON document.
    Json,
}

/// Arguments of `rgs review`.
#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct ReviewArgs {
    #[command(subcommand)]
    pub command: Option<ReviewCmd>,
    /// The survey folder (`rgs run --out`: its `decisions.jsonl`, `overlays/`).
    #[arg(required = true)]
    pub survey: Option<PathBuf>,
    /// Who reviews (names the folder of their labels; letters, digits, `.`, `_`, `-`).
    #[arg(long, required = true)]
    pub reviewer: Option<String>,
    /// The order of the frame sets: by time, or those that teach the model most first.
    #[arg(long, value_enum, default_value_t = OrderArg::Time)]
    pub order: OrderArg,
    /// Where the page listens (127.0.0.1 only, by default; port 0: any free port).
    #[arg(long, default_value = "127.0.0.1:8090")]
    pub listen: SocketAddr,
    /// A host name the page answers to besides its address and localhost (repeatable).
    #[arg(long = "host", value_name = "NAME")]
    pub hosts: Vec<String>,
    /// Folder of the reviewer's labels (default: SURVEY/review/REVIEWER/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// α of every decision, for `--order uncertainty` and the page (default: the α the
    /// policy's reason names, else 0.5).
    #[arg(long)]
    pub alpha: Option<f64>,
    /// Look for the frames by file name in this folder first (frames moved since the run).
    #[arg(long)]
    pub frames: Option<PathBuf>,
}

/// `rgs review agreement`.
#[derive(Debug, clap::Subcommand)]
pub enum ReviewCmd {
    /// Agreement of two reviewers of a survey, and of each with the model: Cohen's kappa
    /// and the confusion matrix on patches, photos, verdicts and decisions.
    Agreement {
        /// The first reviewer's folder (`SURVEY/review/NAME/`).
        a: PathBuf,
        /// The second reviewer's folder.
        b: PathBuf,
        /// Output format.
        #[arg(long, value_enum, default_value_t = AgreementFormat::Table)]
        format: AgreementFormat,
    },
}

/// Runs `rgs review`.
pub fn run(args: &ReviewArgs) -> Result<ExitCode> {
    if let Some(ReviewCmd::Agreement { a, b, format }) = &args.command {
        return agreement(a, b, *format);
    }
    let (Some(survey_dir), Some(reviewer)) = (&args.survey, &args.reviewer) else {
        bail!("give the survey folder and --reviewer NAME");
    };
    let opts = SurveyOptions {
        alpha: args.alpha,
        frames: args.frames.clone(),
    };
    let survey = Survey::open(survey_dir, &opts)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| survey_dir.join("review").join(reviewer));
    let store = Store::open(&out, reviewer, &survey)?;
    let mut notes = Vec::new();
    if store.torn_bytes() > 0 {
        notes.push(format!(
            "{}: a torn last line ({} bytes: the review was killed mid-write) was cut off; every whole entry is kept",
            store.journal_path().display(),
            store.torn_bytes()
        ));
    }
    if survey.torn_log_bytes > 0 {
        notes.push(format!(
            "{}: a torn last line ({} bytes) is left out",
            survey.log.display(),
            survey.torn_log_bytes
        ));
    }
    if survey.missing_frames > 0 {
        notes.push(format!(
            "{} frames the log names were not found (give --frames DIR): their photos have the overlay alone and no clicked points",
            survey.missing_frames
        ));
    }
    for n in &notes {
        eprintln!("rgs review: {n}");
    }
    let order = match args.order {
        OrderArg::Time => Order::Time,
        OrderArg::Uncertainty => Order::Uncertainty,
        OrderArg::Entropy => Order::Entropy,
    };
    let (sets, entries) = (survey.items.len(), store.entries());
    let images = survey.images_root.clone();
    let server = Server::bind(
        args.listen,
        &args.hosts,
        Review {
            survey,
            order,
            store,
            notes,
        },
    )?;
    eprintln!(
        "rgs review: review page http://{}/ (reviewer {reviewer}, {sets} frame sets in {} order, {entries} labels so far; labels in {}{})",
        server.local_addr(),
        order.as_str(),
        out.display(),
        images
            .map(|i| format!(", photos named from {}", i.display()))
            .unwrap_or_default()
    );
    server.run()?;
    Ok(ExitCode::SUCCESS)
}

fn agreement(
    a: &std::path::Path,
    b: &std::path::Path,
    format: AgreementFormat,
) -> Result<ExitCode> {
    let (survey_a, ra) = rgs_review::agree::load(a)?;
    let (survey_b, rb) = rgs_review::agree::load(b)?;
    let same = |p: &PathBuf| std::fs::canonicalize(p).unwrap_or_else(|_| p.clone());
    if same(&survey_a) != same(&survey_b) {
        bail!(
            "{} reviewed {}, {} reviewed {}: agreement is between reviewers of one survey",
            a.display(),
            survey_a.display(),
            b.display(),
            survey_b.display()
        );
    }
    let survey = Survey::open(&survey_a, &SurveyOptions::default())
        .with_context(|| format!("the survey {} reviewed", a.display()))?;
    let pairs = rgs_review::agree::compare(&survey, &ra, &rb);
    match format {
        AgreementFormat::Table => {
            println!(
                "agreement on {}: {} and {}, and each with the model",
                survey.dir.display(),
                ra.reviewer,
                rb.reviewer
            );
            print!("{}", rgs_review::agree::table(&pairs));
        }
        AgreementFormat::Json => println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "kind": "review-agreement",
                "survey": survey.dir,
                "reviewers": [ra.reviewer, rb.reviewer],
                "comparisons": pairs,
            }))?
        ),
    }
    Ok(ExitCode::SUCCESS)
}
