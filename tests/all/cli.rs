//! `rgs validate` as a CI pipeline uses it: every output format, every exit code,
//! directories and standard input.

use crate::common;

use common::skip::skip;
use common::{repo_root, rgs, run_in};
use std::io::Write;
use std::process::Stdio;

fn golden() -> std::path::PathBuf {
    repo_root().join("tests").join("golden")
}

#[test]
fn exit_codes_valid_invalid_and_could_not_run() {
    let dir = golden();
    assert_eq!(
        run_in(&dir, &["validate", "valid/base.yaml"]).status.code(),
        Some(0)
    );
    assert_eq!(
        run_in(&dir, &["validate", "invalid/alpha-above-one.yaml"])
            .status
            .code(),
        Some(1)
    );
    // One invalid file among valid ones still fails the run.
    assert_eq!(
        run_in(
            &dir,
            &["validate", "valid/base.yaml", "invalid/zero-speed.yaml"]
        )
        .status
        .code(),
        Some(1)
    );
    let missing = run_in(&dir, &["validate", "no/such/profile.yaml"]);
    assert_eq!(missing.status.code(), Some(2));
    let err = String::from_utf8_lossy(&missing.stderr);
    assert!(
        err.contains("no/such/profile.yaml"),
        "names the path: {err}"
    );
    // Bad arguments.
    assert_eq!(run_in(&dir, &["validate"]).status.code(), Some(2));
    assert_eq!(
        run_in(&dir, &["validate", "--format", "xml", "valid/base.yaml"])
            .status
            .code(),
        Some(2)
    );
}

