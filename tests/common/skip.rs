//! The one skip rule of the Rust tests, shared by the workspace's integration tests and the
//! crates' own (they include this file with `#[path]`).
//!
//! A test that needs something outside the repository (the real data of `../shared/data`,
//! Chromium, a Python plugin that `cargo xtask setup` builds) calls [`skip`] when it is
//! absent and returns. [`skip`] writes one `SKIPPED` line straight to the process's standard
//! error, which libtest does not capture (it captures only the `print!` / `eprint!` macros),
//! so the line shows in `cargo test` output although the test passes. With
//! `RGS_REQUIRE_DATA=1` (`.ci/run` sets it: CI has `../shared`) [`skip`] panics instead, so
//! a skip there is a failure.
#![allow(dead_code)]

use std::fmt::Display;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The variable that turns every skip into a failure.
pub const REQUIRE_VAR: &str = "RGS_REQUIRE_DATA";

/// The variable that overrides the data root (as `rgs_train.dataset.data_root_default`).
pub const DATA_VAR: &str = "RGS_DATA";

/// True when `RGS_REQUIRE_DATA=1`: whatever a test needs must be there.
pub fn required() -> bool {
    std::env::var_os(REQUIRE_VAR).is_some_and(|v| v == "1")
}

/// The workspace root (the folder holding `Cargo.lock`), found from the including crate.
pub fn workspace_root() -> PathBuf {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest
        .ancestors()
        .find(|d| d.join("Cargo.lock").is_file())
        .unwrap_or(manifest)
        .to_path_buf()
}

/// The real data: `$RGS_DATA` when set, else `<workspace>/../shared/data`.
pub fn data_root() -> PathBuf {
    match std::env::var_os(DATA_VAR).filter(|v| !v.is_empty()) {
        Some(d) => PathBuf::from(d),
        None => workspace_root().join("..").join("shared").join("data"),
    }
}

/// Says why the calling test does not run: a visible `SKIPPED` line on standard error, or,
/// under `RGS_REQUIRE_DATA=1`, a panic with the same words. The caller returns after it.
#[track_caller]
pub fn skip(why: impl Display) {
    let thread = std::thread::current();
    let test = thread.name().filter(|n| *n != "main").unwrap_or("a test");
    if required() {
        panic!("{REQUIRE_VAR}=1 but {test} lacks what it needs: {why}");
    }
    // Not `eprintln!`: libtest would capture it and show it only for a failing test.
    let _ = writeln!(
        std::io::stderr(),
        "SKIPPED {test}: {why} ({REQUIRE_VAR}=1 makes this a failure)"
    );
}

/// The folder `rel` under the data root, or `None` after [`skip`] when it is not a folder.
#[track_caller]
pub fn data_dir(rel: &str, what: &str) -> Option<PathBuf> {
    let dir = data_root().join(rel);
    if dir.is_dir() {
        Some(dir)
    } else {
        skip(format!(
            "{what} not found at {} (set {DATA_VAR} or place shared/data beside the checkout)",
            dir.display()
        ));
        None
    }
}
