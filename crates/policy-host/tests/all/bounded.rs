//! The sandbox's bounds hold however the host is used: the epoch deadline is enforced
//! after the `PolicyHost` is dropped, no WASI host call outlasts the deadline (random
//! bytes, sleeps, poll lists, stream writes), and what a plugin says is cut and escaped
//! before anyone logs it.

use crate::common;

use common::frame;
use common::wat_plugins::{
    FORGED_LINE, WASI_CLI, WASI_CLOCKS, WASI_IO, WIT_V1, component, huge_error, policy_module,
    random_asker, spinner, static_counter, world_importing,
};
use rgs_policy_host::wasi::{MAX_POLL_LIST, MAX_RANDOM_BYTES};
use rgs_policy_host::{
    HostOptions, LoadError, MAX_CAUSE_BYTES, MAX_REASON_BYTES, Outcome, Plugin, PluginConfig,
    PolicyHost, sha256_hex,
};
use std::time::Duration;

// 100 ms: long enough that a loaded 2-core CI machine (tests in parallel) still schedules
// the epoch ticker well inside twice the budget, short against what the hostile calls
// would take unbounded (a spinner: seconds; 64 MiB of random: 227 ms in release).
const BUDGET: Duration = Duration::from_millis(100);

fn load_with(
    host: &PolicyHost,
    bytes: &[u8],
    memory: usize,
    budget: Duration,
) -> (tempfile::TempDir, Plugin) {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("p.wasm");
    std::fs::write(&path, bytes).expect("write");
    let mut cfg = PluginConfig::new(&path, sha256_hex(bytes));
    cfg.time_per_call = budget;
    // A huge budget (a spinner burns it in about a second or more), so that only the
    // wall-clock deadline can stop a plugin in time, and a test of it ends either way.
    cfg.fuel_per_call = 2_000_000_000;
    cfg.memory_limit_bytes = memory;
    let p = host.load(&cfg).expect("plugin loads");
    (dir, p)
}

fn load(bytes: &[u8]) -> (tempfile::TempDir, PolicyHost, Plugin) {
    let host = PolicyHost::new(HostOptions::default()).expect("host");
    let (dir, p) = load_with(&host, bytes, 8 << 20, BUDGET);
    (dir, host, p)
}

fn decide(p: &mut Plugin, i: u64) -> Outcome {
    p.decide(&frame(i, Some(0.4), &[("port", 9, 5)]))
}

fn within_twice_the_budget(o: &Outcome) {
    assert!(
        o.latency <= 2 * BUDGET,
        "took {:?} against a budget of {BUDGET:?}: {:?}",
        o.latency,
        o.cause
    );
}

#[test]
fn the_deadline_holds_after_the_host_is_dropped() {
    let (_dir, host, mut p) = load(&spinner());
    drop(host);
    for i in 0..3 {
        let o = decide(&mut p, i);
        assert!(o.fail_safe, "{o:?}");
        assert_eq!(o.cause.as_ref().map(|c| c.kind()), Some("timeout"), "{o:?}");
        within_twice_the_budget(&o);
        println!(
            "spinner, host dropped: frame {i} fail-safe in {:?}",
            o.latency
        );
    }
}

#[test]
fn random_bytes_are_capped_per_call() {
    let (_dir, _host, mut big) = load(&random_asker(64 << 20));
    for i in 0..2 {
        let o = decide(&mut big, i);
        let cause = o
            .cause
            .as_ref()
            .map(ToString::to_string)
            .unwrap_or_default();
        assert!(o.fail_safe, "{o:?}");
        assert_eq!(
            o.cause.as_ref().map(|c| c.kind()),
            Some("host_limit"),
            "{o:?}"
        );
        assert!(
            cause.contains("get-random-bytes asked for 67108864 bytes")
                && cause.contains(&format!("at most {MAX_RANDOM_BYTES}")),
            "{cause}"
        );
        within_twice_the_budget(&o);
        println!("64 MiB of random: frame {i} refused in {:?}", o.latency);
    }
    // The limit itself is given, quickly.
    let (_dir, _host, mut ok) = load(&random_asker(MAX_RANDOM_BYTES));
    let o = decide(&mut ok, 0);
    assert!(!o.fail_safe, "{:?}", o.cause);
    within_twice_the_budget(&o);
    println!(
        "{MAX_RANDOM_BYTES} bytes of random: decided in {:?}",
        o.latency
    );
}