#[test]
fn json_format_has_the_documented_shape() {
    let out = run_in(
        &golden(),
        &[
            "validate",
            "--format",
            "json",
            "valid/base.yaml",
            "invalid/several-semantic-errors.yaml",
        ],
    );
    assert_eq!(out.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is JSON");
    assert_eq!(v["format_version"], 1);
    assert_eq!(v["valid"], false);
    assert_eq!(v["summary"]["files"], 2);
    assert_eq!(v["summary"]["valid"], 1);
    assert_eq!(v["summary"]["invalid"], 1);
    let files = v["files"].as_array().expect("files");
    assert_eq!(files[0]["file"], "valid/base.yaml");
    assert_eq!(files[0]["valid"], true);
    assert_eq!(files[0]["profile_name"], "golden-base");
    let diags = files[1]["diagnostics"].as_array().expect("diagnostics");
    assert!(
        diags.len() >= 4,
        "several semantic errors reported together: {diags:?}"
    );
    for d in diags {
        for key in [
            "severity", "code", "pass", "path", "line", "column", "message",
        ] {
            assert!(d.get(key).is_some(), "diagnostic has `{key}`: {d}");
        }
        assert!(d["line"].as_u64().is_some_and(|l| l > 0), "has a line: {d}");
    }
    let codes: Vec<&str> = diags.iter().filter_map(|d| d["code"].as_str()).collect();
    for c in [
        "duplicate-camera-id",
        "missing-file",
        "output-collision",
        "no-latency-budget",
    ] {
        assert!(codes.contains(&c), "{c} in {codes:?}");
    }
}

#[test]
fn github_format_emits_workflow_annotations() {
    let out = run_in(
        &golden(),
        &[
            "validate",
            "--format",
            "github",
            "invalid/unknown-nested-key.yaml",
        ],
    );
    assert_eq!(out.status.code(), Some(1));
    let text = String::from_utf8(out.stdout).expect("utf-8");
    let first = text.lines().next().expect("a line");
    assert_eq!(
        first,
        "::error file=invalid/unknown-nested-key.yaml,line=7,col=3,title=rgs validate%3A unknown-key::vessel.sped_mps: unknown key `sped_mps`: did you mean `speed_mps`? (expected one of `name`, `speed_mps`, `footprint_along_track_m`, `latency_budget_ms`, `on_late`, `depth_m`)"
    );
}

#[test]
fn sarif_format_is_sarif_2_1_0() {
    let out = run_in(
        &golden(),
        &[
            "validate",
            "--format",
            "sarif",
            "invalid/sha256-mismatch.yaml",
        ],
    );
    assert_eq!(out.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["version"], "2.1.0");
    let run = &v["runs"][0];
    assert_eq!(run["tool"]["driver"]["name"], "rgs");
    let res = &run["results"][0];
    assert_eq!(res["ruleId"], "sha256-mismatch");
    assert_eq!(res["level"], "error");
    let loc = &res["locations"][0]["physicalLocation"];
    assert_eq!(
        loc["artifactLocation"]["uri"],
        "invalid/sha256-mismatch.yaml"
    );
    assert!(loc["region"]["startLine"].as_u64().is_some_and(|l| l > 1));
    let rules: Vec<&str> = run["tool"]["driver"]["rules"]
        .as_array()
        .expect("rules")
        .iter()
        .filter_map(|r| r["id"].as_str())
        .collect();
    assert!(rules.contains(&"sha256-mismatch"));
}

/// Every SARIF log `rgs validate` writes (valid, invalid, warnings, several files) is valid
/// against the SARIF 2.1.0 schema.
#[test]
fn sarif_output_validates_against_the_sarif_2_1_0_schema() {
    let text = std::fs::read_to_string(repo_root().join("tests/fixtures/sarif-schema-2.1.0.json"))
        .expect("schema");
    // The published schema's `language` pattern ends in `]?$`, a literal `]` to ECMA regex
    // but an error to Rust's regex engines: escaped here, the same pattern.
    let text = text.replace(r#"{2}]?$"#, r#"{2}\\]?$"#);
    let schema: serde_json::Value = serde_json::from_str(&text).expect("schema JSON");
    let validator = jsonschema::draft7::new(&schema).expect("the SARIF schema compiles");
    let cases: &[&[&str]] = &[
        &["valid/base.yaml"],
        &["invalid/sha256-mismatch.yaml"],
        &["invalid/alpha-above-one.yaml", "invalid/zero-speed.yaml"],
        &["invalid/unknown-nested-key.yaml", "valid/base.yaml"],
        &["invalid"],
    ];
    for files in cases {
        let mut args = vec!["validate", "--format", "sarif"];
        args.extend_from_slice(files);
        let out = run_in(&golden(), &args);
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
        let errors: Vec<String> = validator.iter_errors(&v).map(|e| e.to_string()).collect();
        assert!(errors.is_empty(), "{files:?}: {errors:#?}");
        // The check is not vacuous: the same log with a wrong version or a bad level fails.
        let mut broken = v.clone();
        broken["version"] = serde_json::json!("9.9");
        assert!(!validator.is_valid(&broken));
        broken["version"] = serde_json::json!("2.1.0");
        if let Some(r) = broken["runs"][0]["results"].get_mut(0) {
            r["level"] = serde_json::json!("fatal");
            assert!(!validator.is_valid(&broken));
        }
        if files != &["valid/base.yaml"] {
            assert!(
                !v["runs"][0]["results"].as_array().unwrap().is_empty(),
                "{files:?}"
            );
        }
    }
}

#[test]
fn human_format_is_coloured_only_when_asked() {
    let plain = run_in(&golden(), &["validate", "invalid/zero-speed.yaml"]);
    assert!(
        !String::from_utf8_lossy(&plain.stdout).contains('\x1b'),
        "no colour when not a TTY"
    );
    let coloured = run_in(
        &golden(),
        &["validate", "--color", "always", "invalid/zero-speed.yaml"],
    );
    assert!(String::from_utf8_lossy(&coloured.stdout).contains("\x1b[1;31merror"));
}

#[test]
fn a_directory_validates_every_yaml_under_it() {
    let out = run_in(&golden(), &["validate", "--format", "json", "invalid"]);
    assert_eq!(out.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let n = std::fs::read_dir(golden().join("invalid"))
        .expect("dir")
        .filter(|e| {
            e.as_ref()
                .map(|e| e.path().extension().is_some_and(|x| x == "yaml"))
                .unwrap_or(false)
        })
        .count();
    assert_eq!(v["summary"]["files"], n);
    assert_eq!(v["summary"]["invalid"], n);
    let empty = tempfile::tempdir().expect("tempdir");
    let out = run_in(empty.path(), &["validate", "."]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "a directory without profiles cannot be checked"
    );
}

#[test]
fn stdin_is_read_with_paths_relative_to_the_working_directory() {
    let text = std::fs::read_to_string(golden().join("valid/base.yaml")).expect("read");
    // base.yaml refers to ../fixtures; from tests/golden/valid that is tests/golden/fixtures.
    let mut child = rgs()
        .args(["validate", "--format", "json", "-"])
        .current_dir(golden().join("valid"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(text.as_bytes())
        .expect("write");
    let out = child.wait_with_output().expect("wait");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["files"][0]["file"], "<stdin>");
    assert_eq!(out.status.code(), Some(0), "{v}");
}

#[test]
fn schema_only_skips_file_checks() {
    let dir = golden();
    assert_eq!(
        run_in(&dir, &["validate", "invalid/missing-model-file.yaml"])
            .status
            .code(),
        Some(1)
    );
    assert_eq!(
        run_in(
            &dir,
            &[
                "validate",
                "--schema-only",
                "invalid/missing-model-file.yaml"
            ]
        )
        .status
        .code(),
        Some(0)
    );
    assert_eq!(
        run_in(
            &dir,
            &["validate", "--schema-only", "invalid/alpha-above-one.yaml"]
        )
        .status
        .code(),
        Some(1)
    );
}

fn stdout_of(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// `rgs plugin test WASM --cases CASES` from the repository root; prints its table.
fn plugin_test(wasm: &str, cases: &str) -> std::process::Output {
    let out = run_in(&repo_root(), &["plugin", "test", wasm, "--cases", cases]);
    println!("{}", stdout_of(&out));
    out
}

#[test]
fn plugin_inspect_names_the_sandbox_and_the_pin() {
    let root = repo_root();
    let wasm = root.join("plugins/dist/patch-threshold.wasm");
    let sha = rgs_policy_host::sha256_hex(&std::fs::read(&wasm).expect("dist plugin"));
    let out = run_in(
        &root,
        &["plugin", "inspect", "plugins/dist/patch-threshold.wasm"],
    );
    let text = stdout_of(&out);
    println!("{text}");
    assert!(out.status.success(), "{text}");
    assert!(text.contains(&format!("sha256:   {sha}")), "{text}");
    assert!(text.contains("imports:  none"), "{text}");
    assert!(text.contains("sandbox:  pure (no WASI imports)"), "{text}");
    assert!(text.contains("patch-threshold"), "{text}");
}

#[test]
fn plugin_test_passes_the_shipped_cases_and_fails_a_wrong_expectation() {
    let root = repo_root();
    let wasm = "plugins/dist/patch-threshold.wasm";
    let out = plugin_test(wasm, "plugins/patch-threshold/cases.yaml");
    assert_eq!(out.status.code(), Some(0), "{}", stdout_of(&out));
    assert!(!stdout_of(&out).contains("FAIL"), "{}", stdout_of(&out));

    // The same file with one expectation flipped: the table shows it and the exit code is 1.
    let text = std::fs::read_to_string(root.join("plugins/patch-threshold/cases.yaml")).unwrap();
    let flipped = text.replacen("deploy: true", "deploy: false", 1);
    assert_ne!(flipped, text, "the cases file has a deploying case");
    let dir = tempfile::tempdir().unwrap();
    let cases = dir.path().join("cases.yaml");
    std::fs::write(&cases, flipped).unwrap();
    let out = plugin_test(wasm, cases.to_str().unwrap());
    assert_eq!(out.status.code(), Some(1), "{}", stdout_of(&out));
    assert_eq!(
        stdout_of(&out).matches("FAIL").count(),
        1,
        "{}",
        stdout_of(&out)
    );
}

#[test]
fn plugin_test_runs_the_python_example() {
    let root = repo_root();
    let wasm = root.join("target-plugins/examples/coral-guard-py.wasm");
    if !wasm.exists() {
        skip(format!(
            "{} not built (needs componentize-py: cargo xtask setup)",
            wasm.display()
        ));
        return;
    }
    let out = plugin_test(
        "target-plugins/examples/coral-guard-py.wasm",
        "plugins/examples/coral-guard-py/cases.yaml",
    );
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}{}",
        stdout_of(&out),
        String::from_utf8_lossy(&out.stderr)
    );
    let inspect = run_in(
        &root,
        &[
            "plugin",
            "inspect",
            "target-plugins/examples/coral-guard-py.wasm",
        ],
    );
    assert!(
        stdout_of(&inspect).contains("sandbox:  deny-all WASI 0.2"),
        "{}",
        stdout_of(&inspect)
    );
}

/// Waits for `child` to exit on its own (a child that is still running after a minute is
/// hung on its input: it is killed and the test fails).
fn exits_on_its_own(mut child: std::process::Child, what: &str) -> std::process::Output {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    loop {
        match child.try_wait().expect("try_wait") {
            Some(_) => return child.wait_with_output().expect("output"),
            None if std::time::Instant::now() > deadline => {
                let _ = child.kill();
                let _ = child.wait();
                panic!("{what} did not exit: it blocked on its input");
            }
            None => std::thread::sleep(std::time::Duration::from_millis(50)),
        }
    }
}

fn mkfifo(p: &std::path::Path) {
    let st = std::process::Command::new("mkfifo")
        .arg(p)
        .status()
        .expect("mkfifo runs");
    assert!(st.success(), "mkfifo {}", p.display());
}

/// `tests/golden/valid/base.yaml` with its file references made absolute (to be copied
/// anywhere).
fn base_profile() -> String {
    let fixtures = golden().join("fixtures");
    std::fs::read_to_string(golden().join("valid/base.yaml"))
        .expect("base.yaml")
        .replace("../fixtures/", &format!("{}/", fixtures.display()))
        // the camera folders too, so that a copy anywhere still finds them
        .replace(
            "folder: frames/",
            &format!("folder: {}/frames/", golden().display()),
        )
}

#[test]
fn a_profile_that_is_a_fifo_is_refused_at_once_with_its_path() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let fifo = tmp.path().join("x.yaml");
    mkfifo(&fifo);
    let spawn = |args: &[&str]| {
        rgs()
            .args(args)
            .current_dir(tmp.path())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("rgs runs")
    };
    // Named on the command line.
    let out = exits_on_its_own(
        spawn(&["validate", "--color", "never", "x.yaml"]),
        "rgs validate x.yaml",
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(
        text.contains("error[not-a-regular-file]: it is a FIFO") && text.contains("--> x.yaml"),
        "{text}"
    );
    // Found in a directory, next to a valid profile: reported, and the other one checked.
    std::fs::write(tmp.path().join("ok.yaml"), base_profile()).expect("write");
    let out = exits_on_its_own(
        spawn(&["validate", "--format", "json", "."]),
        "rgs validate DIR",
    );
    assert_eq!(out.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["summary"]["files"], 2, "{v}");
    assert_eq!(v["summary"]["invalid"], 1, "{v}");
    let files = v["files"].as_array().expect("files");
    let bad = files
        .iter()
        .find(|f| f["file"].as_str().is_some_and(|f| f.ends_with("x.yaml")))
        .expect("the FIFO is reported");
    assert_eq!(bad["diagnostics"][0]["code"], "not-a-regular-file", "{bad}");
    // `rgs run` refuses it before anything starts (exit 2), naming it.
    let out = exits_on_its_own(
        spawn(&["run", "--profile", "x.yaml", "--out", "out"]),
        "rgs run --profile x.yaml",
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("x.yaml") && err.contains("it is a FIFO, not a regular file"),
        "{err}"
    );
    assert!(!tmp.path().join("out").exists());
}

#[test]
fn many_profiles_check_each_distinct_model_and_plugin_once_and_each_profile_still() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let base = base_profile();
    for i in 0..200 {
        let text = match i {
            // A wrong model pin: refused by the semantic pass, whatever the cache holds.
            57 => base.replace(
                "057eb1b1d46f49fc381a0f4a2a6d1dc0f50b9521c3b15da078cc056abdd53e5b",
                &"0".repeat(64),
            ),
            // Settings the plugin refuses: another plugin check (another load).
            120 => base.replace("ratio: paper", "ratio: sideways"),
            // Another alpha: the same plugin load, this profile's alpha checked.
            150 => base.replace("alpha: 0.4", "alpha: 0.7"),
            _ => base.clone(),
        };
        std::fs::write(tmp.path().join(format!("p{i:03}.yaml")), text).expect("write");
    }
    let out = rgs()
        .args(["--log-level", "debug", "validate", "--format", "json", "."])
        .current_dir(tmp.path())
        .output()
        .expect("rgs validate");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["summary"]["files"], 200, "{v}");
    assert_eq!(v["summary"]["invalid"], 2, "{}", v["summary"]);
    let file = |n: &str| {
        v["files"]
            .as_array()
            .expect("files")
            .iter()
            .find(|f| f["file"].as_str().is_some_and(|f| f.ends_with(n)))
            .unwrap_or_else(|| panic!("{n} reported"))
            .clone()
    };
    let codes = |f: &serde_json::Value| -> Vec<String> {
        f["diagnostics"]
            .as_array()
            .expect("diagnostics")
            .iter()
            .map(|d| format!("{} {}", d["code"], d["path"]))
            .collect()
    };
    let pin = codes(&file("p057.yaml"));
    assert!(
        pin.iter().any(|c| c.contains("classifier.model")),
        "the wrong pin is reported: {pin:?}"
    );
    let settings = codes(&file("p120.yaml"));
    assert!(
        settings
            .iter()
            .any(|c| c.contains("plugin-settings") && c.contains("decision.settings.ratio")),
        "{settings:?}"
    );
    assert_eq!(file("p150.yaml")["errors"], 0);
    assert_eq!(file("p000.yaml")["notes"], file("p199.yaml")["notes"]);
    let count = |what: &str| stderr.lines().filter(|l| l.contains(what)).count();
    assert_eq!(count("validate: describing the model"), 1, "{stderr}");
    assert_eq!(count("validate: building an ONNX Runtime session"), 1);
    // The shipped settings, and the refused ones.
    assert_eq!(count("validate: loading the plugin"), 2);
    assert!(
        stderr.contains("profiles=200 models_described=1 sessions_built=1 plugins_loaded=2"),
        "{stderr}"
    );
}

// ==== `rgs doctor` and the execution-provider fallback (issue 20, section 3) ====
#[path = "cli/doctor.rs"]
mod doctor;
