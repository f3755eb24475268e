//! `rgs plugin new NAME`: a Rust policy plugin crate that builds and passes its
//! tests as generated, and `rgs plugin build DIR`: its component. The Python path
//! (`--lang python`, componentize-py) is [`python`].

use std::path::{Path, PathBuf};
use std::process::Command;

mod python;

pub use python::{COMPONENTIZE_PY_VERSION, build_python, is_python_plugin, new_python_plugin};

/// Errors of scaffolding or building a plugin.
#[derive(Debug, thiserror::Error)]
pub enum ScaffoldError {
    #[error(
        "plugin name `{0}` must be 1 to 48 characters: lowercase letters, digits and `-`, starting with a letter"
    )]
    BadName(String),
    #[error("{0} already exists; choose another folder")]
    Exists(PathBuf),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("building {dir}: {message}")]
    Build { dir: PathBuf, message: String },
    #[error(
        "componentize-py (which builds a Python plugin) is not installed: looked in {looked}; install it in the Python environment RGS_PYTHON names, or on PATH: pip install componentize-py=={version}"
    )]
    NoComponentizePy {
        looked: String,
        version: &'static str,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ScaffoldError + '_ {
    move |source| ScaffoldError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Checks a plugin name.
pub fn check_name(name: &str) -> Result<(), ScaffoldError> {
    let ok = !name.is_empty()
        && name.len() <= 48
        && name.starts_with(|c: char| c.is_ascii_lowercase())
        && name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-')
        && !name.ends_with('-');
    if ok {
        Ok(())
    } else {
        Err(ScaffoldError::BadName(name.to_string()))
    }
}

const LIB_RS: &str = r##"//! Policy `{{name}}`: deploy iff the mean `deploy` probability over all patches
//! exceeds alpha. Replace with your rule; keep the tests passing.

use rgs_sdk::settings::SettingsError;
use rgs_sdk::{
    Asset, Decision, FrameAnalysis, FrameContext, FrameError, Level, Metadata, Policy,
};

pub struct MeanDeploy;

/// The policy's settings: none yet. A field added here is a setting (`#[serde(default)]`
/// for an optional one); declare it in `settings_schema` too, which the host checks first.
#[derive(Debug, rgs_sdk::serde::Deserialize)]
#[serde(crate = "rgs_sdk::serde", deny_unknown_fields)]
pub struct Settings {}

/// Why the policy cannot start or decide (the host gets the message).
#[derive(Debug, thiserror::Error)]
pub enum MeanDeployError {
    /// Settings it does not take (the message names the key and what was expected).
    #[error(transparent)]
    Settings(#[from] SettingsError),
    /// The frame analysis is malformed, lacks alpha or the `deploy` class.
    #[error(transparent)]
    Frame(#[from] FrameError),
}

impl Policy for MeanDeploy {
    type Error = MeanDeployError;

    fn metadata() -> Metadata {
        Metadata {
            name: "{{name}}".to_string(),
            version: env!("CARGO_PKG_VERSION").to_string(),
            levels: vec![Level::Patch, Level::Image],
            settings_schema: r#"{"type": "object", "additionalProperties": false}"#.to_string(),
            needs_alpha: true,
        }
    }

    fn init(settings: &str, _assets: Vec<Asset>) -> Result<Self, MeanDeployError> {
        let Settings {} = rgs_sdk::settings::parse(settings)?;
        Ok(MeanDeploy)
    }

    fn decide(&mut self, frame: &FrameAnalysis) -> Result<Decision, MeanDeployError> {
        frame.check()?;
        let alpha = frame.require_alpha()?;
        let k = frame.class_index("deploy")?;
        let n = frame.classes.len();
        let (mut sum, mut count) = (0.0f32, 0usize);
        for cam in &frame.cameras {
            for p in cam.patches(n) {
                sum += p[k];
                count += 1;
            }
        }
        let score = (sum / count.max(1) as f32).clamp(0.0, 1.0);
        let deploy = score > alpha;
        Ok(Decision {
            deploy,
            score,
            sides: Vec::new(),
            coverage: None,
            reason: format!("mean p(deploy) {score:.3} {} alpha {alpha:.3}", if deploy { ">" } else { "<=" }),
        })
    }

    /// The same rule, told what the boat knew (position, speed, the latency budget), with a
    /// line to the decision log saying where it was taken.
    fn decide_in(&mut self, frame: &FrameAnalysis, context: &FrameContext) -> Result<Decision, MeanDeployError> {
        let d = self.decide(frame)?;
        let at = match context.position {
            Some(p) => format!("{:.5}, {:.5}", p.latitude, p.longitude),
            None => "no fix".to_string(),
        };
        rgs_sdk::log::debug(format!("frame {} ({at}): {}", frame.frame_index, d.reason));
        Ok(d)
    }
}

rgs_sdk::register_policy!(MeanDeploy);

#[cfg(test)]
mod tests {
    use super::*;
    use rgs_sdk::{Camera, LogLevel};

    fn frame(p_deploy: f32) -> FrameAnalysis {
        let rest = (1.0 - p_deploy) / 2.0;
        FrameAnalysis {
            frame_index: 0,
            timestamp_ns: None,
            level: Level::Patch,
            classes: vec!["no_deploy".into(), "coral".into(), "deploy".into()],
            alpha: Some(0.5),
            cameras: vec![Camera {
                id: "port-0".into(),
                side: "port".into(),
                rows: 1,
                cols: 2,
                probs: vec![rest, rest, p_deploy, rest, rest, p_deploy],
            }],
        }
    }

    #[test]
    fn deploys_above_alpha_only() {
        let mut p = MeanDeploy::init("{}", vec![]).unwrap();
        assert!(p.decide(&frame(0.8)).unwrap().deploy);
        assert!(!p.decide(&frame(0.5)).unwrap().deploy);
        assert!(MeanDeploy::init("", vec![]).is_ok());
        let Err(e) = MeanDeploy::init(r#"{"x": 1}"#, vec![]) else {
            panic!("an unknown setting was accepted");
        };
        assert_eq!(e.to_string(), "invalid settings: unknown field `x`, there are no fields");
    }

    #[test]
    fn says_where_it_decided() {
        let mut p = MeanDeploy::init("{}", vec![]).unwrap();
        p.decide_in(&frame(0.8), &FrameContext::default()).unwrap();
        let lines = rgs_sdk::log::take();
        assert_eq!(lines.len(), 1);
        assert_eq!(lines[0].0, LogLevel::Debug);
        assert!(lines[0].1.contains("(no fix): mean p(deploy) 0.800"), "{:?}", lines);
    }
}
"##;

const CASES_YAML: &str = r#"# `rgs plugin test {{name}}.wasm --cases cases.yaml`: frames in, expected decisions out.
# Patch letters: N no_deploy, C coral, D deploy (p = 0.8 for that class, 0.1 for the others).
plugin: {{name}}
classes: [no_deploy, coral, deploy]
level: patch
settings: {}
cases:
  - name: every patch deploy, mean 0.8 > 0.5 deploys
    alpha: 0.5
    cameras:
      - {id: down, side: centre, rows: 1, cols: 2, patches: "DD"}
    expect: {deploy: true, score: 0.8}
  - name: half deploy, mean 0.45 <= 0.5 holds
    alpha: 0.5
    cameras:
      - {id: down, side: centre, rows: 1, cols: 2, patches: "DN"}
    expect: {deploy: false, score: 0.45}
"#;

/// The SDK a new plugin crate depends on.
#[derive(Debug, Clone, Copy)]
pub enum Sdk<'a> {
    /// An SDK crate already on this machine (`rgs plugin new --sdk DIR`: a checkout's
    /// `plugins/rgs-sdk`).
    At(&'a Path),
    /// The SDK, its types crate and its WIT as this `rgs` was built with them, written beside
    /// the plugin (`DIR/rgs-sdk/`): a scaffold that builds with nothing but `rgs` and cargo.
    Bundled,
}

/// The SDK's files as built into `rgs`, and where they go under `DIR/rgs-sdk/`: the layout
/// of the checkout's `plugins/` (the SDK's `wit_bindgen::generate!` reads `../wit/v1.1.0`,
/// the types crate includes the frozen 1.0 types from `../../sdk/src/types.rs`).
const BUNDLED_SDK: [(&str, &str); 10] = [
    ("rgs-sdk/Cargo.toml", SDK_MANIFEST),
    (
        "rgs-sdk/src/settings.rs",
        include_str!("../../../plugins/rgs-sdk/src/settings.rs"),
    ),
    (
        "rgs-sdk/src/lib.rs",
        include_str!("../../../plugins/rgs-sdk/src/lib.rs"),
    ),
    (
        "rgs-sdk/src/bindings.rs",
        include_str!("../../../plugins/rgs-sdk/src/bindings.rs"),
    ),
    (
        "rgs-sdk/src/log.rs",
        include_str!("../../../plugins/rgs-sdk/src/log.rs"),
    ),
    (
        "rgs-sdk/src/policy.rs",
        include_str!("../../../plugins/rgs-sdk/src/policy.rs"),
    ),
    ("types/Cargo.toml", TYPES_MANIFEST),
    (
        "types/src/lib.rs",
        include_str!("../../../plugins/types/src/lib.rs"),
    ),
    (
        "sdk/src/types.rs",
        include_str!("../../../plugins/sdk/src/types.rs"),
    ),
    (
        "wit/v1.1.0/policy.wit",
        include_str!("../../../plugins/wit/v1.1.0/policy.wit"),
    ),
];

/// The SDK's manifest outside the RGS workspace: the workspace's pins written out (a test,
/// `bundled_sdk_manifests_match_the_workspace`, fails when they drift).
pub const SDK_MANIFEST: &str = r#"[package]
name = "rgs-sdk"
description = "SDK for RGS decision-policy plugins (WebAssembly components of WIT rgs:policy@1.1.0)"
version = "0.1.0"
edition = "2024"
license = "Apache-2.0"
publish = false

[dependencies]
rgs-policy-types = { path = "../types" }
serde = { version = "1", features = ["derive"] }
serde_json = "1"
serde_path_to_error = "0.1"
thiserror = "2"
wit-bindgen = { version = "=0.60.0", default-features = false, features = ["macros", "realloc", "std"] }
"#;

/// The types crate's manifest outside the RGS workspace (checked as [`SDK_MANIFEST`] is).
pub const TYPES_MANIFEST: &str = r#"[package]
name = "rgs-policy-types"
description = "The plugin-facing types of RGS decision policies"
version = "0.1.0"
edition = "2024"
license = "Apache-2.0"
publish = false

[dependencies]
thiserror = "2"
"#;

/// Writes a new plugin crate `dir` (which must not exist) depending on `sdk` (with
/// [`Sdk::Bundled`], the SDK is written under `dir/rgs-sdk/`). Returns the files written.
pub fn new_plugin(dir: &Path, name: &str, sdk: Sdk<'_>) -> Result<Vec<PathBuf>, ScaffoldError> {
    check_name(name)?;
    if dir.exists() {
        return Err(ScaffoldError::Exists(dir.to_path_buf()));
    }
    let mut written = Vec::new();
    let sdk_dep = match sdk {
        Sdk::At(path) => {
            let path = path.canonicalize().map_err(io(path))?;
            format!("{:?}", path.display().to_string())
        }
        Sdk::Bundled => {
            for (rel, text) in BUNDLED_SDK {
                let path = dir.join("rgs-sdk").join(rel);
                if let Some(parent) = path.parent() {
                    std::fs::create_dir_all(parent).map_err(io(parent))?;
                }
                std::fs::write(&path, text).map_err(io(&path))?;
                written.push(path);
            }
            "\"rgs-sdk/rgs-sdk\"".to_string()
        }
    };
    let cargo = format!(
        "[package]\nname = \"{name}\"\nversion = \"0.1.0\"\nedition = \"2024\"\npublish = false\n\n\
         [lib]\ncrate-type = [\"cdylib\", \"rlib\"]\n\n\
         [dependencies]\nrgs-sdk = {{ path = {sdk_dep} }}\nthiserror = \"2\"\n\n\
         # A standalone crate, not a member of an enclosing workspace.\n[workspace]\n"
    );
    let readme = format!(
        "# {name}\n\nAn RGS decision-policy plugin (WIT `rgs:policy@1.1.0`).\n\n\
         - `cargo test`: the policy's unit tests, natively.\n\
         - `rgs plugin build .`: builds `{name}.wasm`, the component (needs the rustup target \
           `wasm32-unknown-unknown`).\n\
         - `rgs plugin inspect {name}.wasm`, `rgs plugin test {name}.wasm --cases cases.yaml`.\n"
    );
    let files = [
        (dir.join("Cargo.toml"), cargo),
        (
            dir.join("src").join("lib.rs"),
            LIB_RS.replace("{{name}}", name),
        ),
        (dir.join("README.md"), readme),
        (dir.join("cases.yaml"), CASES_YAML.replace("{{name}}", name)),
        (dir.join(".gitignore"), "/target/\n/*.wasm\n".to_string()),
    ];
    std::fs::create_dir_all(dir.join("src")).map_err(io(dir))?;
    for (path, text) in files {
        std::fs::write(&path, text).map_err(io(&path))?;
        written.push(path);
    }
    Ok(written)
}

/// Builds the plugin at `dir` into `dir/<name>.wasm`: a Python one ([`is_python_plugin`])
/// with componentize-py ([`build_python`]; `target_dir` is not used), else a Rust crate
/// ([`build_component`]).
pub fn build(dir: &Path, target_dir: Option<&Path>) -> Result<PathBuf, ScaffoldError> {
    if is_python_plugin(dir) {
        build_python(dir)
    } else {
        build_component(dir, target_dir)
    }
}

/// Builds the plugin crate at `dir` for wasm32-unknown-unknown (release) and
/// writes its component as `<dir>/<crate name>.wasm`. Returns that path.
///
/// `dir` may be relative (to the current directory; cargo runs inside it, so it is made
/// absolute first). The target folder is `target_dir`, else `CARGO_TARGET_DIR` (a folder
/// shared by several plugins keeps each new one from being another cold build), else
/// `<dir>/target`. Cargo's output is shown as it builds; when it fails, its `error` lines
/// (or its last lines) are the error's message.
pub fn build_component(dir: &Path, target_dir: Option<&Path>) -> Result<PathBuf, ScaffoldError> {
    let dir = &std::path::absolute(dir).map_err(io(dir))?;
    let berr = |message: String| ScaffoldError::Build {
        dir: dir.to_path_buf(),
        message,
    };
    let manifest = dir.join("Cargo.toml");
    let text = std::fs::read_to_string(&manifest).map_err(io(&manifest))?;
    let name = text
        .lines()
        .find_map(|l| {
            let l = l.trim();
            let v = l
                .strip_prefix("name")?
                .trim_start()
                .strip_prefix('=')?
                .trim();
            Some(v.trim_matches('"').to_string())
        })
        .ok_or_else(|| berr("Cargo.toml has no package name".to_string()))?;
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
    let target = match target_dir
        .map(Path::to_path_buf)
        .or_else(|| std::env::var_os("CARGO_TARGET_DIR").map(PathBuf::from))
    {
        Some(t) => std::path::absolute(&t).map_err(io(&t))?,
        None => dir.join("target"),
    };
    let mut child = Command::new(&cargo)
        .args([
            "build",
            "--release",
            "--target",
            "wasm32-unknown-unknown",
            "--target-dir",
        ])
        .arg(&target)
        .current_dir(dir)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .map_err(|e| berr(format!("cannot run {cargo}: {e}")))?;
    let diagnostics = child
        .stderr
        .take()
        .map(echo_keeping_errors)
        .unwrap_or_default();
    let status = child
        .wait()
        .map_err(|e| berr(format!("waiting for {cargo}: {e}")))?;
    if !status.success() {
        let hint = if diagnostics.contains("wasm32-unknown-unknown") {
            "\n(is the rustup target installed? rustup target add wasm32-unknown-unknown)"
        } else {
            ""
        };
        return Err(berr(format!(
            "cargo build failed ({status}):\n{diagnostics}{hint}"
        )));
    }
    let core_path = target
        .join("wasm32-unknown-unknown")
        .join("release")
        .join(format!("{}.wasm", name.replace('-', "_")));
    let core = std::fs::read(&core_path).map_err(io(&core_path))?;
    let component = crate::componentize(&core).map_err(|e| berr(e.to_string()))?;
    let out = dir.join(format!("{name}.wasm"));
    std::fs::write(&out, component).map_err(io(&out))?;
    Ok(out)
}

/// Copies cargo's stderr to ours line by line as it comes, and returns what a failure's
/// message needs of it: every line from an `error` on (cargo's own error text), or the last
/// 20 lines when no line starts with `error`.
fn echo_keeping_errors(stderr: impl std::io::Read) -> String {
    use std::io::BufRead;
    let mut errors: Vec<String> = Vec::new();
    let mut last: std::collections::VecDeque<String> = std::collections::VecDeque::new();
    for line in std::io::BufReader::new(stderr).lines() {
        let Ok(line) = line else { break };
        eprintln!("{line}");
        if (!errors.is_empty() || line.trim_start().starts_with("error")) && errors.len() < 200 {
            errors.push(line.clone());
        }
        if last.len() == 20 {
            last.pop_front();
        }
        last.push_back(line);
    }
    if errors.is_empty() {
        last.into_iter().collect::<Vec<_>>().join("\n")
    } else {
        errors.join("\n")
    }
}

/// Copies a tool's stderr to ours line by line as it comes, and returns its last `n` lines.
fn keep_last_lines(stderr: impl std::io::Read, n: usize) -> String {
    use std::io::BufRead;
    let mut last: std::collections::VecDeque<String> = std::collections::VecDeque::new();
    for line in std::io::BufReader::new(stderr).lines() {
        let Ok(line) = line else { break };
        eprintln!("{line}");
        if last.len() == n {
            last.pop_front();
        }
        last.push_back(line);
    }
    last.into_iter().collect::<Vec<_>>().join("\n")
}