fn clock_world() -> String {
    world_importing(&["wasi:clocks/monotonic-clock@0.2.0", "wasi:io/poll@0.2.0"])
}

const CLOCK_IMPORTS: &str = r#"
  (import "wasi:clocks/monotonic-clock@0.2.0" "subscribe-duration" (func $sub (param i64) (result i32)))
  (import "wasi:io/poll@0.2.0" "[method]pollable.block" (func $block (param i32)))
  (import "wasi:io/poll@0.2.0" "poll" (func $poll (param i32 i32 i32)))"#;

#[test]
fn a_sleep_returns_at_once() {
    // Sleeps 2 s on the monotonic clock, then decides: a host call that waited would
    // hold the thread past any deadline.
    let bytes = component(
        &[WASI_IO, WASI_CLOCKS, &clock_world()],
        "plugin",
        &policy_module(
            CLOCK_IMPORTS,
            "",
            "(call $block (call $sub (i64.const 2000000000)))",
            1,
        ),
    );
    let (_dir, _host, mut p) = load(&bytes);
    let o = decide(&mut p, 0);
    assert!(!o.fail_safe, "{:?}", o.cause);
    within_twice_the_budget(&o);
    println!("sleep of 2 s: decided in {:?}", o.latency);
}

#[test]
fn a_huge_poll_list_is_refused_unread() {
    // One pollable, listed 4 M times (16 MiB of handles).
    let n = 4 << 20;
    let bytes = component(
        &[WASI_IO, WASI_CLOCKS, &clock_world()],
        "plugin",
        &policy_module(
            CLOCK_IMPORTS,
            "",
            &format!(
                "(local.set $j (call $sub (i64.const 0)))
                 (local.set $i (i32.const 0x100000))
                 (loop $l
                   (i32.store (local.get $i) (local.get $j))
                   (local.set $i (i32.add (local.get $i) (i32.const 4)))
                   (br_if $l (i32.lt_u (local.get $i) (i32.const {end}))))
                 (call $poll (i32.const 0x100000) (i32.const {n}) (i32.const 0x900))",
                end = 0x100000 + 4 * n
            ),
            (0x100000 + 4 * n as u32) / 65536 + 1,
        ),
    );
    let host = PolicyHost::new(HostOptions::default()).expect("host");
    // Filling the list takes guest time: a budget for that.
    let (_dir, mut p) = load_with(&host, &bytes, 64 << 20, Duration::from_secs(5));
    let o = decide(&mut p, 0);
    let cause = o
        .cause
        .as_ref()
        .map(ToString::to_string)
        .unwrap_or_default();
    assert_eq!(
        o.cause.as_ref().map(|c| c.kind()),
        Some("host_limit"),
        "{o:?}"
    );
    assert!(
        cause.contains(&format!("poll of {n} pollables"))
            && cause.contains(&MAX_POLL_LIST.to_string()),
        "{cause}"
    );
}

#[test]
fn a_write_larger_than_the_stream_takes_is_refused_before_it_is_copied() {
    let world = world_importing(&["wasi:cli/stdout@0.2.0", "wasi:io/streams@0.2.0"]);
    let len = 6 << 20;
    let bytes = component(
        &[WASI_IO, WASI_CLI, &world],
        "plugin",
        &policy_module(
            r#"
  (import "wasi:cli/stdout@0.2.0" "get-stdout" (func $stdout (result i32)))
  (import "wasi:io/streams@0.2.0" "[method]output-stream.write" (func $write (param i32 i32 i32 i32)))"#,
            "",
            &format!(
                "(call $write (call $stdout) (i32.const 0x10000) (i32.const {len}) (i32.const 0x900))"
            ),
            (0x10000 + len) / 65536 + 1,
        ),
    );
    let (_dir, _host, mut p) = load(&bytes);
    let o = decide(&mut p, 0);
    let cause = o
        .cause
        .as_ref()
        .map(ToString::to_string)
        .unwrap_or_default();
    assert_eq!(
        o.cause.as_ref().map(|c| c.kind()),
        Some("host_limit"),
        "{o:?}"
    );
    assert!(cause.contains(&format!("write of {len} bytes")), "{cause}");
    within_twice_the_budget(&o);
}

