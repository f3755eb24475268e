//! `cargo xtask dist [--target TRIPLE] [--profile NAME]`: the build a programme installs.
//!
//! - `--profile dist` (the default; `[profile.dist]` of the workspace manifest): `rgs` built by
//!   `cargo zigbuild --target TRIPLE.2.35`, so that zig links it against glibc 2.35's symbols
//!   (JetPack 6 / Ubuntu 22.04); the glibc-floor check then fails the build above 2.35.
//! - `--profile dev` (the host's triple only): packages `target/debug/rgs` as the test build
//!   left it (built with `cargo build` when absent), stripped, under `dist/dev/`: what the
//!   test suite installs with `dpkg -i` without a second full build. Its glibc floor is the
//!   build machine's and is reported, not enforced.
//!
//! Then [`crate::package`] stages the tree and writes the Debian package, the tarball and
//! `SHA256SUMS`.

use crate::dist_args::DistArgs;
use crate::glibc::{self, GlibcVersion};
use crate::{cross, package, python, util};
use anyhow::{Result, bail};
use std::path::{Path, PathBuf};

/// The glibc release zig links against (the `.2.35` suffix of the zigbuild target).
pub const GLIBC_FLOOR: GlibcVersion = glibc::JETPACK6_FLOOR;

/// Where the built binary is.
pub fn binary_path(root: &Path, args: &DistArgs) -> PathBuf {
    let target = root.join("target");
    if args.zig() {
        target.join(&args.target).join(&args.profile).join("rgs")
    } else {
        target.join("debug").join("rgs")
    }
}

/// The output folder: `dist/` for the dist profile, `dist/<profile>/` for any other.
pub fn out_dir(root: &Path, args: &DistArgs) -> PathBuf {
    if args.profile == "dist" {
        root.join("dist")
    } else {
        root.join("dist").join(&args.profile)
    }
}

pub fn command(root: &Path, rest: &[String]) -> Result<()> {
    let args = DistArgs::parse(rest)?;
    python::ensure_venv(root)?;
    cross::ensure_cross(root)?;
    let started = std::time::Instant::now();
    build(root, &args)?;
    let built_s = started.elapsed().as_secs_f64();
    let bin = binary_path(root, &args);
    let report = glibc::check_floor(&bin, GLIBC_FLOOR)?;
    let line = report.describe(&bin, GLIBC_FLOOR);
    if args.zig() && !report.above.is_empty() {
        bail!("glibc floor check failed: {line}");
    }
    eprintln!(
        "xtask: glibc floor{}: {line}",
        if args.zig() {
            ""
        } else {
            " (dev build, linked on this machine: reported, not enforced)"
        }
    );
    let libc_floor = report
        .newest
        .as_ref()
        .map(|n| n.version)
        .unwrap_or(GLIBC_FLOOR);
    let made = package::make(root, &args, &bin, &out_dir(root, &args), libc_floor)?;
    eprintln!(
        "xtask: dist {} ({}): build {built_s:.0} s, total {:.0} s\n  {}\n  {}\n  {}",
        args.target,
        args.profile,
        started.elapsed().as_secs_f64(),
        made.deb.display(),
        made.tarball.display(),
        made.sums.display()
    );
    Ok(())
}

fn build(root: &Path, args: &DistArgs) -> Result<()> {
    let cargo = util::cargo();
    if !args.zig() {
        if binary_path(root, args).is_file() {
            return Ok(());
        }
        return util::run(root, &cargo, &["build", "--package", "rgs", "--bin", "rgs"]);
    }
    let zig_target = format!("{}.{GLIBC_FLOOR}", args.target);
    let venv_bin = root.join(".venv").join("bin");
    let path = match std::env::var_os("PATH") {
        Some(p) => format!("{}:{}", venv_bin.display(), p.to_string_lossy()),
        None => venv_bin.display().to_string(),
    };
    let env = [
        ("PATH".to_string(), path),
        // zig from the venv's `ziglang` package
        (
            "CARGO_ZIGBUILD_PYTHON_PATH".to_string(),
            python::venv_python(root).to_string_lossy().to_string(),
        ),
    ];
    let zigbuild = venv_bin.join("cargo-zigbuild");
    if !zigbuild.exists() {
        bail!(
            "{} is missing: is cargo-zigbuild in xtask/requirements.txt? (cargo xtask setup)",
            zigbuild.display()
        );
    }
    util::run_with_env(
        root,
        &cargo,
        &[
            "zigbuild",
            "--locked",
            "--profile",
            &args.profile,
            "--target",
            &zig_target,
            "--package",
            "rgs",
            "--bin",
            "rgs",
        ],
        &env,
    )
}
