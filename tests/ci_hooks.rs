//! The validator where CI lives: the pre-commit hook of `.pre-commit-hooks.yaml` run by the
//! real `pre-commit` package on a scratch git repository, and the composite GitHub Action of
//! `action.yml` checked for what can be checked without GitHub.

mod common;

use common::{python, repo_root, rgs};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn git(dir: &Path, args: &[&str], path_env: &str) -> Output {
    Command::new("git")
        .args([
            "-c",
            "user.name=RGS test",
            "-c",
            "user.email=rgs@example.invalid",
        ])
        .args([
            "-c",
            "commit.gpgsign=false",
            "-c",
            "init.defaultBranch=main",
        ])
        .args(args)
        .current_dir(dir)
        .env("PATH", path_env)
        .env(
            "PRE_COMMIT_HOME",
            dir.parent().unwrap().join("pre-commit-cache"),
        )
        .env_remove("GIT_DIR")
        .env_remove("GIT_WORK_TREE")
        .output()
        .expect("git runs")
}

fn ok(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what} failed: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// A profile of the project whose relative paths point into this checkout (absolute), so
/// that it is valid anywhere.
fn portable_profile() -> String {
    let root = repo_root();
    std::fs::read_to_string(root.join("profiles").join("patch-threshold.yaml"))
        .expect("profile")
        .replace("../", &format!("{}/", root.display()))
}

#[test]
fn the_pre_commit_hook_blocks_a_bad_profile_with_its_line_and_column() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let venv_bin = python().parent().expect("venv bin").to_path_buf();
    let pre_commit = venv_bin.join("pre-commit");
    assert!(
        pre_commit.exists(),
        "pre-commit is missing from the project venv ({}): run `cargo xtask setup`",
        pre_commit.display()
    );
    let rgs_dir = PathBuf::from(env!("CARGO_BIN_EXE_rgs"))
        .parent()
        .expect("bin dir")
        .to_path_buf();
    let path_env = format!(
        "{}:{}:{}",
        rgs_dir.display(),
        venv_bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    // The hook repository: this checkout's .pre-commit-hooks.yaml, committed.
    let hooks = tmp.path().join("hooks");
    std::fs::create_dir_all(&hooks).unwrap();
    std::fs::copy(
        repo_root().join(".pre-commit-hooks.yaml"),
        hooks.join(".pre-commit-hooks.yaml"),
    )
    .expect("the repository has .pre-commit-hooks.yaml");
    ok(&git(&hooks, &["init", "-q"], &path_env), "git init");
    ok(&git(&hooks, &["add", "."], &path_env), "git add");
    ok(
        &git(&hooks, &["commit", "-qm", "hooks"], &path_env),
        "git commit",
    );
    let rev = String::from_utf8(git(&hooks, &["rev-parse", "HEAD"], &path_env).stdout).unwrap();
    // A programme's repository of profiles using the hook.
    let work = tmp.path().join("work");
    std::fs::create_dir_all(work.join("profiles")).unwrap();
    std::fs::create_dir_all(work.join("ci")).unwrap();
    ok(&git(&work, &["init", "-q"], &path_env), "git init");
    std::fs::write(
        work.join(".pre-commit-config.yaml"),
        format!(
            "repos:\n  - repo: {}\n    rev: {}\n    hooks:\n      - id: rgs-validate\n",
            hooks.display(),
            rev.trim()
        ),
    )
    .unwrap();
    let install = Command::new(&pre_commit)
        .arg("install")
        .current_dir(&work)
        .env("PATH", &path_env)
        .env("PRE_COMMIT_HOME", tmp.path().join("pre-commit-cache"))
        .output()
        .expect("pre-commit runs");
    ok(&install, "pre-commit install");
    // A good profile, and a YAML file that is no profile (outside profiles/): committed.
    let good = portable_profile();
    std::fs::write(work.join("profiles").join("good.yaml"), &good).unwrap();
    std::fs::write(work.join("ci").join("pipeline.yml"), "stages: [build]\n").unwrap();
    ok(&git(&work, &["add", "."], &path_env), "git add");
    let c = git(&work, &["commit", "-qm", "good profile"], &path_env);
    ok(&c, "committing a valid profile");
    // A bad profile: the commit is refused, naming file:line:column.
    let bad_line = good.lines().count() + 1;
    std::fs::write(
        work.join("profiles").join("bad.yaml"),
        format!("{good}bogus_key: 1\n"),
    )
    .unwrap();
    ok(
        &git(&work, &["add", "profiles/bad.yaml"], &path_env),
        "git add",
    );
    let c = git(&work, &["commit", "-qm", "bad profile"], &path_env);
    let out = format!(
        "{}{}",
        String::from_utf8_lossy(&c.stdout),
        String::from_utf8_lossy(&c.stderr)
    );
    assert!(!c.status.success(), "a bad profile was committed: {out}");
    assert!(
        out.contains(&format!("profiles/bad.yaml:{bad_line}:1")),
        "the refusal names file:line:column: {out}"
    );
    assert!(out.contains("unknown-key"), "{out}");
    let log = git(&work, &["log", "--oneline"], &path_env);
    assert_eq!(String::from_utf8_lossy(&log.stdout).lines().count(), 1);
}

fn value(yaml: &str) -> serde_json::Value {
    serde_saphyr::from_str(yaml).expect("action.yml is YAML")
}

#[test]
fn the_github_action_installs_rgs_and_runs_validate_with_github_annotations() {
    let root = repo_root();
    let text = std::fs::read_to_string(root.join("action.yml")).expect("action.yml");
    let a = value(&text);
    assert!(a["name"].as_str().is_some_and(|s| !s.is_empty()));
    assert!(a["description"].as_str().is_some_and(|s| !s.is_empty()));
    assert_eq!(a["runs"]["using"], "composite");
    let steps = a["runs"]["steps"].as_array().expect("steps");
    let inputs = a["inputs"].as_object().expect("inputs");
    let mut runs = String::new();
    for s in steps {
        assert!(
            s["shell"].is_string(),
            "a composite step needs `shell`: {s}"
        );
        let run = s["run"].as_str().expect("run");
        runs.push_str(run);
        // Every input a step uses is declared.
        for (i, _) in run.match_indices("${{ inputs.") {
            let name: String = run[i + 11..]
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '-' || *c == '_')
                .collect();
            assert!(inputs.contains_key(&name), "undeclared input `{name}`");
        }
    }
    // It installs this repository's `rgs` binary...
    assert!(runs.contains("cargo install --locked --path \"${{ github.action_path }}/runtime\""));
    let manifest = std::fs::read_to_string(root.join("runtime").join("Cargo.toml")).unwrap();
    assert!(manifest.contains("name = \"rgs\"") && manifest.contains("[[bin]]"));
    // ... and the ONNX Runtime version the project pins.
    let pinned = std::fs::read_to_string(root.join("xtask").join("requirements.txt")).unwrap();
    let default = inputs["onnxruntime-version"]["default"].as_str().unwrap();
    assert!(pinned.contains(&format!("onnxruntime=={default}")));
    // The validate step's command line is one rgs accepts, with GitHub annotations out.
    let last = steps.last().unwrap()["run"].as_str().unwrap();
    assert!(last.starts_with("rgs validate --format github"), "{last}");
    let bad = root.join("tests/golden/invalid/alpha-above-one.yaml");
    let o = rgs()
        .args(["validate", "--format", "github"])
        .arg(&bad)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("::error file="), "{s}");
    assert!(s.contains(",line="), "{s}");
}
