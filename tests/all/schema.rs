//! The profile's JSON Schema: the committed copy does not drift from the code, an
//! independent validator (`check-jsonschema`, PyPI) agrees with `rgs validate` on schema
//! grounds, and the shipped profiles parse, round-trip and carry the schema line.

use crate::common;

use common::{python, repo_root, run_in};
use std::path::{Path, PathBuf};
use std::process::Command;

const SCHEMA_LINE: &str = "# yaml-language-server: $schema=../schemas/profile.schema.json";

fn yaml_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .collect();
    v.sort();
    v
}

/// The case kind from the corpus file's first line: `# case: KIND: what it breaks`.
fn case_kind(path: &Path) -> String {
    let text = std::fs::read(path).expect("read");
    let first = String::from_utf8_lossy(&text)
        .lines()
        .next()
        .unwrap_or("")
        .to_string();
    first
        .strip_prefix("# case: ")
        .and_then(|r| r.split(':').next())
        .unwrap_or("read")
        .to_string()
}

#[test]
fn committed_schema_matches_the_code() {
    let committed = repo_root().join("schemas").join("profile.schema.json");
    let generated = rgs_profile::schema::profile_schema_text();
    if common::blessing() {
        std::fs::write(&committed, &generated).expect("write schema");
    }
    let on_disk = std::fs::read_to_string(&committed).expect("schemas/profile.schema.json exists");
    assert!(
        on_disk == generated,
        "schemas/profile.schema.json is stale: run `cargo run -p rgs -- schema -o schemas/profile.schema.json`"
    );
    // And `rgs schema` prints the same thing.
    let out = run_in(&repo_root(), &["schema"]);
    assert_eq!(String::from_utf8_lossy(&out.stdout), generated);
}

#[test]
fn operators_guide_reference_matches_the_schema() {
    // docs/operators.md carries the key-by-key reference generated from the schema, between
    // two marks; it fails here when a key is added, renamed or re-described without it.
    let doc_path = repo_root().join("docs").join("operators.md");
    let reference = rgs_profile::reference::profile_reference();
    let doc = std::fs::read_to_string(&doc_path).expect("docs/operators.md exists");
    let spliced = rgs_profile::reference::splice(&doc, &reference)
        .expect("docs/operators.md holds the reference's marks");
    if common::blessing() && spliced != doc {
        std::fs::write(&doc_path, &spliced).expect("write docs/operators.md");
        return;
    }
    assert!(
        spliced == doc,
        "the profile reference in docs/operators.md is stale: run `cargo run -p rgs -- schema --reference -o docs/operators.md`"
    );
    // And `rgs schema --reference` prints the same reference.
    let out = run_in(&repo_root(), &["schema", "--reference"]);
    assert_eq!(String::from_utf8_lossy(&out.stdout), reference);
}

fn check_jsonschema(files: &[PathBuf]) -> Vec<(PathBuf, bool, String)> {
    let schema = repo_root().join("schemas").join("profile.schema.json");
    let exe = python()
        .parent()
        .map(|d| d.join("check-jsonschema"))
        .expect("venv bin dir");
    assert!(
        exe.exists(),
        "check-jsonschema is not installed in the project venv ({}): run `cargo xtask setup`",
        exe.display()
    );
    // One process for every file (a Python start per file cost a minute of CI): its JSON
    // report names the file of each error.
    let out = Command::new(&exe)
        .arg("--schemafile")
        .arg(&schema)
        .args(["-o", "JSON"])
        .args(files)
        .output()
        .expect("check-jsonschema runs");
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "check-jsonschema's JSON report: {e}\n{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    });
    let of = |key: &str, f: &Path| -> Vec<String> {
        report[key]
            .as_array()
            .map(|v| {
                v.iter()
                    .filter(|e| e["filename"].as_str().is_some_and(|n| Path::new(n) == f))
                    .map(|e| e.to_string())
                    .collect()
            })
            .unwrap_or_default()
    };
    files
        .iter()
        .map(|f| {
            let mut found = of("errors", f);
            found.extend(of("parse_errors", f));
            (f.clone(), found.is_empty(), found.join("\n"))
        })
        .collect()
}

