//! The hostile corpus: plugins that each misbehave in one way. For each, the
//! host does not crash, the frame gets the fail-safe decision (or the plugin is
//! refused at load), the error says what happened, and the next frame is decided
//! normally. Prints the results as a table.

use crate::common;

use common::wat_plugins::{Parts, WASI_RANDOM, module_from, world_importing};
use common::{WIT_V1, component, frame};
use rgs_policy_host::{
    FailureCause, HostOptions, LoadError, MAX_CAUSE_BYTES, PluginConfig, PolicyHost, sha256_hex,
};
use std::time::Duration;

/// The corpus's module (`hostile`, from the shared template): `decide` misbehaves (runs
/// `hostile`) only on frame 1, so that frame 2 shows the next (fresh) instance decides
/// normally; `extra` goes first in the module (imports, helpers).
fn module(version: &str, init_body: &str, hostile: &str, extra: &str, pages: u32) -> String {
    module_from(&Parts {
        name: "hostile",
        version,
        imports: extra,
        funcs: r#"(data (i32.const 0x650) "bow")
  (data (i32.const 0x700) "no grid in this frame")"#,
        init: init_body,
        decide: &format!("(if (i64.eq (local.get 0) (i64.const 1)) (then {hostile}))"),
        pages,
    })
}

fn policy_component(init_body: &str, hostile: &str, extra: &str, pages: u32) -> Vec<u8> {
    component(
        &[WIT_V1],
        "plugin",
        &module("1.0.0", init_body, hostile, extra, pages),
    )
}

