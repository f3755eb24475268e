//! WIT 1.1 beside 1.0: a 1.1 plugin is given the frame context and may log (bounded); a host
//! limited to 1.0 refuses it, naming the version; a 1.0 plugin cannot import 1.1's host.

use crate::common::frame;
use crate::common::wat_plugins::{
    FORGED_LINE, WIT_V1, WIT_V1_1, component, logger_v1_1, policy_module, world_importing,
};
use rgs_policy_host::log::{MAX_LOG_LINES, MAX_LOG_MESSAGE_BYTES};
use rgs_policy_host::{
    FrameContext, HostOptions, InitMode, LoadError, LogLevel, Plugin, PluginConfig, PolicyHost,
    Position, Sandbox, WitVersion, inspect_file, sha256_hex,
};

fn load_on(host: &PolicyHost, bytes: &[u8]) -> (tempfile::TempDir, Result<Plugin, LoadError>) {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("p.wasm");
    std::fs::write(&path, bytes).expect("write");
    let cfg = PluginConfig::new(&path, sha256_hex(bytes));
    (dir, host.load(&cfg))
}

fn context(sog: Option<f32>) -> FrameContext {
    FrameContext {
        position: Some(Position {
            latitude: -17.49,
            longitude: -149.83,
            age_ms: Some(40),
        }),
        speed_over_ground_mps: sog,
        depth_m: Some(6.5),
        altitude_m: None,
        latency_budget_ms: Some(2900),
    }
}

#[test]
fn a_1_1_plugin_is_given_the_context() {
    let host = PolicyHost::new(HostOptions::default()).expect("host");
    let (_d, p) = load_on(&host, &logger_v1_1(0, 8));
    let mut p = p.expect("a 1.1 plugin loads");
    assert_eq!(p.wit(), WitVersion::V1_1);
    assert_eq!(p.wit_version(), "1.1.0");
    assert_eq!(
        p.sandbox(),
        Sandbox::Pure,
        "the host's own import is no WASI"
    );
    assert_eq!(
        *p.init_mode(),
        InitMode::Once,
        "init ran once at load; frames start from its snapshot"
    );
    let f = frame(0, Some(0.4), &[("port", 2, 2)]);
    let o = p.decide_in(&f, &context(Some(0.75)));
    assert!(!o.fail_safe, "{:?}", o.cause);
    assert_eq!(
        o.decision.score, 0.75,
        "the speed over ground reached the plugin"
    );
    let o = p.decide_in(&f, &context(None));
    assert_eq!(o.decision.score, 0.5, "no speed: the plugin's own default");
    assert!(o.log.is_empty());
}

#[test]
fn a_1_1_plugins_log_is_bounded_escaped_and_kept_per_frame() {
    let host = PolicyHost::new(HostOptions::default()).expect("host");
    let (_d, p) = load_on(&host, &logger_v1_1(40, 2000));
    let mut p = p.expect("loads");
    let f = frame(3, Some(0.4), &[("port", 2, 2)]);
    for _ in 0..2 {
        let o = p.decide_in(&f, &context(Some(0.25)));
        assert!(!o.fail_safe, "{:?}", o.cause);
        assert_eq!(o.log.lines.len(), MAX_LOG_LINES, "{:?}", o.log.dropped);
        assert_eq!(o.log.dropped as usize, 40 - MAX_LOG_LINES);
        for l in &o.log.lines {
            assert_eq!(l.level, LogLevel::Warn);
            assert!(
                l.message.len() <= MAX_LOG_MESSAGE_BYTES,
                "{}",
                l.message.len()
            );
            assert!(l.message.starts_with("LLLL"), "{}", l.message);
            assert!(
                !l.message.contains('\n'),
                "a raw newline could forge a log line"
            );
            assert!(
                l.message.contains(&format!("\\n{FORGED_LINE}")),
                "{}",
                l.message
            );
            assert!(l.message.ends_with("bytes cut]"), "{}", l.message);
        }
    }
}

#[test]
fn a_1_0_only_host_refuses_a_1_1_plugin_naming_the_version() {
    let host = PolicyHost::new(HostOptions {
        wit_versions: vec![WitVersion::V1_0],
        ..HostOptions::default()
    })
    .expect("host");
    let (_d, p) = load_on(&host, &logger_v1_1(1, 8));
    let e = p.expect_err("refused").to_string();
    assert!(
        e.contains("rgs:policy/policy@1.1.0") && e.contains("(accepted: 1.0.0)"),
        "{e}"
    );
    // The same host runs a 1.0 plugin.
    let one_oh = component(&[WIT_V1], "plugin", &policy_module("", "", "", 1));
    let (_d, p) = load_on(&host, &one_oh);
    assert_eq!(p.expect("1.0 loads").wit(), WitVersion::V1_0);
}

#[test]
fn a_1_0_plugin_cannot_import_the_1_1_host() {
    let w = world_importing(&["rgs:policy/host@1.1.0"]);
    let bytes = component(
        &[WIT_V1_1, &w],
        "plugin",
        &policy_module(
            r#"(import "rgs:policy/host@1.1.0" "log" (func $log (param i32 i32 i32)))"#,
            "",
            "(call $log (i32.const 1) (i32.const 0x500) (i32.const 2))",
            1,
        ),
    );
    let host = PolicyHost::new(HostOptions::default()).expect("host");
    let (_d, p) = load_on(&host, &bytes);
    let e = p.expect_err("refused").to_string();
    assert!(e.contains("rgs:policy/host@1.1.0"), "{e}");
}

#[test]
fn inspect_names_the_version() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("p.wasm");
    std::fs::write(&path, logger_v1_1(1, 8)).expect("write");
    let i = inspect_file(&path).expect("inspects");
    assert!(
        i.exports.iter().any(|e| e == "rgs:policy/policy@1.1.0"),
        "{:?}",
        i.exports
    );
    assert!(
        i.imports.iter().any(|e| e == "rgs:policy/host@1.1.0"),
        "{:?}",
        i.imports
    );
}
