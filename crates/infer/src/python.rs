//! The project's Python (for the research path in benchmarks and tests): `RGS_PYTHON`, else
//! `<workspace>/.venv/bin/python`, else an error saying to run `cargo xtask setup`.

use crate::error::InferError;
use std::path::{Path, PathBuf};

/// The workspace root this crate was built in (two levels above its manifest).
pub fn workspace_root() -> PathBuf {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest
        .ancestors()
        .nth(2)
        .map(Path::to_path_buf)
        .unwrap_or_else(|| manifest.to_path_buf())
}

/// The interpreter to run.
pub fn interpreter() -> Result<PathBuf, InferError> {
    if let Some(p) = std::env::var_os("RGS_PYTHON").filter(|p| !p.is_empty()) {
        return Ok(PathBuf::from(p));
    }
    let venv = workspace_root().join(".venv").join("bin").join("python");
    if venv.exists() {
        return Ok(venv);
    }
    Err(InferError::NoPython { venv })
}

/// A script of `crates/infer/scripts/`.
pub fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scripts")
        .join(name)
}
