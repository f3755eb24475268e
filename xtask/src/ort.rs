//! ONNX Runtime for the project: the shared library of the pinned PyPI wheel
//! `onnxruntime` (installed into `.venv/` from `xtask/requirements.txt`), linked as
//! `<root>/.tools/onnxruntime/lib/libonnxruntime.so`, the project-local default that
//! `rgs-infer` loads (`ort` with `load-dynamic`). Idempotent.

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// The ONNX Runtime version pinned in `xtask/requirements.txt`.
pub const ORT_VERSION: &str = "1.31.1";

/// `<root>/.tools/onnxruntime/lib/libonnxruntime.so`.
pub fn dylib_path(root: &Path) -> PathBuf {
    root.join(".tools")
        .join("onnxruntime")
        .join("lib")
        .join("libonnxruntime.so")
}

/// Finds the wheel's `libonnxruntime.so.<version>` in `.venv/lib/python3.*/site-packages`.
fn wheel_library(root: &Path) -> Result<PathBuf> {
    let lib = root.join(".venv").join("lib");
    let name = format!("libonnxruntime.so.{ORT_VERSION}");
    let entries = std::fs::read_dir(&lib)
        .with_context(|| format!("reading {} (run `cargo xtask setup`)", lib.display()))?;
    for entry in entries.flatten() {
        let dir = entry.file_name().to_string_lossy().to_string();
        if !dir.starts_with("python3") {
            continue;
        }
        let cand = entry
            .path()
            .join("site-packages")
            .join("onnxruntime")
            .join("capi")
            .join(&name);
        if cand.is_file() {
            return Ok(cand);
        }
    }
    bail!(
        "{name} not found under {}/python3.*/site-packages/onnxruntime/capi: is onnxruntime=={ORT_VERSION} in xtask/requirements.txt?",
        lib.display()
    )
}

/// Links the wheel's library as the project-local default (replacing a stale link).
pub fn ensure_onnxruntime(root: &Path) -> Result<()> {
    let target = wheel_library(root)?;
    let link = dylib_path(root);
    if std::fs::read_link(&link).ok().as_deref() == Some(target.as_path()) {
        return Ok(());
    }
    let dir = link.parent().context("library path has no parent")?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    if link.symlink_metadata().is_ok() {
        std::fs::remove_file(&link)
            .with_context(|| format!("removing stale {}", link.display()))?;
    }
    std::os::unix::fs::symlink(&target, &link)
        .with_context(|| format!("linking {} -> {}", link.display(), target.display()))?;
    eprintln!("xtask: linked {} -> {}", link.display(), target.display());
    Ok(())
}

/// Environment for the test run: `ORT_DYLIB_PATH` at the project-local library.
pub fn test_env(root: &Path) -> Vec<(String, String)> {
    vec![(
        "ORT_DYLIB_PATH".to_string(),
        dylib_path(root).to_string_lossy().to_string(),
    )]
}
