//! The researcher's path through the binary: `rgs plugin new` with nothing but `rgs` and
//! cargo (the SDK and WIT written beside the crate), a rule of their own and its native
//! tests, `rgs plugin build ../my-policy` from a sibling folder with a shared target folder
//! (`CARGO_TARGET_DIR`), the generated cases, a survey run with the plugin, cargo's own
//! error text when the code does not compile, and cases tested under a profile's limits.

use crate::common;

use common::{repo_root, rgs};
use std::path::Path;
use std::process::Output;

fn rgs_in(dir: &Path, args: &[&str], target: &Path) -> Output {
    rgs()
        .current_dir(dir)
        .env("CARGO_TARGET_DIR", target)
        .env("CARGO_NET_OFFLINE", "true")
        .env_remove("RUSTFLAGS")
        .args(args)
        .output()
        .expect("rgs")
}

#[test]
fn a_scaffold_with_nothing_but_rgs_and_cargo_builds_tests_and_runs() {
    use common::fixtures::*;
    let tmp = tempfile::tempdir().expect("tempdir");
    let work = tmp.path().join("work");
    let elsewhere = tmp.path().join("elsewhere");
    std::fs::create_dir_all(&work).expect("mkdir");
    std::fs::create_dir_all(&elsewhere).expect("mkdir");
    // The scaffold test's target folder: the SDK's dependencies are compiled once for both.
    let target = repo_root().join("target-plugins").join("scaffold-test");
    let made = rgs()
        .current_dir(&work)
        .env_remove("RGS_POLICY_SDK")
        .args(["plugin", "new", "my-policy"])
        .output()
        .expect("rgs plugin new");
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let crate_dir = work.join("my-policy");
    // the SDK and its WIT travel with rgs: nothing points into a checkout
    let manifest = std::fs::read_to_string(crate_dir.join("Cargo.toml")).expect("Cargo.toml");
    assert!(
        manifest.contains("path = \"rgs-sdk/rgs-sdk\""),
        "{manifest}"
    );
    assert!(
        !manifest.contains(&repo_root().display().to_string()),
        "{manifest}"
    );
    assert!(crate_dir.join("rgs-sdk/wit/v1.1.0/policy.wit").is_file());
    assert!(crate_dir.join("rgs-sdk/sdk/src/types.rs").is_file());

    // a rule of the researcher's own, and its native tests
    let lib = crate_dir.join("src").join("lib.rs");
    let code = std::fs::read_to_string(&lib).expect("lib.rs");
    let ruled = code.replace(
        "let deploy = score > alpha;",
        "let deploy = score > alpha && frame.cameras.len() <= 4;",
    );
    assert_ne!(
        ruled, code,
        "the template's rule is where the test edits it"
    );
    std::fs::write(&lib, &ruled).expect("write");
    let tested = std::process::Command::new(std::env::var("CARGO").unwrap_or("cargo".into()))
        .args(["test", "--offline", "--target-dir"])
        .arg(&target)
        .current_dir(&crate_dir)
        .env_remove("RUSTFLAGS")
        .output()
        .expect("cargo test");
    assert!(
        tested.status.success(),
        "{}{}",
        String::from_utf8_lossy(&tested.stdout),
        String::from_utf8_lossy(&tested.stderr)
    );

    // built from a sibling folder, with CARGO_TARGET_DIR given relatively (taken relative to
    // where rgs runs, as cargo does)
    let up = "../".repeat(elsewhere.components().count() - 1);
    let relative_target = format!(
        "{up}{}",
        target.display().to_string().trim_start_matches('/')
    );
    let built = rgs_in(
        &elsewhere,
        &["plugin", "build", "../work/my-policy"],
        Path::new(&relative_target),
    );
    let stdout = String::from_utf8_lossy(&built.stdout);
    assert!(
        built.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&built.stderr)
    );
    let wasm = crate_dir.join("my-policy.wasm");
    assert!(
        wasm.is_file(),
        "the component is beside its crate: {stdout}"
    );
    assert!(stdout.contains("sha256"), "{stdout}");
    assert!(
        target
            .join("wasm32-unknown-unknown/release/my_policy.wasm")
            .is_file(),
        "CARGO_TARGET_DIR, resolved against the current folder, is the target folder"
    );
    assert!(
        !crate_dir.join("target").exists(),
        "nothing was built in the crate's own target folder"
    );

    // its generated cases pass, and it runs in a profile
    let cases = rgs()
        .current_dir(&crate_dir)
        .args(["plugin", "test", "my-policy.wasm", "--cases", "cases.yaml"])
        .output()
        .expect("rgs plugin test");
    assert!(
        cases.status.success(),
        "{}{}",
        String::from_utf8_lossy(&cases.stdout),
        String::from_utf8_lossy(&cases.stderr)
    );
    let frames = tmp.path().join("frames");
    make_frames(&frames, 3);
    let model = make_model(tmp.path(), "tiny");
    let out = tmp.path().join("out");
    let profile = write_profile(
        tmp.path(),
        &Setup::new(model, one_camera(&frames), out.clone()),
    );
    use_plugin(&profile, &wasm);
    let ran = rgs()
        .arg("run")
        .arg("--profile")
        .arg(&profile)
        .args(["--progress", "never"])
        .output()
        .expect("rgs run");
    assert!(
        ran.status.success(),
        "{}",
        String::from_utf8_lossy(&ran.stderr)
    );
    let log = std::fs::read_to_string(out.join("decisions.jsonl")).expect("log");
    assert_eq!(log.lines().count(), 3, "{log}");
    assert!(
        log.contains("mean p(deploy)"),
        "the scaffold's policy decided: {log}"
    );
    // A 1.1 plugin: told the set's context, and what it logged is in each record.
    let inspected = rgs()
        .args(["plugin", "inspect"])
        .arg(&wasm)
        .output()
        .expect("rgs plugin inspect");
    let inspected = String::from_utf8_lossy(&inspected.stdout);
    assert!(
        inspected.contains("1.1.0"),
        "inspect names the version: {inspected}"
    );
    for (i, line) in log.lines().enumerate() {
        let rec: serde_json::Value = serde_json::from_str(line).expect("record");
        let logged = &rec["decision"]["log"];
        assert_eq!(logged.as_array().map(Vec::len), Some(1), "set {i}: {line}");
        assert_eq!(logged[0]["level"], "debug", "{line}");
        let message = logged[0]["message"].as_str().expect("message");
        assert!(
            message.starts_with(&format!("frame {i} (")) && message.contains("mean p(deploy)"),
            "{message}"
        );
    }

    // A compile error: cargo's own error text is in rgs's message, with the file and line.
    std::fs::write(
        &lib,
        format!("{ruled}\nfn broken() -> u32 {{ \"not a number\" }}\n"),
    )
    .expect("write");
    let failed = rgs_in(
        &elsewhere,
        &["plugin", "build", "../work/my-policy"],
        &target,
    );
    let stderr = String::from_utf8_lossy(&failed.stderr);
    assert_eq!(failed.status.code(), Some(2), "{stderr}");
    let message = &stderr[stderr
        .find("rgs: error:")
        .unwrap_or_else(|| panic!("no error line: {stderr}"))..];
    assert!(
        message.contains("cargo build failed") && message.contains("error[E0308]"),
        "the message carries cargo's error: {message}"
    );
}

