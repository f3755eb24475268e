//! `rgs doctor [--profile P] [--format text|json]`: what this machine can run, on one screen
//! or as one JSON object. The ONNX Runtime library loaded and its version, the execution
//! providers it offers (`GetAvailableProviders`), whether a GPU is visible, the clock's sync
//! state; with a profile (loaded, checked and planned as `rgs run` does: a refused profile
//! exits 2 with `rgs validate`'s report), which provider the classifier gets and why (the
//! profile's preference list against what this library offers, and the session really
//! built), the TensorRT engine cache it would use, free disk at the output folder against
//! the run's expected bytes per hour, and whether every camera source, the GPS feed and the
//! trigger sink can be reached.
//!
//! Exit 0: the profile can run here as written (warnings aside); 1: it cannot (a refused
//! provider fallback, no provider that starts, a source, feed or sink out of reach, an output
//! folder that cannot be written or has less than an hour of space, or, without a profile,
//! no ONNX Runtime); 2: the profile itself is refused, or the command failed.

mod estimate;
mod probes;

use anyhow::Result;
use rgs_engine::plan::RunPlan;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

pub use estimate::Estimate;

/// Arguments of `rgs doctor`.
#[derive(Debug, clap::Args)]
pub struct DoctorArgs {
    /// Check this profile against this machine.
    #[arg(long, short)]
    pub profile: Option<PathBuf>,
    /// `text` (one screen) or `json` (one object on stdout).
    #[arg(long, value_enum, default_value_t = Format::Text)]
    pub format: Format,
    /// The output folder `rgs run --out` will be given (default: the profile's own paths).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The ONNX Runtime library (after ORT_DYLIB_PATH, before the project-local default).
    #[arg(long)]
    pub onnxruntime: Option<PathBuf>,
}

/// Output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// One screen for a person.
    Text,
    /// One JSON object.
    Json,
}

/// How a check came out; a `fail` makes the exit code 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Fine.
    Ok,
    /// For information.
    Info,
    /// The run goes, but not as well as written (a provider fallback, an unsynced clock).
    Warn,
    /// The profile cannot run here as written.
    Fail,
}

impl Status {
    fn label(self) -> &'static str {
        match self {
            Status::Ok => "ok  ",
            Status::Info => "    ",
            Status::Warn => "warn",
            Status::Fail => "FAIL",
        }
    }
}

/// One line of the report.
#[derive(Debug, Clone, Serialize)]
pub struct Check {
    /// What was checked (`onnxruntime`, `classifier`, `disk`, `camera port`, `trigger`, ...).
    pub name: String,
    /// The outcome.
    pub status: Status,
    /// What was found.
    pub detail: String,
}

/// The ONNX Runtime library this process loaded.
#[derive(Debug, Clone, Serialize)]
pub struct OrtLibrary {
    /// The library file.
    pub path: PathBuf,
    /// Where the path came from (`env`: ORT_DYLIB_PATH, `explicit`: --onnxruntime,
    /// `project_local`: `.tools/onnxruntime`).
    pub source: Option<rgs_infer::runtime::DylibSource>,
    /// Its release (`1.31.1`), from the file name.
    pub version: Option<String>,
    /// Its version and ONNX Runtime's build string.
    pub build: Option<String>,
    /// Why it did not load.
    pub error: Option<String>,
}

/// One entry of the profile's preference list against this library.
#[derive(Debug, Clone, Serialize)]
pub struct Preference {
    /// `tensorrt`, `cuda`, `cpu`.
    pub provider: String,
    /// ONNX Runtime's name for it.
    pub onnxruntime_name: &'static str,
    /// Whether this library offers it.
    pub offered: bool,
}

/// The provider a model gets, and why.
#[derive(Debug, Clone, Serialize)]
pub struct ModelChoice {
    /// Which model (`classifier`; the decision policies are WebAssembly, not ONNX).
    pub model: String,
    /// The model file.
    pub path: PathBuf,
    /// Its pinned SHA-256.
    pub sha256: String,
    /// The profile's preference list, each against what this library offers.
    pub preference: Vec<Preference>,
    /// `warn` or `refuse` (`classifier.provider_fallback`).
    pub fallback: &'static str,
    /// The provider the session was built on; `None` when none started (or a refusal).
    pub provider: Option<String>,
    /// Why that one (or why none).
    pub why: String,
    /// Every provider tried, with why it did not start.
    pub attempts: Vec<rgs_infer::ProviderAttempt>,
    /// For each `tensorrt` entry with an `engine_cache_dir`: the directory ONNX Runtime gets
    /// (`<dir>/<model sha256>/<TensorRT version>/`).
    pub engine_cache: Option<PathBuf>,
    /// What to know about the cache key (TensorRT's version unknown).
    pub engine_cache_note: Option<String>,
}