/// Where a case is expected to end.
enum Want {
    /// Refused at load; the error text contains this.
    Refused(&'static str),
    /// Frame 1 gets the fail-safe with a cause of this kind, whose text contains this.
    FailSafe(&'static [&'static str], &'static str),
}

struct Case {
    name: &'static str,
    bytes: Vec<u8>,
    /// Pin another sha256 than the file's.
    wrong_pin: bool,
    fuel: u64,
    want: Want,
}

fn case(name: &'static str, bytes: Vec<u8>, want: Want) -> Case {
    Case {
        name,
        bytes,
        wrong_pin: false,
        fuel: 10_000_000_000,
        want,
    }
}

fn wasi_world(pkg: &str, import_iface: &str) -> (String, String) {
    let wit = WIT_V1.replace(
        "world plugin {\n    export policy;",
        &format!("world plugin {{\n    import {import_iface};\n    export policy;"),
    );
    (pkg.to_string(), wit)
}

fn corpus() -> Vec<Case> {
    let good = policy_component("", "", "", 1);
    let mut cases = vec![
        case(
            "endless loop in decide",
            policy_component("", "(loop $l (br $l))", "", 1),
            Want::FailSafe(&["timeout"], "time budget"),
        ),
        Case {
            fuel: 1_000_000,
            ..case(
                "endless loop, small fuel",
                policy_component("", "(loop $l (br $l))", "", 1),
                Want::FailSafe(&["fuel"], "out of fuel"),
            )
        },
        case(
            "endless loop in init",
            policy_component("(loop $l (br $l))", "", "", 1),
            Want::Refused("`init` refused the settings/assets: exceeded its time budget of 1s"),
        ),
        case(
            "memory bomb",
            policy_component(
                "",
                "(loop $l (drop (memory.grow (i32.const 64))) (br $l))",
                "",
                1,
            ),
            Want::FailSafe(&["memory"], "memory refused"),
        ),
        case(
            "stack overflow",
            policy_component(
                "",
                "(drop (call $rec (i32.const 0)))",
                "(func $rec (param i32) (result i32) (i32.add (call $rec (i32.add (local.get 0) (i32.const 1))) (i32.const 1)))",
                1,
            ),
            Want::FailSafe(&["stack_overflow"], "stack overflow"),
        ),
        case(
            "panic (unreachable)",
            policy_component("", "unreachable", "", 1),
            Want::FailSafe(&["trap"], "unreachable"),
        ),
        case(
            "returns Err",
            policy_component(
                "",
                "(i32.store8 (i32.const 0x400) (i32.const 1)) (i32.store (i32.const 0x404) (i32.const 0x700)) (i32.store (i32.const 0x408) (i32.const 21))",
                "",
                1,
            ),
            Want::FailSafe(&["decide_error"], "no grid in this frame"),
        ),
        case(
            "2 MiB Err, newlines in it",
            policy_component(
                "",
                "(memory.fill (i32.const 0x20000) (i32.const 0x0a) (i32.const 2000000)) \
                 (i32.store8 (i32.const 0x400) (i32.const 1)) (i32.store (i32.const 0x404) (i32.const 0x20000)) (i32.store (i32.const 0x408) (i32.const 2000000))",
                "",
                33,
            ),
            Want::FailSafe(&["decide_error"], "bytes cut]"),
        ),
        case(
            "asks wasi:random for 64 MiB",
            component(
                &[WASI_RANDOM, &world_importing(&["wasi:random/random@0.2.0"])],
                "plugin",
                &module(
                    "1.0.0",
                    "",
                    "(call $rand (i64.const 67108864) (i32.const 0x900))",
                    r#"(import "wasi:random/random@0.2.0" "get-random-bytes" (func $rand (param i64 i32)))"#,
                    1,
                ),
            ),
            Want::FailSafe(&["host_limit"], "the host gives at most 16384 per call"),
        ),
        case(
            "huge reason string",
            policy_component(
                "",
                "(i32.store (i32.const 0x41c) (i32.const 0x20000)) (i32.store (i32.const 0x420) (i32.const 1000000))",
                "",
                18,
            ),
            Want::FailSafe(&["malformed"], "reason is 1000000 bytes"),
        ),
        case(
            "string past memory end",
            policy_component(
                "",
                "(i32.store (i32.const 0x420) (i32.const 0x7fffffff))",
                "",
                1,
            ),
            Want::FailSafe(&["trap"], "out of bounds"),
        ),
        case(
            "NaN score",
            policy_component("", "(f32.store (i32.const 0x408) (f32.const nan))", "", 1),
            Want::FailSafe(&["malformed"], "score is NaN"),
        ),
        case(
            "score 7",
            policy_component("", "(f32.store (i32.const 0x408) (f32.const 7))", "", 1),
            Want::FailSafe(&["malformed"], "score 7 is outside [0, 1]"),
        ),
        case(
            "unknown side",
            policy_component(
                "",
                "(i32.store (i32.const 0x600) (i32.const 0x650)) (i32.store (i32.const 0x604) (i32.const 3)) \
                 (i32.store8 (i32.const 0x608) (i32.const 1)) (f32.store (i32.const 0x60c) (f32.const 0.5)) \
                 (i32.store (i32.const 0x40c) (i32.const 0x600)) (i32.store (i32.const 0x410) (i32.const 1))",
                "",
                1,
            ),
            Want::FailSafe(&["malformed"], "`bow`, a side with no camera"),
        ),
        case(
            "slow now and then (10x budget)",
            // ~2e9 iterations: far more than 10x the 200 ms budget; only on frame 1.
            policy_component(
                "",
                "(local.set 1 (i32.const 0)) (loop $l (local.set 1 (i32.add (local.get 1) (i32.const 1))) (br_if $l (i32.lt_u (local.get 1) (i32.const 2000000000))))",
                "",
                1,
            ),
            Want::FailSafe(&["timeout"], "time budget of 200ms"),
        ),
        case(
            "wrong WIT version (2.0.0)",
            component(
                &[&WIT_V1.replace("rgs:policy@1.0.0", "rgs:policy@2.0.0")],
                "plugin",
                &module("2.0.0", "", "", "", 1),
            ),
            Want::Refused(
                "rgs:policy/policy@2.0.0, a WIT version this host does not accept (accepted: 1.0.0, 1.1.0)",
            ),
        ),
        {
            let (dep, wit) = wasi_world(
                "package wasi:filesystem@0.2.0;\ninterface types {\n  read-file: func(path: string) -> list<u8>;\n}\n",
                "wasi:filesystem/types@0.2.0",
            );
            case(
                "imports a forged WASI fs call",
                component(
                    &[&dep, &wit],
                    "plugin",
                    &module(
                        "1.0.0",
                        "",
                        "(call $read (i32.const 0) (i32.const 0) (i32.const 0x900))",
                        r#"(import "wasi:filesystem/types@0.2.0" "read-file" (func $read (param i32 i32 i32)))"#,
                        1,
                    ),
                ),
                // WASI imports are answered by the deny-all context only; a function
                // the real interface lacks finds no implementation.
                Want::Refused(
                    "imports instance `wasi:filesystem/types@0.2.0`, but a matching implementation was not found",
                ),
            )
        },
        {
            let (dep, wit) = wasi_world(
                "package wasi:sockets@0.2.0;\ninterface tcp {\n  connect: func(port: u16);\n}\n",
                "wasi:sockets/tcp@0.2.0",
            );
            case(
                "imports a forged WASI socket",
                component(
                    &[&dep, &wit],
                    "plugin",
                    &module(
                        "1.0.0",
                        "",
                        "(call $connect (i32.const 80))",
                        r#"(import "wasi:sockets/tcp@0.2.0" "connect" (func $connect (param i32)))"#,
                        1,
                    ),
                ),
                Want::Refused(
                    "imports instance `wasi:sockets/tcp@0.2.0`, but a matching implementation was not found",
                ),
            )
        },
        {
            let (dep, wit) = wasi_world(
                "package acme:net@1.0.0;\ninterface http {\n  get: func(port: u16);\n}\n",
                "acme:net/http@1.0.0",
            );
            case(
                "imports a host interface",
                component(
                    &[&dep, &wit],
                    "plugin",
                    &module(
                        "1.0.0",
                        "",
                        "(call $get (i32.const 80))",
                        r#"(import "acme:net/http@1.0.0" "get" (func $get (param i32)))"#,
                        1,
                    ),
                ),
                Want::Refused(
                    "imports `acme:net/http@1.0.0`; policy plugins may import nothing but WASI 0.2",
                ),
            )
        },
        {
            let (dep, wit) = wasi_world(
                "package wasi:http@0.2.0;\ninterface outgoing-handler {\n  handle: func(port: u16);\n}\n",
                "wasi:http/outgoing-handler@0.2.0",
            );
            case(
                "imports WASI HTTP",
                component(
                    &[&dep, &wit],
                    "plugin",
                    &module(
                        "1.0.0",
                        "",
                        "(call $h (i32.const 80))",
                        r#"(import "wasi:http/outgoing-handler@0.2.0" "handle" (func $h (param i32)))"#,
                        1,
                    ),
                ),
                Want::Refused("imports `wasi:http/outgoing-handler@0.2.0`"),
            )
        },
        case(
            "corrupt bytes",
            {
                let mut b = good.clone();
                let n = b.len();
                b.truncate(n / 2);
                b[n / 4] ^= 0xff;
                b
            },
            Want::Refused("invalid component"),
        ),
        case(
            "random bytes",
            (0..4096u32)
                .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
                .collect(),
            Want::Refused("not a WebAssembly component"),
        ),
        case(
            "core module, not a component",
            wat::parse_str("(module (func (export \"decide\")))").expect("wat"),
            Want::Refused("it is a core module"),
        ),
        Case {
            wrong_pin: true,
            ..case(
                "wrong sha256",
                good.clone(),
                Want::Refused("sha256 mismatch"),
            )
        },
    ];
    cases.push(case(
        "well-behaved (control)",
        good,
        Want::FailSafe(&[], ""),
    ));
    cases
}

fn cfg(path: &std::path::Path, sha: String, fuel: u64) -> PluginConfig {
    let mut c = PluginConfig::new(path, sha);
    c.time_per_call = Duration::from_millis(200);
    c.fuel_per_call = fuel;
    c.memory_limit_bytes = 4 << 20;
    c
}

#[test]
fn hostile_corpus_is_contained() {
    let host = PolicyHost::new(HostOptions::default()).expect("host");
    let dir = tempfile::tempdir().expect("tempdir");
    let (good_path, good_sha) = {
        let b = policy_component("", "", "", 1);
        let p = dir.path().join("good.wasm");
        std::fs::write(&p, &b).expect("write");
        (p, sha256_hex(&b))
    };
    let mut good = host
        .load(&cfg(&good_path, good_sha, 10_000_000))
        .expect("control loads");

    let mut rows = Vec::new();
    let mut failures = Vec::new();
    for (i, c) in corpus().into_iter().enumerate() {
        let path = dir.path().join(format!("hostile-{i}.wasm"));
        std::fs::write(&path, &c.bytes).expect("write");
        let sha = if c.wrong_pin {
            "ab".repeat(32)
        } else {
            sha256_hex(&c.bytes)
        };
        let (outcome, detail, ok) = match (host.load(&cfg(&path, sha, c.fuel)), &c.want) {
            (Err(e), Want::Refused(text)) => {
                let msg = e.to_string();
                let named = msg.contains(&path.display().to_string());
                (
                    "refused at load".to_string(),
                    msg.clone(),
                    msg.contains(text) && named,
                )
            }
            (Err(e), Want::FailSafe(..)) => ("refused at load".to_string(), e.to_string(), false),
            (Ok(_), Want::Refused(text)) => (
                "LOADED".to_string(),
                format!("expected refusal with `{text}`"),
                false,
            ),
            (Ok(mut p), Want::FailSafe(kinds, text)) => {
                let f0 = p.decide(&frame(0, Some(0.4), &[("port", 9, 5)]));
                let f1 = p.decide(&frame(1, Some(0.4), &[("port", 9, 5)]));
                let f2 = p.decide(&frame(2, Some(0.4), &[("port", 9, 5)]));
                let cause = f1.cause.as_ref().map(|c| c.to_string()).unwrap_or_default();
                let kind_ok = match &f1.cause {
                    Some(cause) => kinds.contains(&cause.kind()),
                    None => kinds.is_empty(),
                };
                let safe_ok = f1.fail_safe != kinds.is_empty()
                    && (!f1.fail_safe
                        || !f1.decision.deploy && f1.decision.reason.starts_with("fail-safe"));
                let ok = kind_ok
                    && safe_ok
                    && cause.contains(text)
                    // Whatever the plugin did, its cause is one short line.
                    && cause.len() <= MAX_CAUSE_BYTES + 100
                    && !cause.contains('\n')
                    && !f0.fail_safe
                    && !f2.fail_safe
                    && f2.decision.deploy
                    && f2.decision.reason == "ok";
                let what = if f1.fail_safe {
                    format!(
                        "fail-safe [{}] in {:.1} ms",
                        f1.cause.as_ref().map(FailureCause::kind).unwrap_or("?"),
                        f1.latency.as_secs_f64() * 1e3
                    )
                } else {
                    "decided".to_string()
                };
                (what, cause, ok)
            }
        };
        // Whatever happened, the host goes on deciding with a good plugin.
        let next = good.decide(&frame(7, Some(0.4), &[("port", 9, 5)]));
        let ok = ok && !next.fail_safe;
        if !ok {
            failures.push(format!("{}: {outcome}: {detail}", c.name));
        }
        rows.push((c.name, outcome, if ok { "ok" } else { "FAIL" }, detail));
    }
    println!("\nhostile corpus ({} plugins):", rows.len());
    println!(
        "{:<32} {:<28} {:<4} what the host says",
        "plugin", "outcome", "ok"
    );
    for (name, outcome, ok, detail) in &rows {
        let mut d = detail.replace(&dir.path().display().to_string(), "<tmp>");
        if d.len() > 150 {
            let mut cut = 150;
            while !d.is_char_boundary(cut) {
                cut -= 1;
            }
            d.truncate(cut);
            d.push_str("...");
        }
        println!("{name:<32} {outcome:<28} {ok:<4} {d}");
    }
    assert!(
        failures.is_empty(),
        "not contained:\n{}",
        failures.join("\n")
    );
}

#[test]
fn consecutive_failures_raise_the_alarm_and_recover() {
    let host = PolicyHost::new(HostOptions::default()).expect("host");
    let dir = tempfile::tempdir().expect("tempdir");
    // Traps on frame 1 only; we feed frame 1 three times, then frame 2.
    let b = policy_component("", "unreachable", "", 1);
    let path = dir.path().join("p.wasm");
    std::fs::write(&path, &b).expect("write");
    let mut c = cfg(&path, sha256_hex(&b), 10_000_000);
    c.max_consecutive_failures = 3;
    let mut p = host.load(&c).expect("loads");
    let f = frame(1, Some(0.4), &[("port", 1, 1), ("starboard", 1, 1)]);
    let o1 = p.decide(&f);
    let o2 = p.decide(&f);
    let o3 = p.decide(&f);
    assert!(o1.fail_safe && !o1.alarm && o1.consecutive_failures == 1);
    assert!(o2.fail_safe && !o2.alarm && o2.consecutive_failures == 2);
    assert!(
        o3.fail_safe && o3.alarm && o3.consecutive_failures == 3,
        "{o3:?}"
    );
    // The fail-safe answers every side, with no deploy.
    assert_eq!(o3.decision.sides.len(), 2);
    assert!(o3.decision.sides.iter().all(|s| !s.deploy));
    let o4 = p.decide(&frame(2, Some(0.4), &[("port", 1, 1)]));
    assert!(!o4.fail_safe && !o4.alarm && o4.consecutive_failures == 0);
    assert_eq!(p.stats().frames, 4);
    assert_eq!(p.stats().failures, 3);
    assert_eq!(p.stats().by_kind.get("trap"), Some(&3));
}

#[test]
fn bad_sha_pin_is_refused_clearly() {
    let host = PolicyHost::new(HostOptions::default()).expect("host");
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("p.wasm");
    std::fs::write(&path, policy_component("", "", "", 1)).expect("write");
    let e = host.load(&cfg(&path, "xyz".into(), 1)).unwrap_err();
    assert!(matches!(e, LoadError::BadSha256Pin { .. }), "{e}");
    let e = host
        .load(&cfg(&dir.path().join("missing.wasm"), "ab".repeat(32), 1))
        .unwrap_err();
    assert!(
        matches!(e, LoadError::Read { .. }) && e.to_string().contains("missing.wasm"),
        "{e}"
    );
}