#[test]
fn plugin_test_with_a_profile_runs_under_the_profiles_limits() {
    use common::fixtures::*;
    let tmp = tempfile::tempdir().expect("tempdir");
    let frames = tmp.path().join("frames");
    std::fs::create_dir_all(&frames).expect("mkdir");
    // plugin test reads the profile's policies only: the model it pins is never loaded
    std::fs::write(tmp.path().join("model.onnx"), b"not read").expect("write");
    let profile_with = |dir: &str, fuel: u64| {
        let d = tmp.path().join(dir);
        std::fs::create_dir_all(&d).expect("mkdir");
        write_profile(
            &d,
            &Setup {
                extra_decision: format!(
                    "  limits: {{ memory_mib: 64, time_per_call_ms: 50, fuel: {fuel} }}"
                ),
                ..Setup::new(
                    tmp.path().join("model.onnx"),
                    one_camera(&frames),
                    tmp.path().join("out"),
                )
            },
        )
    };
    let plugin = repo_root().join("plugins/dist/patch-threshold.wasm");
    let cases = repo_root().join("plugins/patch-threshold/cases.yaml");
    let test = |profile: Option<&Path>| {
        let mut cmd = rgs();
        cmd.args(["plugin", "test"])
            .arg(&plugin)
            .arg("--cases")
            .arg(&cases);
        if let Some(p) = profile {
            cmd.arg("--profile").arg(p);
        }
        let out = cmd.output().expect("rgs plugin test");
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        (out.status, text)
    };
    let (roomy, text) = test(None);
    assert!(roomy.success(), "{text}");
    assert!(text.contains("limits: 256 MiB, 10000 ms"), "{text}");
    // the profile's own limits, printed and used
    let (fits, text) = test(Some(&profile_with("fits", 50_000_000)));
    assert!(fits.success(), "{text}");
    assert!(
        text.contains("limits: 64 MiB, 50 ms and 50000000 fuel per call"),
        "{text}"
    );
    // 1000 fuel is too little even for the plugin's metadata: refused, saying why
    let (tight, text) = test(Some(&profile_with("tight", 1000)));
    assert!(!tight.success(), "{text}");
    assert!(text.contains("ran out of fuel"), "{text}");
}
