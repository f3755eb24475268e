//! Built-in policy plugins: builds each plugin crate for `wasm32-unknown-unknown`
//! in release and turns the core module into a WebAssembly component with the
//! `wit-component` crate (no extra CLI).
//!
//! The build is reproducible: paths of the workspace, the cargo home and the
//! rustup sysroot are remapped, so a fresh clone in another folder gives the
//! same bytes. Fresh components land in `target-plugins/components/`; the
//! committed ones (pinned by sha256 in the shipped profiles) are in
//! `plugins/dist/`. `cargo xtask plugins --bless` copies fresh over committed;
//! the test `dist_is_reproducible` of `rgs-policy-host` fails on drift.

use crate::util;
use anyhow::{Context, Result, bail};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The built-in plugins: (cargo package, component file stem).
pub const BUILTINS: &[(&str, &str)] = &[
    ("rgs-policy-image-level", "image-level"),
    ("rgs-policy-patch-threshold", "patch-threshold"),
    ("rgs-policy-spatial-aggregation", "spatial-aggregation"),
];

const WASM_TARGET: &str = "wasm32-unknown-unknown";

/// Target folder of the plugin build (git-ignored by `/target*/`).
pub fn build_dir(root: &Path) -> PathBuf {
    root.join("target-plugins")
}

/// `cargo xtask plugins [--bless]`.
pub fn command(root: &Path, args: &[String]) -> Result<()> {
    let bless = match args {
        [] => false,
        [a] if a == "--bless" => true,
        other => bail!("usage: cargo xtask plugins [--bless] (got {other:?})"),
    };
    build(root, bless)
}

/// Setup step: builds the components; writes `plugins/dist/` files that are missing
/// (a fresh checkout has them all), warns about drift without overwriting.
pub fn ensure_plugins(root: &Path) -> Result<()> {
    build(root, false)
}

fn build(root: &Path, bless: bool) -> Result<()> {
    ensure_wasm_target(root)?;
    let cargo = util::cargo();
    let target_dir = build_dir(root);
    let flags = remap_flags(root)?;
    let mut args = vec![
        "build".to_string(),
        "--release".to_string(),
        "--locked".to_string(),
        "--target".to_string(),
        WASM_TARGET.to_string(),
        "--target-dir".to_string(),
        target_dir.to_string_lossy().to_string(),
    ];
    for (pkg, _) in BUILTINS {
        args.push("-p".to_string());
        args.push((*pkg).to_string());
    }
    let args_ref: Vec<&str> = args.iter().map(String::as_str).collect();
    let env = vec![
        ("CARGO_ENCODED_RUSTFLAGS".to_string(), flags.join("\u{1f}")),
        // Keep the plugin build independent of the caller's settings.
        ("RUSTFLAGS".to_string(), String::new()),
        ("CARGO_BUILD_RUSTFLAGS".to_string(), String::new()),
        ("SOURCE_DATE_EPOCH".to_string(), "0".to_string()),
    ];
    util::run_with_env(root, &cargo, &args_ref, &env)?;

    let out_dir = target_dir.join("components");
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let dist = root.join("plugins").join("dist");
    std::fs::create_dir_all(&dist).with_context(|| format!("creating {}", dist.display()))?;
    let mut sums = String::new();
    let mut drift = Vec::new();
    for (pkg, stem) in BUILTINS {
        let core_path = target_dir
            .join(WASM_TARGET)
            .join("release")
            .join(format!("{}.wasm", pkg.replace('-', "_")));
        let core = std::fs::read(&core_path)
            .with_context(|| format!("reading the core module {}", core_path.display()))?;
        let component = componentize(&core)
            .with_context(|| format!("turning {} into a component", core_path.display()))?;
        let fresh = out_dir.join(format!("{stem}.wasm"));
        std::fs::write(&fresh, &component)
            .with_context(|| format!("writing {}", fresh.display()))?;
        let sum = hex::encode(Sha256::digest(&component));
        let committed = dist.join(format!("{stem}.wasm"));
        let old = std::fs::read(&committed).ok();
        if bless || old.is_none() {
            std::fs::write(&committed, &component)
                .with_context(|| format!("writing {}", committed.display()))?;
        } else if old.as_deref() != Some(component.as_slice()) {
            drift.push(stem.to_string());
        }
        let kept = std::fs::read(&committed)
            .with_context(|| format!("reading {}", committed.display()))?;
        sums.push_str(&format!(
            "{}  {stem}.wasm\n",
            hex::encode(Sha256::digest(&kept))
        ));
        eprintln!(
            "xtask: plugin {stem}: {} bytes, sha256 {sum}",
            component.len()
        );
    }
    if bless || !dist.join("SHA256SUMS").exists() {
        let p = dist.join("SHA256SUMS");
        std::fs::write(&p, sums).with_context(|| format!("writing {}", p.display()))?;
    }
    if !drift.is_empty() {
        eprintln!(
            "xtask: WARNING: fresh build of [{}] differs from plugins/dist/ \
             (the test dist_is_reproducible will fail); if the change is intended, run \
             `cargo xtask plugins --bless` and update the sha256 pins in the profiles",
            drift.join(", ")
        );
    }
    Ok(())
}

/// Wraps a core module (with its `component-type` custom section from
/// wit-bindgen) into a component.
pub fn componentize(core: &[u8]) -> Result<Vec<u8>> {
    let component = wit_component::ComponentEncoder::default()
        .module(core)?
        .validate(true)
        .encode()?;
    Ok(component)
}

/// `--remap-path-prefix` flags for the workspace root, the cargo home and the
/// rustup sysroot, so that no absolute build path ends up in the artifact.
fn remap_flags(root: &Path) -> Result<Vec<String>> {
    let mut flags = Vec::new();
    let root = root
        .canonicalize()
        .with_context(|| format!("resolving {}", root.display()))?;
    flags.push(format!("--remap-path-prefix={}=/rgs", root.display()));
    if let Some(home) = cargo_home() {
        flags.push(format!("--remap-path-prefix={}=/cargo", home.display()));
    }
    let sysroot = Command::new("rustc")
        .args(["--print", "sysroot"])
        .output()
        .context("running `rustc --print sysroot`")?;
    if sysroot.status.success() {
        let s = String::from_utf8_lossy(&sysroot.stdout).trim().to_string();
        if !s.is_empty() {
            flags.push(format!("--remap-path-prefix={s}=/rustc-sysroot"));
        }
    }
    Ok(flags)
}

fn cargo_home() -> Option<PathBuf> {
    if let Some(h) = std::env::var_os("CARGO_HOME") {
        return Some(PathBuf::from(h));
    }
    std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cargo"))
}

/// Adds the rustup target `wasm32-unknown-unknown` when its standard library is missing.
fn ensure_wasm_target(root: &Path) -> Result<()> {
    let out = Command::new("rustc")
        .args(["--print", "target-libdir", "--target", WASM_TARGET])
        .output()
        .context("running `rustc --print target-libdir`")?;
    let libdir = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    let installed = out.status.success()
        && std::fs::read_dir(&libdir)
            .map(|d| {
                d.flatten()
                    .any(|e| e.file_name().to_string_lossy().starts_with("libstd-"))
            })
            .unwrap_or(false);
    if installed {
        return Ok(());
    }
    util::run(root, "rustup", &["target", "add", WASM_TARGET])
        .context("adding the rustup target wasm32-unknown-unknown (is rustup installed?)")
}
