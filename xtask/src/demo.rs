//! `cargo xtask demo`: sets up only what the demo needs, makes the demo frames, runs the main
//! job on the bundled default profile and says what happened and where to look.
//!
//! What the demo needs, and nothing more (no Python extension, Ray or Chromium):
//! - ONNX Runtime: the pinned PyPI wheel `onnxruntime`, as for `cargo xtask setup`
//!   ([`crate::ort`]), in the project's `.venv`;
//! - the frame generator's packages (`demo/make_frames.py`: numpy and Pillow), with the pins
//!   of `xtask/requirements.txt`, in the same `.venv` (a later `cargo xtask setup` adds the
//!   rest there);
//! - the policy plugins the shipped profiles name (committed in `plugins/dist/`; built only
//!   when one is missing);
//! - `rgs` itself (`cargo run -p rgs`).

mod frames;
mod summary;

use crate::{ort, plugins, python, util};
use anyhow::{Context, Result, bail};
use std::path::Path;

/// The bundled default survey: the shipped profile, the committed model and plugins, and the
/// synthetic reef that `demo/make_frames.py --scene reef` draws (no data is fetched).
pub const PROFILE: &str = "profiles/spatial-aggregation.yaml";

/// Where the demo's run writes.
const OUT: &str = "out/demo";

/// The Python packages the demo needs: ONNX Runtime's wheel and the frame generator's.
const PACKAGES: &[&str] = &["onnxruntime", "numpy", "pillow"];

/// `cargo xtask demo [rgs run arguments]`. The `rgs` build (most of a fresh clone's time)
/// starts first and runs while the Python packages install and the frames are drawn.
pub fn command(root: &Path, extra: &[String]) -> Result<()> {
    let started = std::time::Instant::now();
    eprintln!("xtask: building rgs (cargo build --package rgs) while the demo's inputs are made");
    let mut build = std::process::Command::new(util::cargo())
        .args(["build", "--quiet", "--package", "rgs"])
        .current_dir(root)
        .spawn()
        .context("starting cargo build --package rgs")?;
    let prepared = setup(root).and_then(|()| frames::ensure(root));
    let built = build
        .wait()
        .context("waiting for cargo build --package rgs")?;
    prepared?;
    if !built.success() {
        bail!("cargo build --package rgs failed ({built})");
    }
    eprintln!(
        "xtask: rgs built and the demo's inputs made in {:.0} s",
        started.elapsed().as_secs_f64()
    );
    run(root, extra)
}

/// Installs what the demo needs and a fresh machine lacks (idempotent).
fn setup(root: &Path) -> Result<()> {
    ensure_packages(root)?;
    ort::ensure_onnxruntime(root)?;
    ensure_profile_plugins(root)
}

/// The lines of `xtask/requirements.txt` that pin [`PACKAGES`].
fn pins(root: &Path) -> Result<Vec<String>> {
    let req = root.join("xtask").join("requirements.txt");
    let text =
        std::fs::read_to_string(&req).with_context(|| format!("reading {}", req.display()))?;
    PACKAGES
        .iter()
        .map(|pkg| {
            text.lines()
                .map(str::trim)
                .find(|l| {
                    l.split_once("==")
                        .is_some_and(|(name, _)| name.trim().eq_ignore_ascii_case(pkg))
                })
                .map(str::to_string)
                .with_context(|| {
                    format!(
                        "{} pins no `{pkg}==...`: the demo installs the pins it finds there",
                        req.display()
                    )
                })
        })
        .collect()
}

