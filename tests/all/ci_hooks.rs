//! The validator where CI lives: the pre-commit hook of `.pre-commit-hooks.yaml` run by the
//! real `pre-commit` package on a scratch git repository, and the composite GitHub Action of
//! `action.yml`, its steps run as a runner runs them. Both install the released tarball that
//! `cargo xtask dist` makes (by version and sha256), here the one under `dist/`.

use crate::common;

use common::skip::skip;
use common::{python, repo_root, rgs};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const VERSION: &str = env!("CARGO_PKG_VERSION");

/// This machine's release tarball and its sha256 (from `dist/SHA256SUMS`, else the dev
/// package's `dist/dev/`), or `None` after the skip line.
fn tarball() -> Option<(PathBuf, String)> {
    let name = format!(
        "rgs-{VERSION}-{}-unknown-linux-gnu.tar.gz",
        std::env::consts::ARCH
    );
    for dir in [
        repo_root().join("dist"),
        repo_root().join("dist").join("dev"),
    ] {
        let t = dir.join(&name);
        let sums = std::fs::read_to_string(dir.join("SHA256SUMS")).unwrap_or_default();
        let sha = sums
            .lines()
            .find_map(|l| l.strip_suffix(&format!("  {name}")))
            .map(str::to_string);
        if let (true, Some(sha)) = (t.is_file(), sha) {
            return Some((t, sha));
        }
    }
    skip(format!(
        "no {name} with its SHA256SUMS under dist/: run `cargo xtask dist --profile dev` (cargo xtask test does)"
    ));
    None
}

/// `PATH` without any folder holding an `rgs` (so that only the installed one is found).
fn path_without_rgs() -> String {
    std::env::var("PATH")
        .unwrap_or_default()
        .split(':')
        .filter(|d| !Path::new(d).join("rgs").exists())
        .collect::<Vec<_>>()
        .join(":")
}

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
        // where the hook keeps the released rgs it fetched
        .env("RGS_CACHE_DIR", dir.parent().unwrap().join("rgs-cache"))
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
    let Some((tarball, sha)) = tarball() else {
        return;
    };
    let tmp = tempfile::tempdir().expect("tempdir");
    let venv_bin = python().parent().expect("venv bin").to_path_buf();
    let pre_commit = venv_bin.join("pre-commit");
    assert!(
        pre_commit.exists(),
        "pre-commit is missing from the project venv ({}): run `cargo xtask setup`",
        pre_commit.display()
    );
    // No `rgs` on PATH: the hook runs the released tarball's.
    let path_env = format!("{}:{}", venv_bin.display(), path_without_rgs());
    // The hook repository: this checkout's .pre-commit-hooks.yaml and its script, committed.
    let hooks = tmp.path().join("hooks");
    std::fs::create_dir_all(hooks.join("deploy/pre-commit")).unwrap();
    for f in [".pre-commit-hooks.yaml", "deploy/pre-commit/rgs-validate"] {
        std::fs::copy(repo_root().join(f), hooks.join(f)).expect("the repository has it");
    }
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
            "repos:\n  - repo: {}\n    rev: {}\n    hooks:\n      - id: rgs-validate\n        args: [--rgs-version, {VERSION}, --rgs-sha256, {sha}, --rgs-url, 'file://{}']\n",
            hooks.display(),
            rev.trim(),
            tarball.display()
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
    // The rgs that ran is the tarball's, fetched once into the hook's cache.
    let name = tarball
        .file_name()
        .unwrap()
        .to_string_lossy()
        .replace(".tar.gz", "");
    let fetched = tmp
        .path()
        .join("rgs-cache")
        .join(format!("{name}-{sha}"))
        .join(&name)
        .join("usr/bin/rgs");
    assert!(fetched.is_file(), "{} not fetched", fetched.display());
}

fn value(yaml: &str) -> serde_json::Value {
    serde_saphyr::from_str(yaml).expect("action.yml is YAML")
}