/// Free space at the output folder against what the run writes.
#[derive(Debug, Clone, Serialize)]
pub struct Disk {
    /// The folder the run writes under (the decision log's, or `--out`).
    pub folder: PathBuf,
    /// The existing folder measured (the folder itself, or its nearest existing parent).
    pub measured_at: PathBuf,
    /// Bytes free for this user.
    pub free_bytes: u64,
    /// Size of the filesystem.
    pub total_bytes: u64,
    /// The run's expected output.
    pub estimate: Estimate,
    /// `free_bytes / estimate.bytes_per_hour`.
    pub hours: f64,
}

/// The profile part of the report.
#[derive(Debug, Clone, Serialize)]
pub struct ProfileReport {
    /// The profile as given.
    pub path: String,
    /// Its `name`.
    pub name: String,
    /// The ONNX models and their providers.
    pub models: Vec<ModelChoice>,
    /// The decision policies (WebAssembly, on wasmtime: no execution provider).
    pub policies: Vec<String>,
    /// Free space against the expected output.
    pub disk: Option<Disk>,
    /// The camera sources.
    pub cameras: Vec<probes::Reach>,
    /// The GPS feed, when the profile has one.
    pub gps: Option<probes::Reach>,
    /// The trigger sink.
    pub trigger: probes::Reach,
}

/// What `rgs doctor` found.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// This `rgs`'s version.
    pub rgs: &'static str,
    /// The ONNX Runtime library.
    pub onnxruntime: OrtLibrary,
    /// The execution providers it offers, ONNX Runtime's names, in its priority order.
    pub providers_available: Vec<String>,
    /// The GPU this process can see.
    pub gpu: probes::Gpu,
    /// The clock.
    pub clock: probes::Clock,
    /// The profile's checks, with `--profile`.
    pub profile: Option<ProfileReport>,
    /// Every check, in the order shown.
    pub checks: Vec<Check>,
    /// `can-run` or `cannot-run`.
    pub verdict: &'static str,
    /// The exit code (0 or 1).
    pub exit_code: u8,
}

/// Runs `rgs doctor`.
pub fn run(args: &DoctorArgs) -> Result<ExitCode> {
    // A refused profile stops here with exit 2 and the validator's report on stderr.
    let plan = args
        .profile
        .as_deref()
        .map(super::admitted_profile)
        .transpose()?;
    let report = examine(args, plan.as_ref());
    match args.format {
        Format::Json => println!("{}", serde_json::to_string_pretty(&report)?),
        Format::Text => print!("{}", render(&report)),
    }
    Ok(ExitCode::from(report.exit_code))
}

fn check(checks: &mut Vec<Check>, name: impl Into<String>, status: Status, detail: String) {
    checks.push(Check {
        name: name.into(),
        status,
        detail,
    });
}

/// Everything `rgs doctor` checks, for this machine and (with a plan) one profile.
pub fn examine(args: &DoctorArgs, plan: Option<&RunPlan>) -> Report {
    let mut checks = Vec::new();
    let explicit = args.onnxruntime.as_deref();
    let (library, offered) = onnxruntime(explicit);
    match &library.error {
        None => check(
            &mut checks,
            "onnxruntime",
            Status::Ok,
            format!(
                "{} at {}",
                library.version.as_deref().unwrap_or("version unknown"),
                library.path.display()
            ),
        ),
        Some(e) => check(&mut checks, "onnxruntime", Status::Fail, e.clone()),
    }
    if library.error.is_none() {
        check(&mut checks, "providers", Status::Info, offered.join(", "));
    }
    let gpu = probes::gpu();
    let gpu_detail = if gpu.visible {
        let mut d = gpu.found.join(" ");
        for extra in [&gpu.jetson, &gpu.driver].into_iter().flatten() {
            d.push_str(&format!("; {extra}"));
        }
        d
    } else {
        "not visible (no /dev/nvidia*, /dev/nvhost-*, /dev/nvgpu)".to_string()
    };
    check(&mut checks, "gpu", Status::Info, gpu_detail);
    let clock = probes::clock();
    let clock_status = match clock.synchronized {
        Some(true) => Status::Ok,
        Some(false) => Status::Warn,
        None => Status::Info,
    };
    let clock_word = match clock.synchronized {
        Some(true) => "synchronised",
        Some(false) => "NOT synchronised (record times and GPS matching drift)",
        None => "unknown",
    };
    check(
        &mut checks,
        "clock",
        clock_status,
        format!("{clock_word} ({})", clock.method),
    );
    let profile = plan.map(|p| examine_profile(args, p, &library, &offered, &mut checks));
    if plan.is_none() && library.error.is_none() {
        check(
            &mut checks,
            "profile",
            Status::Info,
            "none given: `rgs doctor --profile P` checks a profile against this machine"
                .to_string(),
        );
    }
    let failed = checks.iter().any(|c| c.status == Status::Fail);
    Report {
        rgs: env!("CARGO_PKG_VERSION"),
        onnxruntime: library,
        providers_available: offered,
        gpu,
        clock,
        profile,
        checks,
        verdict: if failed { "cannot-run" } else { "can-run" },
        exit_code: u8::from(failed),
    }
}

