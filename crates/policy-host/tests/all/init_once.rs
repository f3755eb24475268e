//! `init` once per run: a pure plugin's `init` runs once at load and every frame's fresh
//! instance starts from the image it left. A plugin that counts in statics shows both
//! halves of the guarantee: the state `init` made is there on every frame, and nothing
//! a frame writes reaches the next. A plugin the pre-initializer cannot handle, and a
//! WASI plugin, keep running `init` per frame.

use crate::common;

use common::frame;
use common::wat_plugins::{
    Parts, WASI_RANDOM, WIT_V1, component, module_from, policy_module, world_importing,
};
use rgs_policy_host::{
    FailureCause, HostOptions, InitMode, Outcome, Plugin, PluginConfig, PolicyHost, sha256_hex,
};

/// Iterations of the fuel-burning loop in `init` and in `decide`: each costs about
/// 850 k fuel, so that either fits [`FUEL`] and both together do not.
const BURN: u32 = 100_000;
/// Fuel per call of these tests.
const FUEL: u64 = 1_500_000;

/// A loop of `n` iterations on the local `$k`.
fn burn(n: u32) -> String {
    format!(
        "(local.set $k (i32.const 0)) (loop $l (local.set $k (i32.add (local.get $k) (i32.const 1))) (br_if $l (i32.lt_u (local.get $k) (i32.const {n}))))"
    )
}

/// `init` counts its calls in a global and in a static in memory, keeps the length of
/// the settings text, and burns [`BURN`] iterations; `decide` counts its own calls the
/// same way, traps on frame 3 (after counting), burns as much, and reports all as the
/// reason `init=G/M g=G m=M s=S`.
fn init_counter() -> Vec<u8> {
    let init = format!(
        "(local $k i32)
         (global.set $inits (i32.add (global.get $inits) (i32.const 1)))
         (i32.store (i32.const 0x804) (i32.add (i32.load (i32.const 0x804)) (i32.const 1)))
         (i32.store (i32.const 0x808) (local.get 1))
         {}",
        burn(BURN)
    );
    let decide = format!(
        "(local $k i32)
         (global.set $count (i32.add (global.get $count) (i32.const 1)))
         (i32.store (i32.const 0x800) (i32.add (i32.load (i32.const 0x800)) (i32.const 1)))
         (if (i64.eq (local.get 0) (i64.const 3)) (then unreachable))
         {}
         (i32.store8 (i32.const 0x605) (i32.add (i32.const 0x30) (global.get $inits)))
         (i32.store8 (i32.const 0x607) (i32.add (i32.const 0x30) (i32.load (i32.const 0x804))))
         (i32.store8 (i32.const 0x60b) (i32.add (i32.const 0x30) (global.get $count)))
         (i32.store8 (i32.const 0x60f) (i32.add (i32.const 0x30) (i32.load (i32.const 0x800))))
         (i32.store8 (i32.const 0x613) (i32.add (i32.const 0x30) (i32.load (i32.const 0x808))))
         (i32.store (i32.const 0x41c) (i32.const 0x600))
         (i32.store (i32.const 0x420) (i32.const 20))",
        burn(BURN)
    );
    component(
        &[WIT_V1],
        "plugin",
        &module_from(&Parts {
            name: "init-counter",
            version: "1.0.0",
            imports: "",
            funcs: r#"(global $inits (mut i32) (i32.const 0))
               (global $count (mut i32) (i32.const 0))
               (data (i32.const 0x800) "\00\00\00\00\00\00\00\00\00\00\00\00")
               (data (i32.const 0x600) "init=0/0 g=0 m=0 s=0")"#,
            init: &init,
            decide: &decide,
            pages: 1,
        }),
    )
}

struct Loaded {
    _dir: tempfile::TempDir,
    plugin: Plugin,
}

fn load(host: &PolicyHost, bytes: &[u8]) -> Loaded {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("p.wasm");
    std::fs::write(&path, bytes).expect("write");
    let mut cfg = PluginConfig::new(&path, sha256_hex(bytes));
    cfg.settings = serde_json::json!({"a": 1});
    cfg.fuel_per_call = FUEL;
    cfg.time_per_call = std::time::Duration::from_secs(2);
    cfg.memory_limit_bytes = 8 << 20;
    let plugin = host.load(&cfg).expect("plugin loads");
    Loaded { _dir: dir, plugin }
}