/// The runner's side of one composite step: `${{ inputs.* }}` and `${{ github.* }}`
/// substituted, run by `bash --noprofile --norc -eo pipefail` (GitHub's `shell: bash`), then
/// `$GITHUB_PATH` and `$GITHUB_ENV` applied for the next steps.
struct Runner {
    dir: PathBuf,
    temp: PathBuf,
    path: String,
    env: Vec<(String, String)>,
}

impl Runner {
    fn step(
        &mut self,
        script: &str,
        inputs: &serde_json::Map<String, serde_json::Value>,
        with: &[(&str, String)],
        cwd: &Path,
    ) -> Output {
        let mut script = script
            .replace(
                "${{ github.action_path }}",
                &repo_root().display().to_string(),
            )
            .replace("${{ github.action_repository }}", "rgs-project/rgs");
        for (name, decl) in inputs {
            let value = with
                .iter()
                .find(|(k, _)| k == name)
                .map(|(_, v)| v.clone())
                .unwrap_or_else(|| decl["default"].as_str().unwrap_or("").to_string());
            script = script.replace(&format!("${{{{ inputs.{name} }}}}"), &value);
        }
        assert!(
            !script.contains("${{"),
            "an expression the runner here does not know: {script}"
        );
        let github_path = self.dir.join("github_path");
        let github_env = self.dir.join("github_env");
        let o = Command::new("bash")
            .args(["--noprofile", "--norc", "-eo", "pipefail", "-c", &script])
            .current_dir(cwd)
            .env("PATH", &self.path)
            // only what the steps put in $GITHUB_ENV
            .env_remove("ORT_DYLIB_PATH")
            .envs(self.env.iter().map(|(k, v)| (k.as_str(), v.as_str())))
            .env("RUNNER_TEMP", &self.temp)
            .env("GITHUB_PATH", &github_path)
            .env("GITHUB_ENV", &github_env)
            .env("GITHUB_SERVER_URL", "https://github.invalid")
            .output()
            .expect("bash runs");
        for dir in std::fs::read_to_string(&github_path)
            .unwrap_or_default()
            .lines()
        {
            if !self.path.starts_with(&format!("{dir}:")) {
                self.path = format!("{dir}:{}", self.path);
            }
        }
        for line in std::fs::read_to_string(&github_env)
            .unwrap_or_default()
            .lines()
        {
            if let Some((k, v)) = line.split_once('=') {
                self.env.retain(|(x, _)| x != k);
                self.env.push((k.to_string(), v.to_string()));
            }
        }
        o
    }
}

