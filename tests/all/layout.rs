//! The crates along the data: the live console and the Python package link neither the bag
//! reader (mcap), the folder watcher (notify), the report's plots (plotters) nor its
//! template engine (maud); the `rgs` binary links all four (so the check can fail). And a
//! single package's build reuses the workspace build's compiled dependencies.

use crate::common::repo_root;
use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// What only the survey loop and its products need.
const HEAVY: [&str; 5] = [
    "mcap",
    "notify",
    "notify-debouncer-full",
    "plotters",
    "maud",
];

/// The packages in `package`'s normal (non-dev) dependency tree, by name.
fn tree(package: &str) -> BTreeSet<String> {
    let out = Command::new(env!("CARGO"))
        .current_dir(repo_root())
        .args(["tree", "--offline", "--locked", "-p", package])
        .args(["-e", "normal,build", "--prefix", "none", "-f", "{p}"])
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree -p {package}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let names: BTreeSet<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_string)
        .collect();
    assert!(names.len() > 20, "cargo tree -p {package}: {names:?}");
    names
}

#[test]
fn the_console_and_the_python_package_link_none_of_the_survey_loops_heavy_crates() {
    let rgs = tree("rgs");
    for heavy in HEAVY {
        assert!(rgs.contains(heavy), "rgs should link {heavy}: {rgs:?}");
    }
    for package in ["rgs-console", "rgs-python", "rgs-engine", "rgs-log"] {
        let names = tree(package);
        let linked: Vec<&str> = HEAVY.into_iter().filter(|h| names.contains(*h)).collect();
        assert!(linked.is_empty(), "{package} links {linked:?}");
    }
    // the Python package runs the same engine and policies as the binary
    let python = tree("rgs-python");
    for shared in [
        "rgs-engine",
        "rgs-infer",
        "rgs-policy-host",
        "wasmtime",
        "ort",
    ] {
        assert!(python.contains(shared), "rgs-python should link {shared}");
    }
}

/// Each package of a `cargo tree` and the feature sets it is built with (one per unit).
fn feature_sets(args: &[&str]) -> BTreeMap<String, BTreeSet<String>> {
    let out = Command::new(env!("CARGO"))
        .current_dir(repo_root())
        .args([
            "tree",
            "--offline",
            "--locked",
            "--prefix",
            "none",
            "-f",
            "{p}|{f}",
        ])
        .args(args)
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut sets: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let (package, features) = line.split_once('|').unwrap_or((line, ""));
        // "name vX.Y.Z (path) (*)": the name and version name the unit's package
        let package: Vec<&str> = package.split_whitespace().take(2).collect();
        let features = features.trim_end_matches("(*)").trim();
        sets.entry(package.join(" "))
            .or_default()
            .insert(features.to_string());
    }
    assert!(sets.len() > 20, "cargo tree {args:?}: {sets:?}");
    sets
}

/// `cargo build -p rgs` and the Python extension's maturin build (`-p rgs-python`) resolve
/// every dependency with features the workspace's test build also compiles, so that they
/// reuse its compiled dependencies instead of building wasmtime and ort a second time. It fails when a new dependency or feature makes them
/// differ; crates/workspace-hack is where the missing features go.
#[test]
fn a_single_package_build_reuses_the_workspace_builds_dependencies() {
    let workspace = feature_sets(&["--workspace", "-e", "normal,build,dev"]);
    let mut differ = Vec::new();
    for package in ["rgs", "rgs-python"] {
        for (dependency, sets) in feature_sets(&["-p", package, "-e", "normal,build"]) {
            let built = workspace.get(&dependency).cloned().unwrap_or_default();
            for features in sets.difference(&built) {
                differ.push(format!(
                    "{package}: {dependency} with [{features}], the workspace build compiles {built:?}"
                ));
            }
        }
    }
    assert!(
        differ.is_empty(),
        "add the workspace's features to crates/workspace-hack/Cargo.toml:\n{}",
        differ.join("\n")
    );
}
