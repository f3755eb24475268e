//! Example plugins written in other languages (`plugins/examples/`): each folder with an
//! `app.py` is a Python policy built into a component by componentize-py (installed in
//! `.venv/` from `xtask/requirements.txt`) against the frozen WIT of `rgs:policy@1.0.0`.
//! The components land in `target-plugins/examples/<name>.wasm` (not committed: they
//! carry a whole CPython and weigh ~18 MB); a stamp skips unchanged rebuilds.

use crate::util;
use anyhow::{Context, Result};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// The WIT folder the examples are built against.
const WIT_DIR: &str = "plugins/wit/v1.0.0";

/// Output folder of the example components.
pub fn out_dir(root: &Path) -> PathBuf {
    crate::plugins::build_dir(root).join("examples")
}

/// Builds every Python example whose sources changed since its last build.
pub fn ensure_python_examples(root: &Path) -> Result<()> {
    let cpy = root.join(".venv").join("bin").join("componentize-py");
    let examples = root.join("plugins").join("examples");
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(&examples)
        .with_context(|| format!("reading {}", examples.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("app.py").is_file())
        .collect();
    dirs.sort();
    let out = out_dir(root);
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    for dir in dirs {
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        let wasm = out.join(format!("{name}.wasm"));
        let stamp = out.join(format!("{name}.stamp"));
        let key = sources_key(root, &dir)?;
        if wasm.exists() && std::fs::read_to_string(&stamp).ok().as_deref() == Some(key.as_str()) {
            continue;
        }
        eprintln!("xtask: building the Python example plugin {name} (componentize-py)");
        let dir_s = dir.to_string_lossy().to_string();
        let wasm_s = wasm.to_string_lossy().to_string();
        util::run(
            root,
            &cpy.to_string_lossy(),
            &[
                "-d",
                WIT_DIR,
                "-w",
                "plugin",
                "componentize",
                "app",
                "-p",
                &dir_s,
                "-o",
                &wasm_s,
            ],
        )?;
        std::fs::write(&stamp, key).with_context(|| format!("writing {}", stamp.display()))?;
    }
    Ok(())
}

/// sha256 over the example's Python files, the WIT and the requirements (which pin
/// componentize-py).
fn sources_key(root: &Path, dir: &Path) -> Result<String> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "py"))
        .collect();
    files.sort();
    files.push(root.join(WIT_DIR).join("policy.wit"));
    files.push(root.join("xtask").join("requirements.txt"));
    let mut h = Sha256::new();
    for f in files {
        let bytes = std::fs::read(&f).with_context(|| format!("reading {}", f.display()))?;
        h.update(
            f.file_name()
                .map(|n| n.as_encoded_bytes())
                .unwrap_or_default(),
        );
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(&bytes);
    }
    Ok(hex::encode(h.finalize()))
}
