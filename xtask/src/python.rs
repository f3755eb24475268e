//! The project-local Python environment (`.venv/`) with the pinned tools of
//! `xtask/requirements.txt`. Re-installed only when the requirements change.

use crate::util;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// Path of the venv's interpreter.
pub fn venv_python(root: &Path) -> PathBuf {
    root.join(".venv").join("bin").join("python")
}

/// Creates `.venv` and installs the requirements when they changed since last time.
pub fn ensure_venv(root: &Path) -> Result<()> {
    let req = root.join("xtask").join("requirements.txt");
    let wanted =
        std::fs::read_to_string(&req).with_context(|| format!("reading {}", req.display()))?;
    let stamp = root.join(".venv").join("rgs-requirements.stamp");
    let py = venv_python(root);
    if py.exists() && std::fs::read_to_string(&stamp).ok().as_deref() == Some(wanted.as_str()) {
        return Ok(());
    }
    let system = find_system_python()?;
    if !py.exists() {
        util::run(root, &system, &["-m", "venv", ".venv"])?;
    }
    let py_s = py.to_string_lossy().to_string();
    util::run(
        root,
        &py_s,
        &[
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "-r",
            "xtask/requirements.txt",
        ],
    )?;
    std::fs::write(&stamp, wanted).with_context(|| format!("writing {}", stamp.display()))?;
    Ok(())
}

fn find_system_python() -> Result<String> {
    for cand in ["python3", "python"] {
        if std::process::Command::new(cand)
            .arg("--version")
            .output()
            .map(|o| o.status.success())
            .unwrap_or(false)
        {
            return Ok(cand.to_string());
        }
    }
    bail!(
        "no python3 found on PATH: install Python 3.10+ (Debian: apt-get install python3 python3-venv)"
    )
}

/// Environment for the test run: tests find the project's Python through `RGS_PYTHON`.
/// Whether a test may skip for something absent (`../shared/data`, Chromium, a Python
/// plugin) is the caller's `RGS_REQUIRE_DATA`, passed through: `.ci/run` sets it to 1.
pub fn test_env(root: &Path) -> Vec<(String, String)> {
    vec![(
        "RGS_PYTHON".to_string(),
        venv_python(root).to_string_lossy().to_string(),
    )]
}

/// Builds the `rgs` Python package (crates/python: the PyO3 extension and `rgs-batch`) with
/// maturin into a wheel and installs it into `.venv`. The wheel is built with the `dev`
/// profile in the workspace's one target directory, so it reuses what `cargo build` already
/// compiled (wasmtime and ort are built once). Cargo's own incremental build makes an
/// unchanged package a few seconds' work.
pub fn ensure_rgs_package(root: &Path) -> Result<()> {
    let maturin = root.join(".venv").join("bin").join("maturin");
    let py = venv_python(root);
    let wheels = root.join("target").join("wheels");
    let _ = std::fs::remove_dir_all(&wheels);
    util::run(
        root,
        &maturin.to_string_lossy(),
        &[
            "build",
            "--profile",
            "dev",
            "--manifest-path",
            "crates/python/Cargo.toml",
            "--interpreter",
            &py.to_string_lossy(),
            "--out",
            &wheels.to_string_lossy(),
            "--quiet",
        ],
    )?;
    let wheel = std::fs::read_dir(&wheels)
        .with_context(|| format!("reading {}", wheels.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "whl"))
        .with_context(|| format!("maturin wrote no wheel into {}", wheels.display()))?;
    util::run(
        root,
        &py.to_string_lossy(),
        &[
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "--no-deps",
            "--force-reinstall",
            &wheel.to_string_lossy(),
        ],
    )
}