fn decide(p: &mut Plugin, i: u64) -> Outcome {
    p.decide(&frame(i, Some(0.4), &[("port", 9, 5)]))
}

#[test]
fn init_runs_once_and_no_frame_sees_another() {
    let host = PolicyHost::new(HostOptions::default()).expect("host");
    let mut l = load(&host, &init_counter());
    assert_eq!(l.plugin.init_mode(), &InitMode::Once);
    for i in 0..6 {
        let o = decide(&mut l.plugin, i);
        if i == 3 {
            // It counted, then trapped: the next frame does not see that count either.
            assert!(matches!(o.cause, Some(FailureCause::Trap(_))), "{o:?}");
            continue;
        }
        assert!(!o.fail_safe, "frame {i}: {:?}", o.cause);
        // init ran once, its state (both counters, and the length of the settings
        // `{"a":1}` it kept) is in every frame's image; what decide counted before is gone.
        assert_eq!(o.decision.reason, "init=1/1 g=1 m=1 s=7", "frame {i}");
    }
}

#[test]
fn init_no_longer_counts_against_the_frame_budget() {
    // init and decide each fit the fuel budget, both together do not: with init per
    // frame (the old behaviour, still selectable) every frame runs out of fuel, with
    // the snapshot every frame decides.
    let init_counter = init_counter();
    let per_frame = PolicyHost::new(HostOptions {
        init_once: false,
        ..HostOptions::default()
    })
    .expect("host");
    let mut l = load(&per_frame, &init_counter);
    assert!(matches!(l.plugin.init_mode(), InitMode::EveryFrame { .. }));
    let o = decide(&mut l.plugin, 0);
    assert!(
        matches!(o.cause, Some(FailureCause::FuelExhausted { .. })),
        "{o:?}"
    );

    let once = PolicyHost::new(HostOptions::default()).expect("host");
    let mut l = load(&once, &init_counter);
    for i in 0..3 {
        let o = decide(&mut l.plugin, i);
        assert!(!o.fail_safe, "frame {i}: {:?}", o.cause);
    }
}

#[test]
fn plugins_that_cannot_be_snapshotted_run_init_per_frame() {
    let host = PolicyHost::new(HostOptions::default()).expect("host");
    // `data.drop` is beyond the pre-initializer (it cannot know which segments were
    // dropped), and so is a v128 global; a WASI plugin is never snapshotted.
    let data_drop = component(
        &[WIT_V1],
        "plugin",
        &policy_module(
            "",
            r#"(data $p "xyz") (func $unused (data.drop $p))"#,
            "",
            1,
        ),
    );
    let v128 = component(
        &[WIT_V1],
        "plugin",
        &policy_module(
            "",
            "(global $v (mut v128) (v128.const i64x2 0 0)) (func $unused (global.set $v (v128.const i64x2 1 1)))",
            "",
            1,
        ),
    );
    let wasi = component(
        &[WASI_RANDOM, &world_importing(&["wasi:random/random@0.2.0"])],
        "plugin",
        &policy_module(
            r#"(import "wasi:random/random@0.2.0" "get-random-bytes" (func $rand (param i64 i32)))"#,
            "",
            "(call $rand (i64.const 16) (i32.const 0x900))",
            1,
        ),
    );
    for (name, bytes, why) in [
        ("data.drop", data_drop, "data.drop"),
        ("v128 global", v128, "pre-initializer"),
        ("WASI", wasi, "imports WASI"),
    ] {
        let mut l = load(&host, &bytes);
        println!("{name}: init {}", l.plugin.init_mode().describe());
        match l.plugin.init_mode() {
            InitMode::EveryFrame { why: w } => assert!(w.contains(why), "{name}: {w}"),
            InitMode::Once => panic!("{name}: snapshotted"),
        }
        for i in 0..2 {
            let o = decide(&mut l.plugin, i);
            assert!(!o.fail_safe, "{name}, frame {i}: {:?}", o.cause);
            assert_eq!(o.decision.reason, "ok");
        }
    }
}
