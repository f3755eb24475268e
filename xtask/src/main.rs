//! `cargo xtask <command>`: the project's plain entry points.
//!
//! - `setup`: installs everything a fresh machine lacks, idempotently.
//! - `test`: setup, then formatting, lints and the whole test suite.
//! - `demo`: what the demo needs (ONNX Runtime, plugins, frames), then the main job on the
//!   bundled default, and what it did (`xtask/src/demo.rs`).
//! - `dist`: the Debian package and tarball a programme installs (`xtask/src/dist.rs`).

mod browser;
mod cross;
mod demo;
mod dist;
mod dist_args;
mod examples;
mod glibc;
mod lint;
mod ort;
mod package;
mod plugins;
mod python;
mod registry;
mod rings;
mod rtsp_server;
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
        "plugins" => {
            plugins::command(&root, &rest)?;
            python::ensure_venv(&root)?;
            examples::ensure_python_examples(&root)
        }
        "test" => {
            // The aarch64 release build (its own target folders) runs beside the rest of the
            // setup and the test build: on 2 cores it fills what they leave idle (apt, pip,
            // the serial tail of the workspace's crates, linking).
            setup_toolchains(&root)?;
            let arm = {
                let root = root.clone();
                std::thread::spawn(move || {
                    util::timed(
                        "test: the aarch64 package (beside the setup and the test build)",
                        || dist::command(&root, &["--target".into(), cross::AARCH64.into()]),
                    )
                })
            };
            let built = setup_rest(&root).and_then(|()| build_tests(&root, &rest));
            let arm = arm
                .join()
                .map_err(|_| anyhow::anyhow!("the aarch64 package's thread panicked"))?;
            built?;
            arm?;
            test(&root, &rest)
        }
        "dist" => dist::command(&root, &rest),
        "rings" => rings::command(&root, &rest),
        "demo" => demo::command(&root, &rest),
        "bench-replay" => {
            setup(&root)?;
            bench_replay(&root)
        }
        "bench-batch" => {
            setup(&root)?;
            bench_batch(&root, &rest)
        }
        "bench-console" => {
            setup(&root)?;
            bench_console(&root, &rest)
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
         plugins build the policy plugins into components (--bless: copy to plugins/dist)\n          and the Python examples of plugins/examples/ (componentize-py)\n  \
         test    setup, then cargo fmt --check, the import-ring check, clippy -D warnings and every test\n  \
         rings   fail on a ring of module imports in a crate or Python package [DIR: another checkout]\n  \
         demo    install what the demo needs (ONNX Runtime, plugins, frames), run the main job\n          on the bundled default and say what it did\n  \
         dist    the Debian package and tarball of rgs [--target aarch64-unknown-linux-gnu|x86_64-unknown-linux-gnu]\n          [--profile dist|dev] (zigbuild, glibc floor 2.35), under dist/\n  \
         bench-replay  memory and time of rgs replay over 1,000 and 10,000 frame sets\n  \
         bench-batch   frames/s of rgs run and of rgs-batch (1 and 2 actors) on the same surveys\n  \
         bench-console the loop's median time per frame set with 0 and 5 live-console clients"
    );
}

/// The workspace root: the parent of this crate's manifest directory.
fn workspace_root() -> PathBuf {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    manifest.parent().map(PathBuf::from).unwrap_or(manifest)
}

fn setup(root: &std::path::Path) -> Result<()> {
    setup_toolchains(root)?;
    setup_rest(root)
}

/// What the builds need: the venv (zig, cargo-zigbuild, maturin), ONNX Runtime and the
/// aarch64 toolchain.
fn setup_toolchains(root: &std::path::Path) -> Result<()> {
    util::timed("setup: the project venv", || python::ensure_venv(root))?;
    util::timed("setup: ONNX Runtime", || ort::ensure_onnxruntime(root))?;
    util::timed("setup: the aarch64 toolchain", || cross::ensure_cross(root))
}

/// The rest of the setup: plugins, the Python examples, Chromium, the OCI registry, the
/// test RTSP server (GStreamer) and the `rgs` Python package.
fn setup_rest(root: &std::path::Path) -> Result<()> {
    util::timed("setup: the policy plugins", || {
        plugins::ensure_plugins(root)
    })?;
    util::timed("setup: the Python plugin examples", || {
        examples::ensure_python_examples(root)
    })?;
    util::timed("setup: Chromium", || browser::ensure_chromium(root))?;
    util::timed("setup: the OCI registry", || {
        registry::ensure_docker_registry(root)
    })?;
    util::timed("setup: the test RTSP server", || {
        rtsp_server::ensure_rtsp_server(root)
    })?;
    util::timed("setup: the rgs Python package", || {
        python::ensure_rgs_package(root)
    })?;
    Ok(())
}

/// `cargo test --workspace` and the extra arguments given to `cargo xtask test`.
fn test_args(extra: &[String]) -> Vec<&str> {
    let mut args = vec!["test", "--workspace"];
    args.extend(extra.iter().map(String::as_str));
    args
}

/// The environment of the test build and run. Clippy lints the workspace's crates as they
/// are built for the tests (clippy-driver as cargo's workspace wrapper, warnings denied: what
/// `cargo clippy --workspace --all-targets -- -D warnings` checks), so the dependencies are
/// compiled once, not once more in check mode; the test run keeps the same wrapper and
/// reuses the build.
fn test_env(root: &std::path::Path) -> Result<Vec<(String, String)>> {
    Ok([
        python::test_env(root),
        ort::test_env(root),
        lint::clippy_env()?,
    ]
    .concat())
}

