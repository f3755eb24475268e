//! What `cargo xtask dist` is asked to build ([`DistArgs`]: a target and a profile), shared
//! by the build ([`crate::dist`]) and the packaging ([`crate::package`]).

use crate::cross;
use anyhow::{Context, Result, bail};

/// The targets a package is made for.
pub const TARGETS: &[&str] = &[cross::AARCH64, "x86_64-unknown-linux-gnu"];

#[derive(Debug, Clone)]
pub struct DistArgs {
    pub target: String,
    pub profile: String,
}

impl DistArgs {
    pub fn parse(args: &[String]) -> Result<Self> {
        let mut target = host_triple();
        let mut profile = "dist".to_string();
        let mut it = args.iter();
        while let Some(a) = it.next() {
            let mut value = |name: &str| -> Result<String> {
                it.next()
                    .cloned()
                    .with_context(|| format!("`{name}` needs a value"))
            };
            match a.as_str() {
                "--target" => target = value("--target")?,
                "--profile" => profile = value("--profile")?,
                other => bail!(
                    "cargo xtask dist: unknown argument `{other}` (usage: cargo xtask dist [--target {}] [--profile dist|dev])",
                    TARGETS.join("|")
                ),
            }
        }
        if !TARGETS.contains(&target.as_str()) {
            bail!(
                "cargo xtask dist: target `{target}` is not one of {}",
                TARGETS.join(", ")
            );
        }
        if profile == "dev" && target != host_triple() {
            bail!(
                "cargo xtask dist --profile dev packages this machine's test build ({}); use --profile dist for {target}",
                host_triple()
            );
        }
        Ok(Self { target, profile })
    }

    /// True for a zigbuild with the glibc floor enforced.
    pub fn zig(&self) -> bool {
        self.profile != "dev"
    }
}

/// `x86_64-unknown-linux-gnu` on this project's machines (the only host it builds on).
pub fn host_triple() -> String {
    format!("{}-unknown-linux-gnu", std::env::consts::ARCH)
}
