//! Debian's `docker-registry` (the CNCF distribution registry, 2.8) for the OCI plugin
//! tests (`tests/all/registry.rs`, issue 22), which start it on 127.0.0.1 themselves.
//! Installed with apt-get when missing and this process may (root, apt-get present);
//! otherwise the tests that need it say so.

use crate::util;
use anyhow::Result;
use std::path::Path;

/// Makes sure `docker-registry` is installed, installing Debian's package when possible.
pub fn ensure_docker_registry(root: &Path) -> Result<()> {
    if util::found("docker-registry") || Path::new("/usr/bin/docker-registry").is_file() {
        return Ok(());
    }
    if !(util::is_root() && util::found("apt-get")) {
        eprintln!(
            "xtask: docker-registry is not installed and cannot be installed here (needs root and apt-get); the OCI registry tests will fail until it is: apt-get install docker-registry"
        );
        return Ok(());
    }
    let env = [("DEBIAN_FRONTEND".to_string(), "noninteractive".to_string())];
    util::run_with_env(root, "apt-get", &["update", "-qq"], &env)?;
    // The tests start their own registry on a free port; the package's own service (port
    // 5000, where systemd runs) is not used.
    util::run_with_env(
        root,
        "apt-get",
        &[
            "install",
            "-y",
            "-qq",
            "--no-install-recommends",
            "docker-registry",
        ],
        &env,
    )?;
    Ok(())
}
