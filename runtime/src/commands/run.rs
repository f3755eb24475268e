//! `rgs run --profile P`: a survey from frames to drop decisions.

use anyhow::{Context, Result, bail};
use rgs::run::{OutputPaths, RunOptions, Survey};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Arguments of `rgs run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The operational profile.
    #[arg(long, short)]
    pub profile: PathBuf,
    /// Frames folder replacing a camera's source: `DIR` (single-camera profile) or
    /// `CAMERA=DIR`; repeatable.
    #[arg(long = "frames", value_name = "[CAMERA=]DIR")]
    pub frames: Vec<String>,
    /// Watch the frames folders for new frames (live mode) instead of reading what is there.
    #[arg(long)]
    pub live: bool,
    /// Write every output under this directory instead of the profile's paths.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue an existing decision log after its last complete record; `--resume auto`:
    /// continue it when its run did not end (a signal, a crash, a full disk), else start the
    /// next run folder (`run-2/`, `run-3/`, ... beside the log), as a service restarts.
    #[arg(long, value_name = "auto", num_args = 0..=1, default_missing_value = "always", value_parser = ["always", "auto"])]
    pub resume: Option<String>,
    /// Stop after this many frame sets.
    #[arg(long)]
    pub max_sets: Option<u64>,
    /// The ONNX Runtime library (after ORT_DYLIB_PATH, before the project-local default).
    #[arg(long)]
    pub onnxruntime: Option<PathBuf>,
    /// Progress bar on stderr (rate, ETA): auto (when a terminal), always, never.
    #[arg(long, value_enum, default_value_t = rgs_engine::progress::Mode::Auto)]
    pub progress: rgs_engine::progress::Mode,
    /// Pause this many ms after each frame set (for tests that interrupt a run).
    #[arg(long, hide = true)]
    pub throttle_ms: Option<u64>,
    /// Decode workers reading frames of a folder, list or bag ahead of the model (default:
    /// every core on the CPU provider, all but one with a GPU; 0: every frame is read and
    /// decoded on the loop's own thread). Live sources never decode ahead.
    #[arg(long, value_name = "N")]
    pub decode_workers: Option<usize>,
    /// Serve the live console for the crew at ADDR (default 127.0.0.1:8080; listening beyond
    /// this machine needs the address given, e.g. 0.0.0.0:8080). Pausing and resuming drops
    /// from the page needs the token printed at start, or the one in RGS_CONSOLE_TOKEN.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8080")]
    pub serve: Option<std::net::SocketAddr>,
    /// A host name the console answers to besides its address, localhost, 127.0.0.1 and
    /// [::1] (`boat.local`, `boat.local:8080`); repeatable. Any other Host gets 421.
    #[arg(long = "serve-host", value_name = "NAME")]
    pub serve_host: Vec<String>,
}

/// Runs `rgs run`: exit 0 when the survey ran to its end with no alarm, 1 when a policy's
/// consecutive-failure alarm fired or the run stopped early (the reason is the last line),
/// 2 when it could not start (a profile the validator refuses, a model or plugin that does
/// not load, an unreadable source, a log another run holds) or an output could not be
/// written, 3 when the disk filled (no drop after it; the log resumes). A run stopped by
/// SIGTERM or SIGINT exits as one that ran to its end (0 without an alarm); a second signal
/// exits at once with 143 (SIGTERM) or 130 (SIGINT).
pub fn run(args: &RunArgs) -> Result<ExitCode> {
    // The cameras' sources are checked with the profile, unless --frames replaces them.
    let plan = if args.frames.is_empty() {
        super::plan_survey(&args.profile)?
    } else {
        super::plan_profile(&args.profile)?
    };
    let profile = &plan.profile;
    let mut frames_override = BTreeMap::new();
    for f in &args.frames {
        let (cam, dir) = match f.split_once('=') {
            Some((c, d)) => (c.to_string(), PathBuf::from(d)),
            None if profile.cameras.len() == 1 => {
                (profile.cameras[0].id.to_string(), PathBuf::from(f))
            }
            None => bail!(
                "--frames {f}: the profile has {} cameras, write --frames CAMERA=DIR",
                profile.cameras.len()
            ),
        };
        if !profile.cameras.iter().any(|c| c.id.as_str() == cam) {
            bail!("--frames {f}: the profile has no camera `{cam}`");
        }
        frames_override.insert(cam, dir);
    }
    if args.live
        && frames_override.is_empty()
        && !profile.cameras.iter().all(|c| {
            matches!(
                c.source,
                rgs_profile::Source::Watch(_) | rgs_profile::Source::Rtsp(_)
            )
        })
    {
        bail!("--live needs --frames DIR, or `watch` or `rtsp` sources for every camera");
    }
    let out = OutputPaths::from_plan(&plan, args.out.as_deref());
    let serve = match args.serve {
        Some(addr) => {
            let (token, token_from_env) = match std::env::var(rgs::run::console::TOKEN_ENV) {
                Ok(t) => (t, true),
                Err(_) => (
                    rgs::run::console::random_token()
                        .context("--serve: cannot make a control token")?,
                    false,
                ),
            };
            if !addr.ip().is_loopback() {
                tracing::warn!(%addr, "the console listens beyond this machine: anyone on that network can watch the run (controls need the token)");
            }
            let mut hosts = Vec::new();
            for h in &args.serve_host {
                hosts.push(rgs_console::host_name(h).context("--serve-host")?);
            }
            Some(rgs::run::console::ServeOptions {
                addr,
                token,
                token_from_env,
                hosts,
            })
        }
        None if !args.serve_host.is_empty() => bail!("--serve-host needs --serve"),
        None => None,
    };
    let stop = rgs::run::service::Stop::install()
        .context("cannot install the SIGTERM / SIGINT handlers")?;
    let opts = RunOptions {
        resume: match args.resume.as_deref() {
            None => rgs::run::outputs::Resume::No,
            Some("auto") => rgs::run::outputs::Resume::Auto,
            Some(_) => rgs::run::outputs::Resume::Always,
        },
        stop,
        live: args.live,
        frames_override,
        max_sets: args.max_sets,
        progress: args.progress,
        throttle: args.throttle_ms.map(Duration::from_millis),
        decode_workers: args.decode_workers,
        serve: serve.clone(),
    };
    let source = plan.source.clone();
    let mut survey = Survey::load(plan, args.onnxruntime.clone())
        .with_context(|| format!("cannot start the survey of {source}"))?;
    tracing::info!(provider = %survey.provider(), "model loaded");
    let summary = survey.run(&out, &opts)?;
    let out = summary.outputs.clone().unwrap_or(out);
    eprintln!(
        "rgs run: {} frame sets decided ({} resumed), {} deploy decisions, {} devices dropped, {} fail-safe, {} dropped under backpressure, {} late ({} drops not actuated); provider {}",
        summary.sets,
        summary.resumed,
        summary.deploy_decisions,
        summary.drops,
        summary.fail_safe,
        summary.dropped_sets,
        summary.late,
        summary.late_not_actuated,
        summary.provider
    );
    eprintln!(
        "rgs run: median per frame set: analysis+decision {:.2} ms, whole loop {:.2} ms (record+fsync {:.2} ms)",
        summary.median_analysis_decision_ms, summary.median_loop_ms, summary.median_record_ms
    );
    if summary.paused_sets > 0 {
        eprintln!(
            "rgs run: {} frame sets decided while the crew held the drops (see the log's control lines)",
            summary.paused_sets
        );
    }
    eprintln!(
        "rgs run: frames decoded {}",
        match summary.decode_workers {
            0 => "on the loop's thread".to_string(),
            n => format!("ahead of the model by {n} decode workers"),
        }
    );
    eprintln!("rgs run: decision log {}", out.decision_log.display());
    if let Some(d) = &out.overlays {
        eprintln!("rgs run: overlays     {}", d.display());
    }
    if let Some(g) = &out.geojson {
        eprintln!("rgs run: GeoJSON      {}", g.display());
    }
    if let Some(k) = &out.kml {
        eprintln!("rgs run: KML          {}", k.display());
    }
    if let Some(r) = &out.report {
        eprintln!("rgs run: report       {}", r.display());
    }
    if summary.overlays_removed > 0 {
        eprintln!(
            "rgs run: {} overlays removed, oldest first, to keep the outputs under outputs.retention",
            summary.overlays_removed
        );
    }
    let resume_with = || {
        let mut cmd = format!("rgs run --profile {}", args.profile.display());
        for f in &args.frames {
            cmd.push_str(&format!(" --frames {f}"));
        }
        if let Some(o) = &args.out {
            cmd.push_str(&format!(" --out {}", o.display()));
        }
        cmd + " --resume auto"
    };
    if let Some(why) = &summary.disk_full {
        eprintln!(
            "rgs run: exit 3: {why}; no drop is sent after it. The log holds every whole record: free space, then resume with: {}",
            resume_with()
        );
        return Ok(ExitCode::from(3));
    }
    if let Some(sig) = &summary.stopped_by {
        eprintln!(
            "rgs run: stopped by {sig} after the frame set in hand (no drop sent after the signal); resume with: {}",
            resume_with()
        );
    }
    let mut failed = false;
    if summary.alarm {
        eprintln!(
            "rgs run: exit 1: a policy plugin failed `decision.max_consecutive_failures` frame sets in a row (see the log's fail-safe causes)"
        );
        failed = true;
    }
    if let Some(why) = &summary.stopped_early {
        eprintln!("rgs run: exit 1: the run stopped early: {why}");
        failed = true;
    }
    Ok(if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
