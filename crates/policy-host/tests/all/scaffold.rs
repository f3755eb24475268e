//! `rgs plugin new`: the generated crate builds, passes its own tests, becomes
//! a component that the host loads, and decides.

use crate::common;

use common::{frame, workspace_root};
use rgs_policy_host::{HostOptions, PluginConfig, PolicyHost, scaffold, sha256_hex};
use std::process::Command;

#[test]
fn bad_names_are_refused() {
    for bad in ["", "Upper", "9lives", "a_b", "trailing-", "x y"] {
        assert!(scaffold::check_name(bad).is_err(), "{bad:?}");
    }
    assert!(scaffold::check_name("mean-deploy2").is_ok());
    let dir = tempfile::tempdir().expect("tempdir");
    let sdk = workspace_root().join("plugins").join("rgs-sdk");
    let e = scaffold::new_plugin(dir.path(), "fine", scaffold::Sdk::At(&sdk)).unwrap_err();
    assert!(e.to_string().contains("already exists"), "{e}");
}

#[test]
fn generated_plugin_builds_tests_and_loads() {
    let dir = tempfile::tempdir().expect("tempdir");
    let crate_dir = dir.path().join("mean-deploy");
    let sdk = workspace_root().join("plugins").join("rgs-sdk");
    let files =
        scaffold::new_plugin(&crate_dir, "mean-deploy", scaffold::Sdk::At(&sdk)).expect("scaffold");
    assert!(files.iter().any(|f| f.ends_with("lib.rs")));
    // A shared target folder keeps reruns fast; offline: the workspace's crates are cached.
    let target = workspace_root()
        .join("target-plugins")
        .join("scaffold-test");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
    let out = Command::new(&cargo)
        .args(["test", "--offline", "--target-dir"])
        .arg(&target)
        .current_dir(&crate_dir)
        .env_remove("RUSTFLAGS")
        .output()
        .expect("cargo runs");
    assert!(
        out.status.success(),
        "generated crate's tests fail:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("deploys_above_alpha_only ... ok"));
    let wasm = scaffold::build_component(&crate_dir, Some(&target)).expect("component builds");
    let bytes = std::fs::read(&wasm).expect("component");
    let host = PolicyHost::new(HostOptions::default()).expect("host");
    let mut cfg = PluginConfig::new(&wasm, sha256_hex(&bytes));
    cfg.time_per_call = std::time::Duration::from_secs(2);
    let mut p = host.load(&cfg).expect("generated plugin loads");
    assert_eq!(p.metadata().name, "mean-deploy");
    // 20 of 28 patches at p(deploy) 0.8, the rest 0.1: mean 0.6 > 0.5.
    let o = p.decide(&frame(0, Some(0.5), &[("port", 20, 0)]));
    assert!(!o.fail_safe, "{:?}", o.cause);
    assert!(o.decision.deploy, "{}", o.decision.reason);
    let o = p.decide(&frame(1, Some(0.5), &[("port", 10, 0)]));
    assert!(!o.decision.deploy, "{}", o.decision.reason);
    // The generated cases file passes as generated.
    let file = rgs_policy_host::cases::CasesFile::load(&crate_dir.join("cases.yaml"))
        .expect("generated cases.yaml");
    let report = rgs_policy_host::cases::run(&host, &wasm, &file, &cfg).expect("cases run");
    println!("{}", report.table());
    assert!(report.all_passed(), "{}", report.table());
}

/// The SDK that `rgs plugin new` writes beside a plugin (outside this workspace) pins what
/// the workspace pins for the SDK crate: the same wit-bindgen, serde, serde_json,
/// serde_path_to_error and thiserror lines.
#[test]
fn bundled_sdk_manifests_match_the_workspace() {
    let read = |p: &std::path::Path| std::fs::read_to_string(p).expect("manifest");
    let workspace = read(&workspace_root().join("Cargo.toml"));
    let line = |text: &str, key: &str| {
        text.lines()
            .find(|l| l.starts_with(&format!("{key} = ")))
            .map(str::to_string)
    };
    let deps = |text: &str| -> Vec<String> {
        text.split("[dependencies]")
            .nth(1)
            .and_then(|rest| rest.split("\n[").next())
            .unwrap_or_default()
            .lines()
            .filter_map(|l| l.split_whitespace().next())
            .map(str::to_string)
            .collect()
    };
    // each bundled manifest pins what the workspace pins ...
    for (bundled, dep) in [
        (scaffold::SDK_MANIFEST, "wit-bindgen"),
        (scaffold::SDK_MANIFEST, "serde"),
        (scaffold::SDK_MANIFEST, "serde_json"),
        (scaffold::SDK_MANIFEST, "serde_path_to_error"),
        (scaffold::SDK_MANIFEST, "thiserror"),
        (scaffold::TYPES_MANIFEST, "thiserror"),
    ] {
        let pinned = line(bundled, dep);
        assert!(pinned.is_some(), "the bundled manifest names {dep}");
        assert_eq!(pinned, line(&workspace, dep), "{dep}");
    }
    // ... and the crates depend on exactly those
    let sdk = read(&workspace_root().join("plugins/rgs-sdk/Cargo.toml"));
    assert_eq!(
        deps(&sdk),
        [
            "rgs-policy-types",
            "serde.workspace",
            "serde_json.workspace",
            "serde_path_to_error.workspace",
            "thiserror.workspace",
            "wit-bindgen.workspace"
        ]
    );
    assert_eq!(
        deps(scaffold::SDK_MANIFEST),
        [
            "rgs-policy-types",
            "serde",
            "serde_json",
            "serde_path_to_error",
            "thiserror",
            "wit-bindgen"
        ]
    );
    let types = read(&workspace_root().join("plugins/types/Cargo.toml"));
    assert_eq!(deps(&types), ["thiserror.workspace"]);
    assert_eq!(deps(scaffold::TYPES_MANIFEST), ["thiserror"]);
}
