//! The researcher's path in Python, through the binary: `rgs plugin new --lang python`
//! writes a policy with its WIT, cases and README, `rgs plugin build` runs componentize-py
//! (from `RGS_PYTHON`'s environment) and its cases pass; a mistake (decide returns a dict)
//! is said in Python's terms by `rgs plugin test`; without componentize-py the build names
//! what is missing; and `rgs validate` warns when a plugin's own cases need more memory
//! than the profile gives (the golden `tests/golden/warned/` has the message itself).
//!
//! Without the project's componentize-py or the built example these tests skip with a
//! visible message (`tests/common/skip.rs`); under `RGS_REQUIRE_DATA=1` that is a failure.

use crate::common;

use common::skip::skip;
use common::{python, repo_root, rgs};
use std::path::{Path, PathBuf};
use std::process::Output;

/// The Python environment holding componentize-py (the project's `.venv`), as
/// `RGS_PYTHON` names it; `None` after the skip line when it has none.
fn python_with_componentize_py() -> Option<PathBuf> {
    let py = python();
    if py
        .parent()
        .is_some_and(|b| b.join("componentize-py").is_file())
    {
        Some(py)
    } else {
        skip(format!(
            "no componentize-py beside {} (cargo xtask setup installs it into .venv)",
            py.display()
        ));
        None
    }
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn rgs_in(dir: &Path, py: &Path, args: &[&str]) -> Output {
    rgs()
        .current_dir(dir)
        .env("RGS_PYTHON", py)
        .args(args)
        .output()
        .expect("rgs runs")
}

#[test]
fn a_python_scaffold_builds_passes_its_cases_and_a_mistake_is_said_in_python() {
    let Some(py) = python_with_componentize_py() else {
        return;
    };
    let tmp = tempfile::tempdir().expect("tempdir");
    let made = rgs_in(
        tmp.path(),
        &py,
        &["plugin", "new", "my-guard", "--lang", "python"],
    );
    assert!(made.status.success(), "{}", text(&made));
    let dir = tmp.path().join("my-guard");
    // the WIT it builds against is beside it, as this rgs was built with it
    assert_eq!(
        std::fs::read_to_string(dir.join("wit/policy.wit")).expect("wit"),
        std::fs::read_to_string(repo_root().join("plugins/wit/v1.1.0/policy.wit")).expect("wit"),
    );
    let readme = std::fs::read_to_string(dir.join("README.md")).expect("README");
    assert!(
        readme.contains("componentize-py -d wit -w plugin componentize app -p . -o my-guard.wasm")
            && readme.contains("componentize-py==0.25.1"),
        "{readme}"
    );
    assert!(dir.join("cases.yaml").is_file() && dir.join("app.py").is_file());

    // built from the folder above, relative; the cases pass
    let built = rgs_in(tmp.path(), &py, &["plugin", "build", "my-guard"]);
    assert!(built.status.success(), "{}", text(&built));
    let wasm = dir.join("my-guard.wasm");
    assert!(wasm.is_file(), "{}", text(&built));
    assert!(text(&built).contains("sha256"), "{}", text(&built));
    let tested = rgs_in(
        &dir,
        &py,
        &["plugin", "test", "my-guard.wasm", "--cases", "cases.yaml"],
    );
    let out = text(&tested);
    assert!(tested.status.success(), "{out}");
    assert!(
        out.contains("plugin my-guard: 2 of 2 cases passed"),
        "{out}"
    );
    assert!(out.contains("peak memory "), "{out}");
    let inspected = rgs_in(&dir, &py, &["plugin", "inspect", "my-guard.wasm"]);
    let out = text(&inspected);
    assert!(
        out.contains("rgs:policy@1.1.0") && out.contains("deny-all WASI"),
        "{out}"
    );

    // a mistake: `decide` returns a dict
    let app = dir.join("app.py");
    let code = std::fs::read_to_string(&app).expect("app.py");
    let broken = code.replace(
        "return Decision(deploy=deploy, score=score, sides=[], coverage=None, reason=reason)",
        "return {\"deploy\": deploy, \"score\": score, \"reason\": reason}",
    );
    assert_ne!(
        broken, code,
        "the template returns its Decision where the test edits it"
    );
    std::fs::write(&app, broken).expect("write");
    let built = rgs_in(&dir, &py, &["plugin", "build", "."]);
    assert!(built.status.success(), "{}", text(&built));
    let tested = rgs_in(
        &dir,
        &py,
        &["plugin", "test", "my-guard.wasm", "--cases", "cases.yaml"],
    );
    let out = text(&tested);
    assert_eq!(tested.status.code(), Some(1), "{out}");
    assert!(
        out.contains(
            "fail-safe: `decide` returned dict, expected Decision (it has no attribute `reason`"
        ),
        "{out}"
    );
    assert!(!out.contains("runtime/src/lib.rs"), "{out}");

    // without componentize-py, the build says what is missing
    let missing = rgs()
        .current_dir(&dir)
        .env("RGS_PYTHON", tmp.path().join("nowhere/bin/python"))
        .env("PATH", "/usr/bin:/bin")
        .args(["plugin", "build", "."])
        .output()
        .expect("rgs runs");
    let out = text(&missing);
    assert_eq!(missing.status.code(), Some(2), "{out}");
    assert!(
        out.contains("componentize-py (which builds a Python plugin) is not installed: looked in ")
            && out.contains("nowhere/bin/componentize-py (beside RGS_PYTHON=")
            && out.contains("pip install componentize-py==0.25.1"),
        "{out}"
    );
}

#[test]
fn validate_warns_when_a_plugins_own_cases_need_more_memory_than_the_profile_gives() {
    use common::fixtures::*;
    let example = repo_root().join("target-plugins/examples/coral-guard-py.wasm");
    if !example.is_file() {
        skip(format!(
            "{} is not built (cargo xtask setup builds it)",
            example.display()
        ));
        return;
    }
    let tmp = tempfile::tempdir().expect("tempdir");
    // the example with its cases beside it, as a plugin folder has them
    let plugin_dir = tmp.path().join("coral-guard-py");
    std::fs::create_dir_all(&plugin_dir).expect("mkdir");
    let wasm = plugin_dir.join("coral-guard-py.wasm");
    std::fs::copy(&example, &wasm).expect("copy");
    std::fs::copy(
        repo_root().join("plugins/examples/coral-guard-py/cases.yaml"),
        plugin_dir.join("cases.yaml"),
    )
    .expect("copy");
    let model = make_model(tmp.path(), "tiny");
    let frames = tmp.path().join("frames");
    std::fs::create_dir_all(&frames).expect("mkdir");
    let validate = |memory_mib: u32| {
        let d = tmp.path().join(format!("at-{memory_mib}"));
        std::fs::create_dir_all(&d).expect("mkdir");
        let profile = write_profile(
            &d,
            &Setup {
                alpha: 0.4,
                extra_decision: format!(
                    "  settings: {{ max_coral: 0.25 }}\n  limits: {{ memory_mib: {memory_mib}, time_per_call_ms: 2000, fuel: 20000000000 }}"
                ),
                ..Setup::new(model.clone(), one_camera(&frames), d.join("out"))
            },
        );
        use_plugin(&profile, &wasm);
        let out = rgs()
            .args([
                "--log-level",
                "off",
                "validate",
                "--color",
                "never",
                "--no-sources",
            ])
            .arg(&profile)
            .output()
            .expect("rgs validate");
        (out.status.code(), text(&out))
    };
    // CPython (12.4 MiB of linear memory for this example) at 8 MiB: refused at load (an
    // error), and its cases say what it needs
    let (code, out) = validate(8);
    println!("{out}");
    assert_eq!(code, Some(1), "{out}");
    assert!(out.contains("error[plugin-unloadable]"), "{out}");
    let warning = out
        .lines()
        .find(|l| l.starts_with("warning[plugin-memory]"))
        .unwrap_or_else(|| panic!("no memory warning:\n{out}"));
    assert!(
        warning.contains("policy primary (coral-guard-py): its own cases (")
            && warning.contains("cases.yaml) need ")
            && warning.contains("more than `memory_mib: 8`: under this profile such a frame gets the fail-safe decision"),
        "{warning}"
    );
    let needs: f64 = warning
        .split(" need ")
        .nth(1)
        .and_then(|r| r.split(" MiB").next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{warning}"));
    assert!((8.0..=128.0).contains(&needs), "{warning}");
    // with the room it needs: valid, nothing to warn about
    let (code, out) = validate(16);
    assert_eq!(code, Some(0), "{out}");
    assert!(!out.contains("warning[plugin-"), "{out}");
}
