//! Golden error tests, one test per case: every invalid profile under
//! `tests/golden/invalid/` is validated and its human output compared with the `.expected`
//! file beside it (`invalid::NAME`). Inputs too big or too odd to commit (a 50 MB file,
//! binary garbage, non-UTF-8) are generated here and compared with
//! `tests/golden/generated/NAME.expected` (`generated::NAME`). Valid profiles that draw a
//! warning from a plugin built here (a component from WAT, with its cases beside it) are
//! compared with `tests/golden/warned/NAME.expected` (`warned::NAME`).
//!
//! Golden text holds nothing that depends on the machine: the notes naming the execution
//! provider that runs the model and the ONNX Runtime build are masked ([`normalise`]) before
//! comparing and blessing, and `corpus::golden_files_are_normalised` fails when a golden file
//! holds them unmasked.
//!
//! Runs under `libtest-mimic` (`harness = false`): `cargo test -p rgs --test golden -- NAME`
//! filters as usual. Re-bless with `RGS_BLESS=1 cargo test -p rgs --test golden`.

mod common;
#[path = "../crates/policy-host/tests/common/wat_plugins.rs"]
mod wat_plugins;

use common::{check_golden, repo_root, run_in};
use libtest_mimic::{Arguments, Failed, Trial};
use std::path::{Path, PathBuf};

fn golden_dir() -> PathBuf {
    repo_root().join("tests").join("golden")
}

fn validate_text(dir: &Path, rel: &str) -> (i32, String) {
    let out = run_in(
        dir,
        &["--log-level", "off", "validate", "--color", "never", rel],
    );
    let code = out.status.code().unwrap_or(-1);
    let mut text = String::from_utf8(out.stdout).expect("utf-8 output");
    text.push_str(&String::from_utf8_lossy(&out.stderr));
    (code, text)
}

/// What replaces the execution provider and the ONNX Runtime version in a model note.
const MODEL_NOTE_MASK: &str = "runs on <execution provider> (<onnxruntime version>)";

/// Masks what depends on the machine in `rgs validate`'s human output: the notes saying
/// which execution providers were not used (and why) are dropped, and the note naming the
/// provider that runs the model and the ONNX Runtime build keeps only the model's path.
/// The rest (errors, positions, snippets, policy notes, verdicts) is compared exactly.
fn normalise(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for line in text.split_inclusive('\n') {
        let body = line.trim_end_matches('\n');
        if body.starts_with("  note: execution provider ") && body.contains(" not used") {
            continue;
        }
        if body.starts_with("  note: model ")
            && let Some(at) = body.find(" runs on ")
        {
            out.push_str(&body[..=at]);
            out.push_str(MODEL_NOTE_MASK);
            out.push_str(&line[body.len()..]);
            continue;
        }
        out.push_str(line);
    }
    out
}

/// Compares the normalised `text` with `golden` (or blesses it).
fn golden(golden: &Path, text: &str) -> Result<(), Failed> {
    match check_golden(golden, &normalise(text)) {
        None => Ok(()),
        Some(diff) => Err(diff.into()),
    }
}

/// The invalid profiles of the corpus, by name (without `.yaml`), sorted.
fn invalid_cases() -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(golden_dir().join("invalid"))
        .expect("tests/golden/invalid exists")
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .map(|p| {
            p.file_stem()
                .and_then(|n| n.to_str())
                .expect("a UTF-8 case name")
                .to_string()
        })
        .collect();
    names.sort();
    names
}

fn invalid_case(name: &str) -> Result<(), Failed> {
    let dir = golden_dir();
    let rel = format!("invalid/{name}.yaml");
    let (code, text) = validate_text(&dir, &rel);
    if code != 1 {
        return Err(format!("{rel}: exit code {code}, expected 1 (invalid)\n{text}").into());
    }
    if !text.contains("error[") {
        return Err(format!("{rel}: no error reported\n{text}").into());
    }
    golden(&dir.join("invalid").join(format!("{name}.expected")), &text)
}

fn valid_base() -> Result<(), Failed> {
    let (code, text) = validate_text(&golden_dir(), "valid/base.yaml");
    if code == 0 {
        Ok(())
    } else {
        Err(format!("valid/base.yaml: exit code {code}, expected 0\n{text}").into())
    }
}

/// The generated hostile inputs, by name (their bytes: [`generated_bytes`]).
const GENERATED: [&str; 5] = [
    "fifty-megabytes",
    "binary-garbage",
    "latin1",
    "nul-bytes",
    "fifo",
];

