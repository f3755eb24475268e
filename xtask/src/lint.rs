//! Clippy as the workspace wrapper of an ordinary build: `cargo clippy` runs `cargo check`
//! with `RUSTC_WORKSPACE_WRAPPER=clippy-driver` and its lint arguments in `CLIPPY_ARGS`; the
//! same two variables on `cargo test` lint the workspace's crates while compiling them, and
//! leave the dependencies to rustc, compiled once for the build and the lints together.

use anyhow::{Context, Result, bail};
use std::path::PathBuf;
use std::process::Command;

/// The lint arguments of `cargo clippy -- -D warnings`, joined as cargo-clippy joins them.
const CLIPPY_ARGS: &str = "-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__";

/// The toolchain's `clippy-driver`, beside the `rustc` that cargo runs.
fn clippy_driver() -> Result<PathBuf> {
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".to_string());
    let out = Command::new(&rustc)
        .args(["--print", "sysroot"])
        .output()
        .with_context(|| format!("could not start `{rustc} --print sysroot`"))?;
    if !out.status.success() {
        bail!("`{rustc} --print sysroot` failed with {}", out.status);
    }
    let sysroot = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    let driver = sysroot.join("bin").join("clippy-driver");
    if !driver.is_file() {
        bail!(
            "{} is missing: add clippy to the toolchain (rustup component add clippy)",
            driver.display()
        );
    }
    Ok(driver)
}

/// The environment that makes a cargo build lint as `cargo clippy -- -D warnings` does.
pub fn clippy_env() -> Result<Vec<(String, String)>> {
    Ok(vec![
        (
            "RUSTC_WORKSPACE_WRAPPER".to_string(),
            clippy_driver()?.display().to_string(),
        ),
        ("CLIPPY_ARGS".to_string(), CLIPPY_ARGS.to_string()),
    ])
}
