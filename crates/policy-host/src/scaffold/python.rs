//! `rgs plugin new NAME --lang python`: a Python policy (componentize-py) that builds and
//! passes its cases as generated, with the WIT it builds against beside it; and
//! `rgs plugin build DIR` of such a folder: componentize-py writes `DIR/NAME.wasm`.

use super::{CASES_YAML, ScaffoldError, check_name, io, keep_last_lines};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// The componentize-py release RGS builds and tests Python plugins with (the pin of
/// `xtask/requirements.txt`; a test keeps them equal).
pub const COMPONENTIZE_PY_VERSION: &str = "0.25.1";

/// The WIT a Python plugin is built against, written to `DIR/wit/policy.wit`.
const WIT: &str = include_str!("../../../../plugins/wit/v1.1.0/policy.wit");

const APP_PY: &str = include_str!("python/app.py");
const README_MD: &str = include_str!("python/README.md");

/// Whether `dir` holds a Python plugin (an `app.py` and no `Cargo.toml`).
pub fn is_python_plugin(dir: &Path) -> bool {
    dir.join("app.py").is_file() && !dir.join("Cargo.toml").exists()
}

/// Writes a new Python plugin folder `dir` (which must not exist): `app.py`, `cases.yaml`,
/// `README.md`, `wit/policy.wit`, `.gitignore`. Returns the files written.
pub fn new_python_plugin(dir: &Path, name: &str) -> Result<Vec<PathBuf>, ScaffoldError> {
    check_name(name)?;
    if dir.exists() {
        return Err(ScaffoldError::Exists(dir.to_path_buf()));
    }
    let fill = |t: &str| {
        t.replace("{{name}}", name)
            .replace("{{componentize_py_version}}", COMPONENTIZE_PY_VERSION)
    };
    let files = [
        (dir.join("app.py"), fill(APP_PY)),
        (dir.join("cases.yaml"), fill(CASES_YAML)),
        (dir.join("README.md"), fill(README_MD)),
        (dir.join("wit").join("policy.wit"), WIT.to_string()),
        (
            dir.join(".gitignore"),
            "/*.wasm\n__pycache__/\n".to_string(),
        ),
    ];
    std::fs::create_dir_all(dir.join("wit")).map_err(io(dir))?;
    let mut written = Vec::new();
    for (path, text) in files {
        std::fs::write(&path, text).map_err(io(&path))?;
        written.push(path);
    }
    Ok(written)
}

/// Where componentize-py is looked for: beside `RGS_PYTHON` (the interpreter of the
/// environment it is installed in), then on `PATH`.
fn find_componentize_py() -> Result<PathBuf, ScaffoldError> {
    let mut looked = Vec::new();
    if let Some(py) = std::env::var_os("RGS_PYTHON") {
        let py = PathBuf::from(py);
        if let Some(bin) = py.parent() {
            let c = bin.join("componentize-py");
            if c.is_file() {
                return Ok(c);
            }
            looked.push(format!(
                "{} (beside RGS_PYTHON={})",
                c.display(),
                py.display()
            ));
        }
    } else {
        looked.push("RGS_PYTHON's environment (RGS_PYTHON is not set)".to_string());
    }
    if let Some(path) = std::env::var_os("PATH") {
        for dir in std::env::split_paths(&path) {
            let c = dir.join("componentize-py");
            if c.is_file() {
                return Ok(c);
            }
        }
    }
    looked.push("PATH".to_string());
    Err(ScaffoldError::NoComponentizePy {
        looked: looked.join(", "),
        version: COMPONENTIZE_PY_VERSION,
    })
}

/// The plugin's name: `NAME = "..."` in `app.py` (as the scaffold writes it), else the
/// folder's name.
fn plugin_name(dir: &Path, app: &str) -> Option<String> {
    let named = app.lines().find_map(|l| {
        let v = l
            .strip_prefix("NAME")?
            .trim_start()
            .strip_prefix('=')?
            .trim();
        let v = v
            .strip_prefix('"')
            .and_then(|v| v.strip_suffix('"'))
            .or_else(|| v.strip_prefix('\'').and_then(|v| v.strip_suffix('\'')))?;
        Some(v.to_string())
    });
    named
        .or_else(|| dir.file_name().map(|n| n.to_string_lossy().to_string()))
        .filter(|n| check_name(n).is_ok())
}

/// Builds the Python plugin at `dir` (relative to the current folder, or absolute) with
/// componentize-py against `dir/wit`, into `dir/<name>.wasm`. componentize-py's output is
/// shown as it builds; when it fails, its last lines are the error's message.
pub fn build_python(dir: &Path) -> Result<PathBuf, ScaffoldError> {
    let dir = &std::path::absolute(dir).map_err(io(dir))?;
    let berr = |message: String| ScaffoldError::Build {
        dir: dir.to_path_buf(),
        message,
    };
    let app_path = dir.join("app.py");
    let app = std::fs::read_to_string(&app_path).map_err(io(&app_path))?;
    let name = plugin_name(dir, &app).ok_or_else(|| {
        berr(
            "no plugin name: app.py has no `NAME = \"...\"` line and the folder's name is not one (lowercase letters, digits, `-`)"
                .to_string(),
        )
    })?;
    let wit = dir.join("wit");
    if !wit.is_dir() {
        return Err(berr(format!(
            "{} is missing: the WIT the plugin is built against (`rgs plugin new --lang python` writes it)",
            wit.display()
        )));
    }
    let cpy = find_componentize_py()?;
    let out = dir.join(format!("{name}.wasm"));
    let tmp = dir.join(format!(".{name}.wasm.tmp{}", std::process::id()));
    let mut child = Command::new(&cpy)
        .arg("-d")
        .arg(&wit)
        .args(["-w", "plugin", "componentize", "app", "-p"])
        .arg(dir)
        .arg("-o")
        .arg(&tmp)
        .current_dir(dir)
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| berr(format!("cannot run {}: {e}", cpy.display())))?;
    let diagnostics = child
        .stderr
        .take()
        .map(|s| keep_last_lines(s, 20))
        .unwrap_or_default();
    let status = child
        .wait()
        .map_err(|e| berr(format!("waiting for {}: {e}", cpy.display())))?;
    if !status.success() {
        let _ = std::fs::remove_file(&tmp);
        return Err(berr(format!(
            "componentize-py failed ({status}):\n{diagnostics}"
        )));
    }
    std::fs::rename(&tmp, &out).map_err(io(&out))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_name_is_app_pys_else_the_folders() {
        let d = Path::new("/x/my-policy");
        assert_eq!(
            plugin_name(d, "import json\nNAME = \"guard-2\"\n").as_deref(),
            Some("guard-2")
        );
        assert_eq!(plugin_name(d, "NAME='guard'").as_deref(), Some("guard"));
        assert_eq!(plugin_name(d, "").as_deref(), Some("my-policy"));
        assert_eq!(plugin_name(Path::new("/x/Bad_Name"), ""), None);
    }

    #[test]
    fn the_pin_is_the_one_rgs_is_built_with() {
        let req = include_str!("../../../../xtask/requirements.txt");
        assert!(
            req.lines()
                .any(|l| l.trim() == format!("componentize-py=={COMPONENTIZE_PY_VERSION}")),
            "xtask/requirements.txt pins another componentize-py"
        );
    }
}
