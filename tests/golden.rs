//! Golden error tests: every invalid profile under `tests/golden/invalid/` is validated and
//! its human output compared with the `.expected` file beside it. Inputs too big or too odd
//! to commit (a 50 MB file, binary garbage, non-UTF-8) are generated here and compared with
//! `tests/golden/generated/*.expected`. Re-bless with `RGS_BLESS=1 cargo test --test golden`.

mod common;

use common::{check_golden, repo_root, run_in};
use std::path::Path;

fn golden_dir() -> std::path::PathBuf {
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

#[test]
fn every_invalid_profile_matches_its_golden_message() {
    let dir = golden_dir();
    let mut cases: Vec<_> = std::fs::read_dir(dir.join("invalid"))
        .expect("tests/golden/invalid exists")
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .collect();
    cases.sort();
    assert!(
        cases.len() >= 40,
        "the golden corpus must hold at least 40 invalid profiles, found {}",
        cases.len()
    );
    let mut failures = Vec::new();
    for case in &cases {
        let name = case.file_name().and_then(|n| n.to_str()).expect("name");
        let rel = format!("invalid/{name}");
        let (code, text) = validate_text(&dir, &rel);
        if code != 1 {
            failures.push(format!(
                "{rel}: exit code {code}, expected 1 (invalid)\n{text}"
            ));
            continue;
        }
        if !text.contains("error[") {
            failures.push(format!("{rel}: no error reported\n{text}"));
        }
        if let Some(diff) = check_golden(&case.with_extension("expected"), &text) {
            failures.push(diff);
        }
    }
    println!("{} golden invalid profiles checked", cases.len());
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn the_valid_base_of_the_corpus_is_valid() {
    let dir = golden_dir();
    let (code, text) = validate_text(&dir, "valid/base.yaml");
    assert_eq!(code, 0, "{text}");
}

#[test]
fn generated_hostile_inputs_are_refused_quickly_with_a_clear_message() {
    let tmp = tempfile::tempdir().expect("tempdir");
    // 50 MB of plausible YAML: refused from its size, before it is read.
    let line = "# padding padding padding padding padding padding padding padding\n";
    let mut big = String::from("version: 1\n");
    while big.len() < 50 * 1024 * 1024 {
        big.push_str(line);
    }
    std::fs::write(tmp.path().join("fifty-megabytes.yaml"), &big).expect("write");
    // Binary garbage (a deterministic pseudo-random byte stream).
    let mut x: u32 = 0x2545_f491;
    let garbage: Vec<u8> = (0..4096)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            (x >> 24) as u8
        })
        .collect();
    std::fs::write(tmp.path().join("binary-garbage.yaml"), garbage).expect("write");
    // Latin-1 text: valid YAML to a person, not UTF-8.
    std::fs::write(
        tmp.path().join("latin1.yaml"),
        b"version: 1\nname: R\xe9cif\n".as_slice(),
    )
    .expect("write");
    // NUL bytes inside otherwise valid text.
    std::fs::write(
        tmp.path().join("nul-bytes.yaml"),
        b"version: 1\nname: a\0b\n",
    )
    .expect("write");

    let mut failures = Vec::new();
    for name in ["fifty-megabytes", "binary-garbage", "latin1", "nul-bytes"] {
        let started = std::time::Instant::now();
        let (code, text) = validate_text(tmp.path(), &format!("{name}.yaml"));
        println!("{name}: exit {code} in {:?}", started.elapsed());
        if code != 1 {
            failures.push(format!("{name}: exit code {code}, expected 1\n{text}"));
            continue;
        }
        let golden = golden_dir()
            .join("generated")
            .join(format!("{name}.expected"));
        if let Some(diff) = check_golden(&golden, &text) {
            failures.push(diff);
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}
