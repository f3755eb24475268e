//! What `rgs --version` prints and every decision record's `runtime` says: the version, the
//! commit it was built from, the WIT versions of `rgs:policy` it hosts, the ONNX Runtime.

use rgs_log::RuntimeInfo;

/// The crate version.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
/// The git commit (`build.rs`: `RGS_GIT_COMMIT`, else `git rev-parse --short HEAD`, else
/// `unknown`).
pub const COMMIT: &str = env!("RGS_GIT_COMMIT");

/// The WIT packages this runtime hosts (`rgs:policy@1.0.0`, ...).
pub fn wit_versions() -> Vec<String> {
    rgs_policy_host::ACCEPTED_WIT_VERSIONS
        .iter()
        .map(|v| format!("rgs:policy@{v}"))
        .collect()
}

/// The runtime record for a run that loaded `onnxruntime` (its version and build string).
pub fn runtime_info(onnxruntime: &str) -> RuntimeInfo {
    RuntimeInfo {
        version: VERSION.to_string(),
        commit: COMMIT.to_string(),
        wit: wit_versions(),
        onnxruntime: onnxruntime.to_string(),
    }
}

/// The text of `rgs --version`: loads ONNX Runtime as a run would (`--onnxruntime`,
/// `ORT_DYLIB_PATH`, the project-local library) and says which, or why not.
pub fn version_text() -> String {
    let ort = match rgs_infer::runtime::environment(None) {
        Ok((_, path)) => format!(
            "{} ({})",
            rgs_infer::runtime::ort_version(path),
            path.display()
        ),
        Err(e) => format!("not loaded ({e})"),
    };
    format!(
        "rgs {VERSION}\ncommit: {COMMIT}\nwit: {}\nonnxruntime: {ort}\n",
        wit_versions().join(", ")
    )
}