fn onnxruntime(explicit: Option<&Path>) -> (OrtLibrary, Vec<String>) {
    let resolved = rgs_infer::resolve_dylib(explicit);
    let mut lib = OrtLibrary {
        path: PathBuf::new(),
        source: None,
        version: None,
        build: None,
        error: None,
    };
    match &resolved {
        Ok((p, s)) => {
            lib.path = p.clone();
            lib.source = Some(*s);
        }
        Err(e) => {
            lib.error = Some(e.to_string());
            return (lib, Vec::new());
        }
    }
    match rgs_infer::providers::offered(explicit) {
        Ok(list) => {
            if let Ok((_, path)) = rgs_infer::runtime::environment(explicit) {
                lib.path = path.to_path_buf();
            }
            lib.version = rgs_infer::runtime::ort_release(&lib.path);
            lib.build = Some(rgs_infer::runtime::ort_version(&lib.path));
            (lib, list)
        }
        Err(e) => {
            lib.error = Some(e.to_string());
            (lib, Vec::new())
        }
    }
}

fn examine_profile(
    args: &DoctorArgs,
    plan: &RunPlan,
    library: &OrtLibrary,
    offered: &[String],
    checks: &mut Vec<Check>,
) -> ProfileReport {
    let p = &plan.profile;
    let model = classifier(args, plan, library, offered);
    let status = match (&model.provider, model.attempts.first()) {
        (None, _) => Status::Fail,
        (Some(_), Some(first)) if first.failure.is_some() => Status::Warn,
        _ => Status::Ok,
    };
    check(
        checks,
        "classifier",
        status,
        format!(
            "{} - {}",
            model.provider.as_deref().unwrap_or("does not start"),
            model.why
        ),
    );
    if let Some(dir) = &model.engine_cache {
        check(
            checks,
            "engine cache",
            if model.engine_cache_note.is_some() {
                Status::Warn
            } else {
                Status::Info
            },
            match &model.engine_cache_note {
                Some(n) => format!("{} ({n})", dir.display()),
                None => dir.display().to_string(),
            },
        );
    }
    let policies: Vec<String> = plan
        .policies
        .iter()
        .map(|s| format!("{} ({}): WebAssembly on wasmtime", s.name, s.key))
        .collect();
    check(checks, "policies", Status::Info, policies.join("; "));
    let disk = disk(args, plan, checks);
    let cameras: Vec<probes::Reach> = p
        .cameras
        .iter()
        .map(|c| probes::camera(c.id.as_str(), &c.source, &plan.base))
        .collect();
    let gps = p.gps.as_ref().map(probes::gps);
    let trigger = probes::trigger(&p.dispenser.trigger, &plan.base);
    for r in cameras.iter().chain(gps.iter()).chain([&trigger]) {
        check(
            checks,
            r.what.clone(),
            r.status,
            format!("{} {}: {}", r.kind, r.target, r.detail),
        );
    }
    ProfileReport {
        path: plan.source.clone(),
        name: p.name.as_str().to_string(),
        models: vec![model],
        policies,
        disk,
        cameras,
        gps,
        trigger,
    }
}

