//! The crates along the data: the live console and the Python package link neither the bag
//! reader (mcap), the folder watcher (notify), the report's plots (plotters) nor its
//! template engine (maud); the `rgs` binary links all four (so the check can fail).

use crate::common::repo_root;
use std::collections::BTreeSet;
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