/// `.venv` with the pins of [`PACKAGES`]: nothing to do when `cargo xtask setup` installed
/// them (its stamp lists them) or an earlier demo did (the demo's stamp).
fn ensure_packages(root: &Path) -> Result<()> {
    let pins = pins(root)?;
    let wanted = pins.join("\n") + "\n";
    let venv = root.join(".venv");
    let py = python::venv_python(root);
    let full = std::fs::read_to_string(venv.join("rgs-requirements.stamp")).unwrap_or_default();
    let demo_stamp = venv.join("rgs-demo-requirements.stamp");
    let installed = pins.iter().all(|p| full.lines().any(|l| l.trim() == p))
        || std::fs::read_to_string(&demo_stamp).ok().as_deref() == Some(wanted.as_str());
    if py.exists() && installed {
        return Ok(());
    }
    if !py.exists() {
        let Some(system) = ["python3", "python"].into_iter().find(|c| util::found(c)) else {
            bail!(
                "no python3 found on PATH: the demo needs it for ONNX Runtime's wheel and the frame generator (Debian: apt-get install python3 python3-venv)"
            );
        };
        util::run(root, system, &["-m", "venv", ".venv"])?;
    }
    let mut args = vec![
        "-m",
        "pip",
        "install",
        "--quiet",
        "--disable-pip-version-check",
    ];
    args.extend(pins.iter().map(String::as_str));
    util::run(root, &py.to_string_lossy(), &args)?;
    std::fs::write(&demo_stamp, wanted).with_context(|| format!("writing {}", demo_stamp.display()))
}

/// The `plugins/dist/*.wasm` files that the shipped profiles name; builds the built-in
/// plugins when one of them is missing.
fn ensure_profile_plugins(root: &Path) -> Result<()> {
    let mut missing = Vec::new();
    for (profile, text) in frames::shipped_profiles(root)? {
        for name in frames::names_after(&text, "plugins/dist/") {
            let path = root.join("plugins").join("dist").join(&name);
            if !path.is_file() {
                missing.push(format!("{} (named by {profile})", path.display()));
            }
        }
    }
    if missing.is_empty() {
        return Ok(());
    }
    eprintln!(
        "xtask: building the policy plugins: {} missing",
        missing.join(", ")
    );
    plugins::ensure_plugins(root)?;
    let still: Vec<&String> = missing
        .iter()
        .filter(|m| {
            let path = m.split(" (named by").next().unwrap_or(m);
            !Path::new(path).is_file()
        })
        .collect();
    if !still.is_empty() {
        bail!(
            "no built-in plugin makes {}: the profile names a plugin this repository does not build",
            still
                .iter()
                .map(|s| s.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(())
}

/// Runs the demo profile over the demo frames, then says what happened and where to look.
fn run(root: &Path, extra: &[String]) -> Result<()> {
    let out = root.join(OUT);
    if out.exists() {
        std::fs::remove_dir_all(&out).with_context(|| format!("removing {}", out.display()))?;
    }
    let cargo = util::cargo();
    let mut args = vec![
        "run",
        "--quiet",
        "--package",
        "rgs",
        "--",
        "run",
        "--profile",
        PROFILE,
        "--out",
        OUT,
    ];
    args.extend(extra.iter().map(String::as_str));
    util::run_with_env(root, &cargo, &args, &ort::test_env(root))?;
    let log = out.join("decisions.jsonl");
    let tally = summary::Tally::read(&log)?;
    eprintln!();
    for line in tally.lines(&log.strip_prefix(root).unwrap_or(&log).display().to_string()) {
        eprintln!("demo: {line}");
    }
    eprintln!("demo: where to look:");
    for (path, what) in [
        (
            "report.html",
            "the survey in a browser: the track, every decision, coral coverage",
        ),
        (
            "overlays/",
            "each frame rebuilt from its patches, tinted by class: green deploy, yellow coral, red no_deploy",
        ),
        ("track.geojson", "the track and the drops, for QGIS"),
        (
            "decisions.jsonl",
            "one record per frame set (docs/decision-log.md)",
        ),
    ] {
        if out.join(path).exists() {
            eprintln!("demo:   {OUT}/{path:<16} {what}");
        }
    }
    eprintln!(
        "demo: the other shipped profiles run on the same reef: cargo run -p rgs -- run --profile profiles/<name>.yaml (frames in demo/frames/)"
    );
    let shared = root
        .join("..")
        .join("shared")
        .join("data")
        .join("moorea-mcr-lter")
        .join("images");
    if shared.is_dir() {
        eprintln!(
            "demo: the same survey on the real Moorea photos:\n  cargo run -p rgs -- run --profile {PROFILE} --frames ../shared/data/moorea-mcr-lter/images --out out/moorea"
        );
    }
    Ok(())
}
