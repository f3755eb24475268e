//! `rgs sync SURVEY --to URI`: a survey folder off the boat, to object storage or a folder,
//! with the profile, model and plugins that produced it (`--profile`), a manifest of every
//! file's sha256 last; `--verify` reads every object back; `--prune-verified` deletes the
//! local copies of what was verified. Exit 0, 1 when verification finds a mismatch, 2 on
//! an error (the object or file named).

use anyhow::{Context, Result};
use rgs_sync::{AssetBytes, Destination, SyncOptions};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

/// Arguments of `rgs sync`.
#[derive(Debug, clap::Args)]
pub struct SyncArgs {
    /// The survey folder (its decision log `decisions.jsonl`, overlays, products).
    pub survey: PathBuf,
    /// Where it goes: `s3://BUCKET/PREFIX` (credentials from the environment or
    /// ~/.aws/credentials; `AWS_ENDPOINT_URL` for an S3-compatible server), `file:///PATH`
    /// or a folder. The survey lands under `PREFIX/<survey folder name>/`.
    #[arg(long)]
    pub to: String,
    /// The profile that produced the survey: it, its model and its plugins (the bytes it
    /// verifies) go up by sha256 under `PREFIX/blobs/sha256/`.
    #[arg(long, short)]
    pub profile: Option<PathBuf>,
    /// After sending, read every object back and compare its sha256 with the manifest.
    #[arg(long)]
    pub verify: bool,
    /// Verify, then delete the local copy of each file verified remote and unchanged (the
    /// decision log only once its run has ended).
    #[arg(long)]
    pub prune_verified: bool,
    /// Send nothing: only `--verify` / `--prune-verified` what is already remote.
    #[arg(long)]
    pub no_send: bool,
    /// Bandwidth cap: bytes per second (`500KB`, `2MiB`, `100000`).
    #[arg(long, value_name = "RATE")]
    pub max_rate: Option<String>,
    /// A progress line on stderr every second: `auto` (on a terminal), `always`, `never`.
    #[arg(long, default_value = "auto", value_parser = ["auto", "always", "never"])]
    pub progress: String,
}

fn rate(text: &str) -> Result<u64> {
    let size: rgs_profile::ByteSize = serde_json::from_value(serde_json::json!(text))
        .with_context(|| format!("--max-rate `{text}`"))?;
    Ok(size.into())
}

/// The profile's file, model and plugins, as the door verified them.
fn assets(profile: &std::path::Path) -> Result<Vec<AssetBytes>> {
    let plan = super::plan_profile(profile)?;
    let name = |p: &std::path::Path| {
        p.file_name().map_or_else(
            || p.display().to_string(),
            |n| n.to_string_lossy().to_string(),
        )
    };
    let text: Arc<[u8]> = std::fs::read(profile)
        .with_context(|| format!("{}", profile.display()))?
        .into();
    let asset = |role: &str, name: String, bytes: Arc<[u8]>| AssetBytes {
        role: role.to_string(),
        name,
        bytes,
    };
    let mut out = vec![asset("profile", name(profile), text)];
    let model = match &plan.inference.model_bytes {
        Some(b) => b.clone(),
        None => std::fs::read(&plan.inference.model_path)
            .with_context(|| plan.inference.model_path.display().to_string())?
            .into(),
    };
    out.push(asset("model", name(&plan.inference.model_path), model));
    for p in &plan.policies {
        let bytes = match &p.config.wasm_bytes {
            Some(b) => b.clone(),
            None => std::fs::read(&p.config.wasm_path)
                .with_context(|| p.config.wasm_path.display().to_string())?
                .into(),
        };
        out.push(asset(
            &format!("plugin:{}", p.name),
            name(&p.config.wasm_path),
            bytes,
        ));
    }
    Ok(out)
}

/// One stderr line per object that does not match the manifest.
fn say_mismatches(v: &rgs_sync::VerifyReport, then: &str) {
    for m in &v.mismatches {
        eprintln!(
            "rgs sync: {}: {} but the manifest says sha256 {}: {then}",
            m.url,
            m.found
                .as_ref()
                .map_or("missing".to_string(), |f| format!("sha256 {f}")),
            m.expected
        );
    }
}

/// Runs `rgs sync`.
pub fn run(a: &SyncArgs) -> Result<ExitCode> {
    let dest = Destination::open(&a.to)?;
    let progress = match a.progress.as_str() {
        "always" => true,
        "never" => false,
        _ => std::io::stderr().is_terminal(),
    };
    if !a.no_send {
        let opts = SyncOptions {
            survey: a.survey.clone(),
            assets: match &a.profile {
                Some(p) => assets(p)?,
                None => Vec::new(),
            },
            max_bytes_per_s: a.max_rate.as_deref().map(rate).transpose()?,
            progress,
        };
        let r = rgs_sync::sync(&dest, &opts)
            .with_context(|| format!("rgs sync {}", a.survey.display()))?;
        eprintln!(
            "rgs sync: {}: {} files, {} sent, {} already there, {} of the profile, model and plugins sent, {} bytes; manifest {}",
            r.survey, r.files, r.sent, r.skipped, r.assets_sent, r.bytes_sent, r.manifest
        );
        println!("{}", serde_json::to_string(&r)?);
    }
    if a.prune_verified {
        let p = rgs_sync::prune(&dest, &a.survey)?;
        say_mismatches(&p.verify, "not pruned");
        eprintln!(
            "rgs sync: {} verified; {} local files deleted, {} kept{}",
            p.verify.verified.len(),
            p.deleted.len(),
            p.kept.len(),
            if p.kept_open_log {
                " (the decision log: its survey is still open)"
            } else {
                ""
            }
        );
        println!("{}", serde_json::to_string(&p)?);
        return Ok(if p.verify.ok() {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        });
    }
    if a.verify || a.no_send {
        let v = rgs_sync::verify(&dest, &a.survey)?;
        say_mismatches(&v, "sent again by the next sync");
        eprintln!(
            "rgs sync: {}: {} files and {} assets verified, {} mismatches",
            v.survey,
            v.verified.len(),
            v.assets_verified,
            v.mismatches.len()
        );
        println!("{}", serde_json::to_string(&v)?);
        return Ok(if v.ok() {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        });
    }
    Ok(ExitCode::SUCCESS)
}
