//! `cargo xtask <command>`: the project's plain entry points.
//!
//! - `setup`: installs everything a fresh machine lacks, idempotently.
//! - `test`: setup, then formatting, lints and the whole test suite.
//! - `demo`: setup, then the main job on the bundled default.

mod python;
mod util;

use anyhow::{Result, bail};
use std::path::PathBuf;

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let cmd = args.next().unwrap_or_else(|| "help".to_string());
    let rest: Vec<String> = args.collect();
    let root = workspace_root();
    match cmd.as_str() {
        "setup" => setup(&root),
        "test" => {
            setup(&root)?;
            test(&root, &rest)
        }
        "demo" => {
            setup(&root)?;
            demo(&root, &rest)
        }
        "help" | "--help" | "-h" => {
            print_help();
            Ok(())
        }
        other => {
            print_help();
            bail!("unknown xtask command `{other}`")
        }
    }
}

fn print_help() {
    eprintln!(
        "usage: cargo xtask <command>\n\n\
         commands:\n  \
         setup   install what a fresh machine lacks (idempotent)\n  \
         test    setup, then cargo fmt --check, clippy -D warnings and every test\n  \
         demo    setup, then run the main job on the bundled default"
    );
}

/// The workspace root: the parent of this crate's manifest directory.
fn workspace_root() -> PathBuf {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    manifest
        .parent()
        .map(PathBuf::from)
        .unwrap_or(manifest)
}

fn setup(root: &std::path::Path) -> Result<()> {
    python::ensure_venv(root)?;
    Ok(())
}

fn test(root: &std::path::Path, extra: &[String]) -> Result<()> {
    let cargo = util::cargo();
    util::run(root, &cargo, &["fmt", "--all", "--", "--check"])?;
    util::run(
        root,
        &cargo,
        &["clippy", "--workspace", "--all-targets", "--", "-D", "warnings"],
    )?;
    let mut args = vec!["test", "--workspace"];
    args.extend(extra.iter().map(String::as_str));
    util::run_with_env(root, &cargo, &args, &python::test_env(root))?;
    Ok(())
}

fn demo(root: &std::path::Path, extra: &[String]) -> Result<()> {
    let cargo = util::cargo();
    let mut args = vec!["run", "--quiet", "--package", "rgs", "--", "validate", "profiles"];
    args.extend(extra.iter().map(String::as_str));
    util::run(root, &cargo, &args)
}
