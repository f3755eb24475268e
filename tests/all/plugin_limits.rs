//! `rgs validate` measures a policy in the cases file beside its component and warns when
//! the slowest call exceeds the profile's `decision.limits.time_per_call_ms` (the memory
//! warning's exact text is the golden `tests/golden/warned/policy-needs-more-memory`).

use crate::common;
use crate::sandbox::wat_plugins;

use common::fixtures::*;
use common::rgs;

#[test]
fn validate_warns_when_a_plugins_own_cases_are_slower_than_the_profiles_budget() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let plugin_dir = tmp.path().join("slow");
    std::fs::create_dir_all(&plugin_dir).expect("mkdir");
    let wasm = plugin_dir.join("slow.wasm");
    // some 10^8 steps: tens of milliseconds or more on any machine
    std::fs::write(&wasm, wat_plugins::slow(100_000_000)).expect("write");
    std::fs::write(
        plugin_dir.join("slow.cases.yaml"),
        "classes: [no_deploy, coral, deploy]\nlevel: patch\ncases:\n  - name: counts\n    cameras:\n      - {id: down, side: centre, rows: 1, cols: 2, patches: \"DD\"}\n    expect: {deploy: true}\n",
    )
    .expect("write");
    let model = make_model(tmp.path(), "tiny");
    let frames = tmp.path().join("frames");
    std::fs::create_dir_all(&frames).expect("mkdir");
    let validate = |time_per_call_ms: u32| {
        let d = tmp.path().join(format!("at-{time_per_call_ms}"));
        std::fs::create_dir_all(&d).expect("mkdir");
        let profile = write_profile(
            &d,
            &Setup {
                extra_decision: format!(
                    "  limits: {{ memory_mib: 16, time_per_call_ms: {time_per_call_ms}, fuel: 50000000000 }}"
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
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        (out.status.code(), text)
    };
    let (code, out) = validate(1);
    println!("{out}");
    assert_eq!(code, Some(0), "a warning, not an error: {out}");
    let warning = out
        .lines()
        .find(|l| l.starts_with("warning[plugin-time]"))
        .unwrap_or_else(|| panic!("no time warning:\n{out}"));
    assert!(
        warning.starts_with("warning[plugin-time]: policy primary (wat-test): its own cases (")
            && warning.contains("slow.cases.yaml) take ")
            && warning.contains(" ms per call on this machine (case `counts`), more than `time_per_call_ms: 1`: under this profile such a frame gets the fail-safe decision"),
        "{warning}"
    );
    assert!(
        out.contains("(at `decision.limits.time_per_call_ms`)"),
        "{out}"
    );
    assert!(!out.contains("warning[plugin-memory]"), "{out}");
    // with a budget it fits: nothing to say
    let (code, out) = validate(4000);
    assert_eq!(code, Some(0), "{out}");
    assert!(!out.contains("warning[plugin-"), "{out}");
}