#[test]
fn check_jsonschema_agrees_with_rgs_on_schema_grounds() {
    let root = repo_root();
    let golden = root.join("tests").join("golden");
    let mut good: Vec<PathBuf> = yaml_files(&golden.join("valid"));
    good.extend(yaml_files(&root.join("profiles")));
    let invalid = yaml_files(&golden.join("invalid"));
    let schema_bad: Vec<PathBuf> = invalid
        .iter()
        .filter(|p| case_kind(p) == "schema")
        .cloned()
        .collect();
    let semantic_bad: Vec<PathBuf> = invalid
        .iter()
        .filter(|p| case_kind(p) == "semantic")
        .cloned()
        .collect();
    assert!(
        schema_bad.len() >= 30,
        "schema corpus: {}",
        schema_bad.len()
    );
    assert!(
        semantic_bad.len() >= 10,
        "semantic corpus: {}",
        semantic_bad.len()
    );

    let rgs_accepts = |p: &Path| {
        run_in(
            &root,
            &["validate", "--schema-only", p.to_str().expect("utf-8 path")],
        )
        .status
        .code()
            == Some(0)
    };
    let mut disagreements = Vec::new();
    let mut rows = Vec::new();
    for (set, expect_ok) in [(&good, true), (&semantic_bad, true), (&schema_bad, false)] {
        for (file, schema_ok, text) in check_jsonschema(set) {
            let rgs_ok = rgs_accepts(&file);
            let name = file
                .strip_prefix(&root)
                .unwrap_or(&file)
                .display()
                .to_string();
            rows.push(format!(
                "{name:60} check-jsonschema={schema_ok:<5} rgs={rgs_ok}"
            ));
            if schema_ok != expect_ok || rgs_ok != expect_ok {
                disagreements.push(format!(
                    "{name}: expected both to {}, check-jsonschema={schema_ok} rgs={rgs_ok}\n{text}",
                    if expect_ok { "accept" } else { "reject" }
                ));
            }
        }
    }
    println!("{}", rows.join("\n"));
    assert!(disagreements.is_empty(), "{}", disagreements.join("\n"));
}

#[test]
fn shipped_profiles_parse_round_trip_and_carry_the_schema_line() {
    let files = yaml_files(&repo_root().join("profiles"));
    assert!(
        files.len() >= 6,
        "one profile per paper variant: {}",
        files.len()
    );
    for f in files {
        let text = std::fs::read_to_string(&f).expect("read");
        assert!(
            text.lines().next() == Some(SCHEMA_LINE),
            "{} must start with `{SCHEMA_LINE}`",
            f.display()
        );
        let parsed = rgs_profile::parse(&text).unwrap_or_else(|d| panic!("{}: {d:?}", f.display()));
        let yaml = rgs_profile::yaml::to_yaml(&parsed.profile).expect("serialize");
        let again = rgs_profile::parse(&yaml)
            .unwrap_or_else(|d| panic!("{} re-parse: {d:?}\n{yaml}", f.display()));
        assert_eq!(parsed.profile, again.profile, "{} round-trips", f.display());
    }
}

#[test]
fn shipped_profiles_have_no_error_but_the_artifacts_later_issues_add() {
    // The CLIP pseudo-label and VLM-label models need weights no reachable registry has
    // (issue 6, blocked): for those two profiles a missing model is the only error allowed.
    // Every other profile must be clean.
    let root = repo_root();
    // Their cameras read demo/frames/, which `cargo xtask demo` makes; each profile runs on
    // those frames in tests/all/shipped_profiles.rs.
    let out = run_in(
        &root,
        &["validate", "--no-sources", "--format", "json", "profiles"],
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let mut unexpected = Vec::new();
    for f in v["files"].as_array().expect("files") {
        for d in f["diagnostics"].as_array().expect("diagnostics") {
            let file = f["file"].as_str().unwrap_or_default();
            let blocked =
                file.ends_with("clip-pseudo.yaml") || file.ends_with("vlm-unsupervised.yaml");
            let pending = blocked
                && d["code"] == "missing-file"
                && d["path"]
                    .as_str()
                    .is_some_and(|p| p.starts_with("classifier.model") || p.contains("assets."));
            if !pending {
                unexpected.push(format!("{}: {d}", f["file"]));
            }
        }
    }
    assert!(unexpected.is_empty(), "{}", unexpected.join("\n"));
}
