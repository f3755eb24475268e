//! Headless Chromium for the report test (Debian's `chromium` package). Installed with
//! apt-get when missing and this process may (root, apt-get present); otherwise the tests
//! that need it say so.

use crate::util;
use anyhow::Result;
use std::path::Path;
use std::process::Command;

fn found(cmd: &str) -> bool {
    Command::new(cmd)
        .arg("--version")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

/// Makes sure `chromium` is on PATH, installing Debian's package when possible.
pub fn ensure_chromium(root: &Path) -> Result<()> {
    if found("chromium") {
        return Ok(());
    }
    if !(is_root() && found("apt-get")) {
        eprintln!(
            "xtask: chromium is not installed and cannot be installed here (needs root and apt-get); the report rendering test will fail until it is: apt-get install chromium"
        );
        return Ok(());
    }
    let env = [("DEBIAN_FRONTEND".to_string(), "noninteractive".to_string())];
    util::run_with_env(root, "apt-get", &["update", "-qq"], &env)?;
    util::run_with_env(root, "apt-get", &["install", "-y", "-qq", "chromium"], &env)?;
    Ok(())
}
