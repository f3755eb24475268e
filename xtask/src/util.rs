//! Small process helpers shared by the xtask commands.

use anyhow::{Context, Result, bail};
use std::path::Path;
use std::process::Command;

/// The cargo that runs this xtask (so that the same toolchain is used throughout).
pub fn cargo() -> String {
    std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string())
}

/// Runs a command in `dir`, echoing it, and fails when it exits non-zero.
pub fn run(dir: &Path, program: &str, args: &[&str]) -> Result<()> {
    run_with_env(dir, program, args, &[])
}

/// Like [`run`], with extra environment variables.
pub fn run_with_env(
    dir: &Path,
    program: &str,
    args: &[&str],
    env: &[(String, String)],
) -> Result<()> {
    eprintln!("xtask: $ {program} {}", args.join(" "));
    let status = Command::new(program)
        .args(args)
        .current_dir(dir)
        .envs(env.iter().map(|(k, v)| (k.as_str(), v.as_str())))
        .status()
        .with_context(|| format!("could not start `{program}`"))?;
    if !status.success() {
        bail!("`{program} {}` failed with {status}", args.join(" "));
    }
    Ok(())
}

/// Like [`run_with_env`], with stdout and stderr written to `log` (for a command that runs
/// beside another, so that their outputs do not interleave).
pub fn run_logged(
    dir: &Path,
    program: &str,
    args: &[&str],
    env: &[(String, String)],
    log: &Path,
) -> Result<()> {
    eprintln!(
        "xtask: $ {program} {} (output in {})",
        args.join(" "),
        log.display()
    );
    if let Some(parent) = log.parent() {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    let out = std::fs::File::create(log).with_context(|| format!("creating {}", log.display()))?;
    let err = out
        .try_clone()
        .with_context(|| format!("opening {} twice", log.display()))?;
    let status = Command::new(program)
        .args(args)
        .current_dir(dir)
        .envs(env.iter().map(|(k, v)| (k.as_str(), v.as_str())))
        .stdout(out)
        .stderr(err)
        .status()
        .with_context(|| format!("could not start `{program}`"))?;
    if !status.success() {
        bail!("`{program} {}` failed with {status}", args.join(" "));
    }
    Ok(())
}

/// True when `cmd --version` runs and exits 0.
pub fn found(cmd: &str) -> bool {
    Command::new(cmd)
        .arg("--version")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// True when this process runs as root (`id -u` is 0).
pub fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

/// Runs one step of a command and prints how long it took (`xtask: STEP took N s`), so that
/// a CI log shows where its time went (docs/performance.md keeps the figures).
pub fn timed<T>(step: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
    let started = std::time::Instant::now();
    let out = f();
    let secs = started.elapsed().as_secs_f64();
    match &out {
        Ok(_) => eprintln!("xtask: {step} took {secs:.0} s"),
        Err(_) => eprintln!("xtask: {step} failed after {secs:.0} s"),
    }
    out
}