fn generated_bytes(name: &str) -> Vec<u8> {
    match name {
        // 50 MB of plausible YAML: refused from its size, before it is read.
        "fifty-megabytes" => {
            let line = "# padding padding padding padding padding padding padding padding\n";
            let mut big = String::from("version: 1\n");
            while big.len() < 50 * 1024 * 1024 {
                big.push_str(line);
            }
            big.into_bytes()
        }
        // Binary garbage (a deterministic pseudo-random byte stream).
        "binary-garbage" => {
            let mut x: u32 = 0x2545_f491;
            (0..4096)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 17;
                    x ^= x << 5;
                    (x >> 24) as u8
                })
                .collect()
        }
        // Latin-1 text: valid YAML to a person, not UTF-8.
        "latin1" => b"version: 1\nname: R\xe9cif\n".to_vec(),
        // NUL bytes inside otherwise valid text.
        "nul-bytes" => b"version: 1\nname: a\0b\n".to_vec(),
        other => panic!("no generated input named {other}"),
    }
}

fn generated_case(name: &str) -> Result<(), Failed> {
    let tmp = tempfile::tempdir().expect("tempdir");
    let path = tmp.path().join(format!("{name}.yaml"));
    if name == "fifo" {
        // A FIFO named like a profile: refused from what it is, without opening it.
        let st = std::process::Command::new("mkfifo")
            .arg(&path)
            .status()
            .expect("mkfifo runs");
        assert!(st.success(), "mkfifo");
    } else {
        std::fs::write(&path, generated_bytes(name)).expect("write");
    }
    let started = std::time::Instant::now();
    let (code, text) = validate_text(tmp.path(), &format!("{name}.yaml"));
    println!("{name}: exit {code} in {:?}", started.elapsed());
    if code != 1 {
        return Err(format!("{name}: exit code {code}, expected 1\n{text}").into());
    }
    golden(
        &golden_dir()
            .join("generated")
            .join(format!("{name}.expected")),
        &text,
    )
}

/// The valid profiles made here that `rgs validate` warns about, by name.
const WARNED: [&str; 1] = ["policy-needs-more-memory"];

/// Writes the case `name` of [`WARNED`] into `dir` as `NAME.yaml`: the golden base profile
/// beside copies of its model and frames, its policy a component made here.
fn write_warned(dir: &Path, name: &str) {
    let golden = golden_dir();
    let copy = |from: &Path, to: &Path| {
        if let Some(parent) = to.parent() {
            std::fs::create_dir_all(parent).expect("mkdir");
        }
        std::fs::copy(from, to).unwrap_or_else(|e| panic!("{}: {e}", from.display()));
    };
    copy(&golden.join("fixtures/model.onnx"), &dir.join("model.onnx"));
    for side in ["port", "starboard"] {
        copy(
            &golden.join("frames").join(side).join("0001.jpg"),
            &dir.join("frames").join(side).join("0001.jpg"),
        );
    }
    let base = std::fs::read_to_string(golden.join("valid/base.yaml")).expect("base.yaml");
    let replace = |text: String, from: &str, to: &str| {
        assert!(text.contains(from), "valid/base.yaml has no `{from}`");
        text.replace(from, to)
    };
    let (wasm, cases, what) = match name {
        // `decide` grows its memory to 24 MiB and 64 KiB; the profile gives 16 MiB.
        "policy-needs-more-memory" => (
            wat_plugins::hungry(384),
            "classes: [no_deploy, coral, deploy]\nlevel: patch\ncases:\n  - name: grows its memory\n    cameras:\n      - {id: port, side: port, rows: 1, cols: 2, patches: \"DD\"}\n    expect: {deploy: true, score: 0.5}\n",
            "a policy whose own cases need more memory than the profile gives",
        ),
        other => panic!("no warned case named {other}"),
    };
    std::fs::create_dir_all(dir.join("policy")).expect("mkdir");
    std::fs::write(dir.join("policy/policy.wasm"), &wasm).expect("write");
    std::fs::write(dir.join("policy/cases.yaml"), cases).expect("write");
    let sha = {
        use sha2::Digest;
        sha2::Sha256::digest(&wasm)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect::<String>()
    };
    let mut text = replace(
        base,
        "# case: valid: the base every invalid case breaks in one way",
        &format!("# case: warned: {what}"),
    );
    text = replace(text, "../fixtures/model.onnx", "model.onnx");
    text = replace(text, "../fixtures/policy.wasm", "policy/policy.wasm");
    text = replace(
        text,
        "d6316019a75d34ff0be7a2486ee5c4643ef25f2d122d9ee5bd320862f0b56e7b",
        &sha,
    );
    text = replace(
        text,
        "  assets:\n    weights:\n      path: ../fixtures/weights.bin\n      sha256: \"828952d9cad7a0046f7cc2e721abbd561248a6bdc2bdbd76e4d4553e1cb9c9d3\"\n",
        "",
    );
    // a time budget no machine's hiccup reaches: the case is about memory
    text = replace(text, "time_per_call_ms: 20,", "time_per_call_ms: 200,");
    std::fs::write(dir.join(format!("{name}.yaml")), text).expect("write");
}