#[test]
fn a_huge_error_is_cut_and_cannot_forge_log_lines() {
    let len = 20_000_000;
    let host = PolicyHost::new(HostOptions::default()).expect("host");
    let (_dir, mut p) = load_with(&host, &huge_error(len), 32 << 20, Duration::from_secs(2));
    let o = decide(&mut p, 0);
    assert_eq!(
        o.cause.as_ref().map(|c| c.kind()),
        Some("decide_error"),
        "{o:?}"
    );
    let cause = o
        .cause
        .as_ref()
        .map(ToString::to_string)
        .unwrap_or_default();
    assert!(cause.len() <= MAX_CAUSE_BYTES + 64, "{} bytes", cause.len());
    assert!(!cause.contains('\n'), "{cause}");
    assert!(cause.contains(&format!("\\n{FORGED_LINE}")), "{cause}");
    assert!(cause.contains("bytes cut]"), "{cause}");
    assert!(o.decision.reason.len() <= MAX_REASON_BYTES && !o.decision.reason.contains('\n'));
    println!(
        "{len}-byte error: cause of {} bytes: {cause:.120}...",
        cause.len()
    );
}

#[test]
fn a_reason_is_escaped() {
    let bytes = component(
        &[WIT_V1],
        "plugin",
        &policy_module(
            "",
            r#"(data (i32.const 0x600) "ok\0aFORGED line")"#,
            "(i32.store (i32.const 0x41c) (i32.const 0x600)) (i32.store (i32.const 0x420) (i32.const 14))",
            1,
        ),
    );
    let (_dir, _host, mut p) = load(&bytes);
    let o = decide(&mut p, 0);
    assert!(!o.fail_safe, "{:?}", o.cause);
    assert_eq!(o.decision.reason, "ok\\nFORGED line");
}

#[test]
fn a_trap_quotes_stderr_escaped() {
    let world = world_importing(&["wasi:cli/stderr@0.2.0", "wasi:io/streams@0.2.0"]);
    let bytes = component(
        &[WASI_IO, WASI_CLI, &world],
        "plugin",
        &policy_module(
            r#"
  (import "wasi:cli/stderr@0.2.0" "get-stderr" (func $stderr (result i32)))
  (import "wasi:io/streams@0.2.0" "[method]output-stream.blocking-write-and-flush" (func $bw (param i32 i32 i32 i32)))"#,
            r#"(data (i32.const 0x600) "Traceback\0aFORGED line\0a")"#,
            "(call $bw (call $stderr) (i32.const 0x600) (i32.const 22) (i32.const 0x900)) unreachable",
            1,
        ),
    );
    let (_dir, _host, mut p) = load(&bytes);
    let o = decide(&mut p, 0);
    let cause = o
        .cause
        .as_ref()
        .map(ToString::to_string)
        .unwrap_or_default();
    assert_eq!(o.cause.as_ref().map(|c| c.kind()), Some("trap"), "{o:?}");
    assert!(
        cause.contains("plugin stderr: Traceback\\nFORGED line"),
        "{cause}"
    );
    assert!(!cause.contains('\n'), "{cause}");
}

#[test]
fn a_name_with_a_control_character_is_refused() {
    let bytes = component(
        &[WIT_V1],
        "plugin",
        &policy_module("", r#"(data (i32.const 0x100) "wat\0atest")"#, "", 1),
    );
    let host = PolicyHost::new(HostOptions::default()).expect("host");
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("p.wasm");
    std::fs::write(&path, &bytes).expect("write");
    let e = host
        .load(&PluginConfig::new(&path, sha256_hex(&bytes)))
        .unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, LoadError::BadMetadata { .. }), "{msg}");
    assert!(
        msg.contains("name `wat\\ntest`") && !msg.contains('\n'),
        "{msg}"
    );
}

#[test]
fn statics_start_fresh_on_every_frame() {
    let (_dir, _host, mut p) = load(&static_counter());
    for i in 0..4 {
        let o = decide(&mut p, i);
        assert!(!o.fail_safe, "{:?}", o.cause);
        assert_eq!(o.decision.reason, "g=1 m=1", "frame {i}");
    }
}