/// cargo fmt --check, the import-ring check, and the tests built and linted.
fn build_tests(root: &std::path::Path, extra: &[String]) -> Result<()> {
    let cargo = util::cargo();
    util::timed("test: cargo fmt --check", || {
        util::run(root, &cargo, &["fmt", "--all", "--", "--check"])
    })?;
    util::timed("test: import rings", || rings::command(root, &[]))?;
    let mut no_run = test_args(extra);
    no_run.extend(["--all-targets", "--no-run"]);
    let env = test_env(root)?;
    util::timed("test: build and lint the tests", || {
        util::run_with_env(root, &cargo, &no_run, &env)
    })
}

/// Once the tests and the aarch64 package are built: the x86_64 package of the test build
/// itself (`--profile dev`: no second full x86_64 build; the packages are what
/// tests/aarch64.rs and tests/ci_hooks.rs install and compare), every Rust test, pytest.
fn test(root: &std::path::Path, extra: &[String]) -> Result<()> {
    let cargo = util::cargo();
    if std::env::var_os("RGS_REQUIRE_DATA").is_none_or(|v| v != "1") {
        eprintln!(
            "xtask: RGS_REQUIRE_DATA is not 1: a test whose data (../shared/data), Chromium or Python plugin is absent skips with a SKIPPED line (.ci/run makes that a failure)"
        );
    }
    let args = test_args(extra);
    let env = test_env(root)?;
    util::timed("test: the x86_64 package of the test build", || {
        let host = dist_args::host_triple();
        dist::command(
            root,
            &["--target".into(), host, "--profile".into(), "dev".into()],
        )
    })?;
    util::timed("test: cargo test --workspace", || {
        util::run_with_env(root, &cargo, &args, &env)
    })?;
    // The two pytest suites run side by side (neither shares files or ports with the
    // other): training/ (Python; torch-only tests skip with their reason printed, -rs),
    // whose output is kept in a file and printed when it ends, and crates/python (the `rgs`
    // package and rgs-batch on local Ray clusters), which waits on Ray and `rgs` processes
    // more than it computes. The package finds ONNX Runtime in the venv's `onnxruntime`
    // itself, so ORT_DYLIB_PATH is not set.
    let py = python::venv_python(root).to_string_lossy().to_string();
    let training = {
        let root = root.to_path_buf();
        let py = py.clone();
        std::thread::spawn(move || {
            util::timed("test: pytest training/tests", || {
                let pytest = ["-m", "pytest", "training/tests", "-q", "-rs"];
                let env = [(
                    "PYTHONPATH".to_string(),
                    root.join("training").display().to_string(),
                )];
                let log = root.join("target").join("pytest-training.log");
                let ran = util::run_logged(&root, &py, &pytest, &env, &log);
                if let Ok(text) = std::fs::read_to_string(&log) {
                    eprintln!(
                        "xtask: pytest training/tests said ({}):\n{text}",
                        log.display()
                    );
                }
                ran
            })
        })
    };
    let rgs_bin = root.join("target").join("debug").join("rgs");
    let pkg_env = [("RGS_BIN".to_string(), rgs_bin.display().to_string())];
    let pkg = ["-m", "pytest", "crates/python/tests", "-q", "-rs"];
    let package = util::timed("test: pytest crates/python/tests", || {
        util::run_with_env(root, &py, &pkg, &pkg_env)
    });
    let training = training
        .join()
        .map_err(|_| anyhow::anyhow!("the training pytest thread panicked"))?;
    package?;
    training?;
    Ok(())
}

/// Frames/s of `rgs run` and of `rgs-batch` on a local Ray cluster, on the same surveys.
fn bench_batch(root: &std::path::Path, extra: &[String]) -> Result<()> {
    let cargo = util::cargo();
    util::run(root, &cargo, &["build", "--quiet", "--package", "rgs"])?;
    let rgs = root.join("target").join("debug").join("rgs");
    let py = python::venv_python(root).to_string_lossy().to_string();
    let mut args = vec![
        "crates/python/bench/bench_batch.py".to_string(),
        rgs.display().to_string(),
    ];
    args.extend(extra.iter().cloned());
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    util::run_with_env(root, &py, &args, &[])
}

/// The survey loop's median time per frame set with no live-console client and with 5 (one
/// never reading), in one run of the benchmark.
fn bench_console(root: &std::path::Path, extra: &[String]) -> Result<()> {
    let cargo = util::cargo();
    util::run(root, &cargo, &["build", "--quiet", "--package", "rgs"])?;
    let rgs = root.join("target").join("debug").join("rgs");
    let py = python::venv_python(root).to_string_lossy().to_string();
    let mut args = vec![
        "demo/bench_console.py".to_string(),
        rgs.display().to_string(),
        "profiles/patch-threshold.yaml".to_string(),
    ];
    args.extend(extra.iter().cloned());
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    util::run_with_env(root, &py, &args, &ort::test_env(root))
}

/// Replays long synthetic surveys (built from the demo's log) and prints peak RSS per length.
fn bench_replay(root: &std::path::Path) -> Result<()> {
    let log = root.join("out").join("demo").join("decisions.jsonl");
    if !log.exists() {
        demo::command(root, &[])?;
    }
    let cargo = util::cargo();
    util::run(root, &cargo, &["build", "--quiet", "--package", "rgs"])?;
    let rgs = root.join("target").join("debug").join("rgs");
    let py = python::venv_python(root).to_string_lossy().to_string();
    util::run_with_env(
        root,
        &py,
        &[
            "demo/bench_replay.py",
            &rgs.to_string_lossy(),
            &log.to_string_lossy(),
            demo::PROFILE,
        ],
        &ort::test_env(root),
    )
}
