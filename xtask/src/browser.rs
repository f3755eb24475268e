//! Headless Chromium for the report test (Debian's `chromium` package). Installed with
//! apt-get when missing and this process may (root, apt-get present); otherwise the tests
//! that need it say so.

use crate::util;
use anyhow::Result;
use std::path::Path;

/// Makes sure `chromium` is on PATH, installing Debian's package when possible.
pub fn ensure_chromium(root: &Path) -> Result<()> {
    if util::found("chromium") {
        return Ok(());
    }
    if !(util::is_root() && util::found("apt-get")) {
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