#[test]
fn the_github_action_installs_the_released_rgs_and_annotates_a_bad_profile() {
    let root = repo_root();
    let text = std::fs::read_to_string(root.join("action.yml")).expect("action.yml");
    let a = value(&text);
    assert!(a["name"].as_str().is_some_and(|s| !s.is_empty()));
    assert!(a["description"].as_str().is_some_and(|s| !s.is_empty()));
    assert_eq!(a["runs"]["using"], "composite");
    let steps = a["runs"]["steps"].as_array().expect("steps").clone();
    let inputs = a["inputs"].as_object().expect("inputs").clone();
    let mut runs = String::new();
    for s in &steps {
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
    // A released binary, checked by its sha256, not a build from source.
    assert!(!runs.contains("cargo install"), "{runs}");
    assert!(runs.contains("sha256sum --check"), "{runs}");
    assert_eq!(inputs["sha256"]["required"], true);
    assert_eq!(inputs["version"]["default"].as_str(), Some(VERSION));
    // The ONNX Runtime version the project pins.
    let pinned = std::fs::read_to_string(root.join("xtask").join("requirements.txt")).unwrap();
    let default = inputs["onnxruntime-version"]["default"].as_str().unwrap();
    assert!(pinned.contains(&format!("onnxruntime=={default}")));
    let last = steps.last().unwrap()["run"].as_str().unwrap();
    // the cameras' folders are the boat's, not the runner's
    assert!(
        last.starts_with("rgs validate --no-sources --format github"),
        "{last}"
    );

    // The steps, run as a runner runs them, against the local tarball.
    let Some((tarball, sha)) = tarball() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    // A programme's repository: its profile, and the model and plugin it pins, in the repository.
    let work = tmp.path().join("work");
    for d in ["profiles", "models", "plugins"] {
        std::fs::create_dir_all(work.join(d)).unwrap();
    }
    std::fs::copy(
        root.join("models/mnv2-human-patch.onnx"),
        work.join("models/mnv2-human-patch.onnx"),
    )
    .unwrap();
    std::fs::copy(
        root.join("plugins/dist/patch-threshold.wasm"),
        work.join("plugins/patch-threshold.wasm"),
    )
    .unwrap();
    let good = std::fs::read_to_string(root.join("profiles/patch-threshold.yaml"))
        .unwrap()
        .replace("../plugins/dist/", "../plugins/");
    std::fs::write(work.join("profiles/patch-threshold.yaml"), &good).unwrap();
    let ort = root.join(".tools/onnxruntime/lib/libonnxruntime.so");
    let with = |sha: &str| {
        vec![
            ("version", VERSION.to_string()),
            ("sha256", sha.to_string()),
            ("url", format!("file://{}", tarball.display())),
            ("onnxruntime-library", ort.display().to_string()),
        ]
    };
    let new_runner = |name: &str| {
        let dir = tmp.path().join(name);
        std::fs::create_dir_all(dir.join("temp")).unwrap();
        Runner {
            temp: dir.join("temp"),
            dir,
            path: path_without_rgs(),
            env: Vec::new(),
        }
    };
    let out = |o: &Output| {
        format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        )
    };
    // Bytes that are not the release's are refused before anything runs.
    let mut r = new_runner("wrong-sha");
    let o = r.step(
        steps[0]["run"].as_str().unwrap(),
        &inputs,
        &with(&"0".repeat(64)),
        &work,
    );
    assert!(
        !o.status.success(),
        "a wrong sha256 was installed: {}",
        out(&o)
    );
    assert!(out(&o).contains("FAILED"), "{}", out(&o));
    assert!(r.path == path_without_rgs(), "nothing put on PATH");

    let mut r = new_runner("runner");
    for s in &steps {
        let o = r.step(s["run"].as_str().unwrap(), &inputs, &with(&sha), &work);
        assert!(
            o.status.success(),
            "step `{}` failed: {}",
            s["name"].as_str().unwrap_or("?"),
            out(&o)
        );
    }
    let which = r.step("command -v rgs", &inputs, &[], &work);
    let which = String::from_utf8_lossy(&which.stdout).trim().to_string();
    assert!(
        which.starts_with(&r.temp.display().to_string()),
        "the rgs that ran is the tarball's: {which}"
    );
    assert!(
        r.env
            .iter()
            .any(|(k, v)| k == "ORT_DYLIB_PATH" && Path::new(v).is_file())
    );

    // A bad profile in the repository: the validate step fails with an annotation on it.
    let bad_line = good.lines().count() + 1;
    std::fs::write(
        work.join("profiles/bad.yaml"),
        format!("{good}bogus_key: 1\n"),
    )
    .unwrap();
    let o = r.step(last, &inputs, &with(&sha), &work);
    assert_eq!(o.status.code(), Some(1), "{}", out(&o));
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("::error file=profiles/bad.yaml"), "{s}");
    assert!(s.contains(&format!(",line={bad_line}")), "{s}");
    assert!(!s.contains("file=profiles/patch-threshold.yaml"), "{s}");
    // The same check the repository's own build gives.
    let o = rgs()
        .args(["validate", "--format", "github"])
        .arg(work.join("profiles/bad.yaml"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
}