fn warned_case(name: &str) -> Result<(), Failed> {
    let tmp = tempfile::tempdir().expect("tempdir");
    write_warned(tmp.path(), name);
    let (code, text) = validate_text(tmp.path(), &format!("{name}.yaml"));
    if code != 0 {
        return Err(format!("{name}: exit code {code}, expected 0 (valid)\n{text}").into());
    }
    if !text.contains("warning[") {
        return Err(format!("{name}: no warning reported\n{text}").into());
    }
    golden(
        &golden_dir().join("warned").join(format!("{name}.expected")),
        &text,
    )
}

/// Every `.expected` file of the corpus.
fn expected_files() -> Vec<PathBuf> {
    let mut files = Vec::new();
    for sub in ["invalid", "generated", "warned"] {
        for e in std::fs::read_dir(golden_dir().join(sub)).expect("golden folder") {
            let p = e.expect("dir entry").path();
            if p.extension().is_some_and(|x| x == "expected") {
                files.push(p);
            }
        }
    }
    files.sort();
    files
}

/// Golden files are fixed points of [`normalise`]: nothing in them names the machine's
/// execution providers or ONNX Runtime build.
fn golden_files_are_normalised() -> Result<(), Failed> {
    let mut bad = Vec::new();
    for f in expected_files() {
        let text = std::fs::read_to_string(&f).expect("golden file reads");
        if normalise(&text) != text {
            bad.push(f.display().to_string());
        }
    }
    if bad.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{} golden files hold machine-dependent notes (re-bless with RGS_BLESS=1):\n{}",
            bad.len(),
            bad.join("\n")
        )
        .into())
    }
}

/// Every golden file belongs to a case: no stale `.expected` without its profile.
fn every_golden_file_has_its_case() -> Result<(), Failed> {
    let invalid = invalid_cases();
    let stale: Vec<String> = expected_files()
        .into_iter()
        .filter(|f| {
            let stem = f.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
            let sub = f
                .parent()
                .and_then(Path::file_name)
                .and_then(|s| s.to_str());
            match sub {
                Some("invalid") => !invalid.iter().any(|n| n == stem),
                Some("warned") => !WARNED.contains(&stem),
                _ => !GENERATED.contains(&stem),
            }
        })
        .map(|f| f.display().to_string())
        .collect();
    if stale.is_empty() {
        Ok(())
    } else {
        Err(format!("golden files without a case:\n{}", stale.join("\n")).into())
    }
}

fn holds_at_least_40_invalid_profiles() -> Result<(), Failed> {
    let n = invalid_cases().len();
    if n >= 40 {
        Ok(())
    } else {
        Err(format!("the golden corpus must hold at least 40 invalid profiles, found {n}").into())
    }
}

/// The masking itself, on the notes a GPU machine with another ONNX Runtime would print.
fn normalise_masks_provider_and_build() -> Result<(), Failed> {
    let here = "error[x]: y\n  note: execution provider coreml not used: this build has none\n  note: model invalid/../fixtures/model.onnx runs on cpu (1.31.1 (a build, commit 6af1a93))\n  note: policy primary (patch-threshold 0.1.0, WIT rgs:policy@1.0.0)\n";
    let there = "error[x]: y\n  note: model invalid/../fixtures/model.onnx runs on gpu0 (1.99.0 (another build))\n  note: policy primary (patch-threshold 0.1.0, WIT rgs:policy@1.0.0)\n";
    let want = format!(
        "error[x]: y\n  note: model invalid/../fixtures/model.onnx {MODEL_NOTE_MASK}\n  note: policy primary (patch-threshold 0.1.0, WIT rgs:policy@1.0.0)\n"
    );
    for (machine, text) in [("here", here), ("there", there)] {
        let got = normalise(text);
        if got != want {
            return Err(format!("{machine}: normalised to\n{got}\nexpected\n{want}").into());
        }
    }
    Ok(())
}

fn main() {
    let args = Arguments::from_args();
    let mut trials = vec![
        Trial::test(
            "corpus::holds_at_least_40_invalid_profiles",
            holds_at_least_40_invalid_profiles,
        ),
        // While blessing, the other trials rewrite the files this one reads (with
        // normalised text); it is ignored then.
        Trial::test(
            "corpus::golden_files_are_normalised",
            golden_files_are_normalised,
        )
        .with_ignored_flag(common::blessing()),
        Trial::test(
            "corpus::every_golden_file_has_its_case",
            every_golden_file_has_its_case,
        ),
        Trial::test(
            "normalise::masks_provider_and_build",
            normalise_masks_provider_and_build,
        ),
        Trial::test("valid::base", valid_base),
    ];
    for name in invalid_cases() {
        trials.push(Trial::test(format!("invalid::{name}"), move || {
            invalid_case(&name)
        }));
    }
    for name in GENERATED {
        trials.push(Trial::test(format!("generated::{name}"), move || {
            generated_case(name)
        }));
    }
    for name in WARNED {
        trials.push(Trial::test(format!("warned::{name}"), move || {
            warned_case(name)
        }));
    }
    libtest_mimic::run(&args, trials).exit();
}
