//! Shared helpers of the rgs-infer integration tests: generated models (cached under the
//! target dir, keyed by the generator script's hash), the project's Python, real data.
#![allow(dead_code)]

use rgs_infer::{InferenceConfig, ProviderKind, ProviderSpec};
use sha2::Digest;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

#[path = "../../../../tests/common/skip.rs"]
pub mod skip;
pub use skip::skip;

static GEN_LOCK: Mutex<()> = Mutex::new(());

/// The project's Python: `RGS_PYTHON`, else `<workspace>/.venv/bin/python`.
pub fn python() -> PathBuf {
    match rgs_infer::python::interpreter() {
        Ok(p) => p,
        Err(e) => panic!("{e}"),
    }
}

/// Runs a Python snippet / script with arguments; panics with its stderr on failure.
pub fn run_python(args: &[&str]) -> String {
    let out = Command::new(python())
        .args(args)
        .output()
        .expect("starting the project Python");
    assert!(
        out.status.success(),
        "python {args:?} failed: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).to_string()
}

/// Directory with every generated test model (generated once per script version).
pub fn models_dir() -> PathBuf {
    let _guard = GEN_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let script = rgs_infer::python::script("gen_models.py");
    let text = std::fs::read(&script).expect("reading gen_models.py");
    let hash = hex::encode(sha2::Sha256::digest(&text));
    let base = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let dir = base.join(format!("rgs-models-{}", &hash[..16]));
    if dir.join("done").exists() {
        return dir;
    }
    let tmp = tempfile::tempdir_in(&base).expect("temp dir");
    run_python(&[script.to_str().unwrap(), tmp.path().to_str().unwrap()]);
    std::fs::write(tmp.path().join("done"), b"ok").unwrap();
    let tmp_path = tmp.keep();
    // another test binary may have won the race: then use its copy
    if std::fs::rename(&tmp_path, &dir).is_err() {
        let _ = std::fs::remove_dir_all(&tmp_path);
    }
    assert!(
        dir.join("done").exists(),
        "generating models into {}",
        dir.display()
    );
    dir
}

/// A generated model's path.
pub fn model(name: &str) -> PathBuf {
    models_dir().join(format!("{name}.onnx"))
}

/// Config for the `tiny*` models (32x32, paper grid and classes).
pub fn tiny_cfg(name: &str) -> InferenceConfig {
    let mut cfg = InferenceConfig::paper_default(model(name));
    cfg.input_width = 32;
    cfg.input_height = 32;
    cfg.providers = vec![ProviderSpec::new(ProviderKind::Cpu)];
    cfg
}

/// The JPEGs of `moorea-mcr-lter/images` under the data root (`$RGS_DATA`, else
/// `<workspace>/../shared/data`), or `None` after the workspace's one skip rule
/// ([`skip::skip`]: a visible line, a failure under `RGS_REQUIRE_DATA=1`).
pub fn moorea_images(test: &str) -> Option<Vec<PathBuf>> {
    let dir = skip::data_dir("moorea-mcr-lter/images", "the real Moorea photos")?;
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{test}: reading {}: {e}", dir.display()))
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("jpg")))
        .collect();
    v.sort();
    if v.is_empty() {
        skip(format!("no JPEGs in {}", dir.display()));
        return None;
    }
    Some(v)
}

/// A committed model of `<workspace>/models/` (trained by `training/`).
pub fn committed_model(name: &str) -> PathBuf {
    let p = rgs_infer::python::workspace_root()
        .join("models")
        .join(format!("{name}.onnx"));
    assert!(p.exists(), "committed model {} is missing", p.display());
    p
}

/// Writes an RGB test image (a smooth gradient with some structure) of the given size.
pub fn write_test_image(path: &Path, width: u32, height: u32) {
    let img = image::RgbImage::from_fn(width, height, |x, y| {
        image::Rgb([
            (x * 255 / width.max(1)) as u8,
            (y * 255 / height.max(1)) as u8,
            ((x ^ y) & 0xff) as u8,
        ])
    });
    img.save(path).expect("writing a test image");
}