fn classifier(
    args: &DoctorArgs,
    plan: &RunPlan,
    library: &OrtLibrary,
    offered: &[String],
) -> ModelChoice {
    let cfg = &plan.inference;
    let c = &plan.profile.classifier;
    let preference: Vec<Preference> = cfg
        .providers
        .iter()
        .map(|s| {
            let name = rgs_infer::providers::ort_name(s.kind);
            Preference {
                provider: s.kind.as_str().to_string(),
                onnxruntime_name: name,
                offered: offered.iter().any(|o| o == name),
            }
        })
        .collect();
    let (engine_cache, engine_cache_note) = match cfg
        .providers
        .iter()
        .find_map(|s| s.engine_cache_dir.as_ref())
    {
        Some(root) => {
            let release = library.version.as_deref().unwrap_or("unknown");
            let v = rgs_infer::engine_cache::tensorrt_version(release);
            (
                Some(rgs_infer::engine_cache::engine_cache_dir(
                    root,
                    &plan.hashes.model,
                    &v,
                )),
                v.note(),
            )
        }
        None => (None, None),
    };
    let mut choice = ModelChoice {
        model: "classifier".into(),
        path: cfg.model_path.clone(),
        sha256: plan.hashes.model.clone(),
        preference,
        fallback: c.provider_fallback.as_str(),
        provider: None,
        why: String::new(),
        attempts: Vec::new(),
        engine_cache,
        engine_cache_note,
    };
    if let Some(e) = &library.error {
        choice.why = format!("no ONNX Runtime: {e}");
        return choice;
    }
    let mut run_cfg = cfg.clone();
    run_cfg.dylib_path = args.onnxruntime.clone();
    let list: Vec<&str> = cfg.providers.iter().map(|s| s.kind.as_str()).collect();
    match rgs_infer::Engine::new(run_cfg) {
        Ok(engine) => {
            let used = engine.provider();
            choice.provider = Some(used.as_str().to_string());
            choice.attempts = engine.provider_attempts().to_vec();
            let failed: Vec<String> = choice
                .attempts
                .iter()
                .filter_map(|a| Some(format!("{}: {}", a.provider, a.failure.as_ref()?)))
                .collect();
            choice.why = if failed.is_empty() {
                format!("first of [{}], and it starts", list.join(", "))
            } else {
                format!(
                    "falls back from [{}]: {}; `provider_fallback: warn` allows it",
                    list.join(", "),
                    failed.join("; ")
                )
            };
        }
        Err(e) => choice.why = e.to_string(),
    }
    choice
}

fn disk(args: &DoctorArgs, plan: &RunPlan, checks: &mut Vec<Check>) -> Option<Disk> {
    let out = rgs_engine::summary::OutputPaths::from_plan(plan, args.out.as_deref());
    let folder = match &args.out {
        Some(d) => d.clone(),
        None => out
            .decision_log
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from(".")),
    };
    let Some(measured_at) = probes::existing_ancestor(&folder) else {
        check(
            checks,
            "disk",
            Status::Fail,
            format!("no existing folder above {}", folder.display()),
        );
        return None;
    };
    if let Err(e) = probes::writable(&measured_at) {
        check(checks, "outputs", Status::Fail, e.to_string());
    }
    let estimate = estimate::estimate(plan, out.overlays.is_some());
    let (free_bytes, total_bytes) = match probes::free_space(&measured_at) {
        Ok(v) => v,
        Err(e) => {
            check(
                checks,
                "disk",
                Status::Fail,
                format!("statvfs {}: {e}", measured_at.display()),
            );
            return None;
        }
    };
    let hours = free_bytes as f64 / estimate.bytes_per_hour.max(1.0);
    let status = if hours < 1.0 {
        Status::Fail
    } else if hours < estimate::SURVEY_DAY_HOURS {
        Status::Warn
    } else {
        Status::Ok
    };
    check(
        checks,
        "disk",
        status,
        format!(
            "{} free at {}: {hours:.1} h at {}/h ({})",
            estimate::human_bytes(free_bytes as f64),
            measured_at.display(),
            estimate::human_bytes(estimate.bytes_per_hour),
            estimate.summary()
        ),
    );
    Some(Disk {
        folder,
        measured_at,
        free_bytes,
        total_bytes,
        estimate,
        hours,
    })
}

/// The report as one screen of text.
pub fn render(r: &Report) -> String {
    let mut s = String::from("rgs doctor: what this machine can run\n");
    let mut profile_header_done = false;
    for c in &r.checks {
        let machine = matches!(
            c.name.as_str(),
            "onnxruntime" | "providers" | "gpu" | "clock"
        );
        if !machine && !profile_header_done {
            if let Some(p) = &r.profile {
                s.push_str(&format!("profile {} ({})\n", p.path, p.name));
            }
            profile_header_done = true;
        }
        s.push_str(&format!(
            "  {} {:<13} {}\n",
            c.status.label(),
            c.name,
            c.detail
        ));
    }
    let fails = r.checks.iter().filter(|c| c.status == Status::Fail).count();
    let warns = r.checks.iter().filter(|c| c.status == Status::Warn).count();
    if fails > 0 {
        s.push_str(&format!(
            "verdict: cannot run here as written ({fails} problem(s), {warns} warning(s)); exit 1\n"
        ));
    } else {
        s.push_str(&format!("verdict: can run here ({warns} warning(s))\n"));
    }
    s
}
