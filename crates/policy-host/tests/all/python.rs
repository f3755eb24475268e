//! Python policy plugins (componentize-py) in the same host: the example of
//! `plugins/examples/coral-guard-py` (built by `cargo xtask setup`) passes its cases,
//! a nosy Python plugin gets nothing from the deny-all WASI context (no files, no
//! network, no environment, a fixed clock and seeded randomness), and a researcher's
//! mistakes are said in Python's terms, not as a trap inside componentize-py.
//!
//! Without componentize-py or the built example these tests skip with a visible message
//! (the workspace's one skip rule, `tests/common/skip.rs`); under `RGS_REQUIRE_DATA=1`
//! (`.ci/run`) that is a failure.

use crate::common;

use common::skip::skip;
use common::{frame, workspace_root};
use rgs_policy_host::cases::{CasesFile, run};
use rgs_policy_host::{
    HostOptions, InitMode, Outcome, PluginConfig, PolicyHost, Sandbox, sha256_hex,
};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

/// A host whose precompiled cache lives in the target folder: a Python component
/// (a whole CPython, ~18 MB) compiles once, later loads read the cache.
fn host() -> PolicyHost {
    PolicyHost::new(HostOptions {
        cache_dir: Some(PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("rgs-plugin-cache")),
        ..HostOptions::default()
    })
    .expect("host")
}

/// Limits that fit a Python runtime: its memory image alone is tens of MiB and
/// CPython's start-up per fresh instance takes fuel and time.
fn python_cfg(path: &Path, bytes: &[u8]) -> PluginConfig {
    let mut cfg = PluginConfig::new(path, sha256_hex(bytes));
    cfg.memory_limit_bytes = 128 << 20;
    cfg.time_per_call = Duration::from_secs(5);
    cfg.fuel_per_call = 20_000_000_000;
    cfg
}

fn componentize_py() -> Option<PathBuf> {
    let mut cands = Vec::new();
    if let Some(py) = std::env::var_os("RGS_PYTHON")
        && let Some(bin) = Path::new(&py).parent()
    {
        cands.push(bin.join("componentize-py"));
    }
    cands.push(workspace_root().join(".venv/bin/componentize-py"));
    cands.into_iter().find(|p| p.is_file())
}

/// Builds `tests/python/<name>/app.py` into a component (once per source change).
fn build_fixture(name: &str) -> Option<(PathBuf, Vec<u8>)> {
    let Some(cpy) = componentize_py() else {
        skip("componentize-py not found (cargo xtask setup installs it into .venv)");
        return None;
    };
    let src = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/python")
        .join(name);
    let app = std::fs::read(src.join("app.py")).expect("fixture app.py");
    let out_dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("python-fixtures");
    std::fs::create_dir_all(&out_dir).expect("fixture dir");
    let key = &sha256_hex(&app)[..16];
    let wasm = out_dir.join(format!("{name}-{key}.wasm"));
    if !wasm.exists() {
        let tmp = out_dir.join(format!("{name}-{key}.wasm.tmp{}", std::process::id()));
        let wit = workspace_root().join("plugins/wit/v1.0.0");
        let status = Command::new(&cpy)
            .arg("-d")
            .arg(&wit)
            .args(["-w", "plugin", "componentize", "app", "-p"])
            .arg(&src)
            .arg("-o")
            .arg(&tmp)
            .status()
            .expect("componentize-py runs");
        assert!(status.success(), "componentize-py failed for {name}");
        std::fs::rename(&tmp, &wasm).expect("rename fixture");
    }
    let bytes = std::fs::read(&wasm).expect("read fixture");
    Some((wasm, bytes))
}

#[test]
fn python_example_loads_and_passes_its_cases() {
    let root = workspace_root();
    let path = root.join("target-plugins/examples/coral-guard-py.wasm");
    if !path.exists() {
        skip(format!(
            "{} is not built (cargo xtask setup builds it)",
            path.display()
        ));
        return;
    }
    let bytes = std::fs::read(&path).expect("read example");
    let host = host();
    let cfg = python_cfg(&path, &bytes);
    let mut p = host.load(&cfg).expect("the Python example loads");
    assert_eq!(p.sandbox(), Sandbox::DenyAllWasi);
    // A WASI plugin is not snapshotted: its `init` runs in every frame's instance.
    assert!(
        matches!(p.init_mode(), InitMode::EveryFrame { why } if why.contains("WASI")),
        "{:?}",
        p.init_mode()
    );
    assert_eq!(p.metadata().name, "coral-guard-py");
    assert_eq!(p.wit_version(), "1.0.0");
    assert!(p.metadata().needs_alpha);
    let schema: serde_json::Value =
        serde_json::from_str(&p.metadata().settings_schema).expect("schema is JSON");
    assert_eq!(schema["properties"]["max_coral"]["default"], 0.25);

    // 12 deploy, 2 coral of 28: paper ratio 12/16 = 0.75 > 0.4, coverage 7 %.
    let o = p.decide(&frame(0, Some(0.4), &[("port", 12, 2)]));
    assert!(!o.fail_safe, "{:?}", o.cause);
    assert!(o.decision.deploy && (o.decision.score - 0.75).abs() < 1e-6);
    assert!(
        o.decision.reason.starts_with("deploy: ratio 0.75"),
        "{}",
        o.decision.reason
    );
    println!(
        "coral-guard-py: one frame (fresh instance + init + decide) in {:.1} ms",
        o.latency.as_secs_f64() * 1e3
    );

    let cases = CasesFile::load(&root.join("plugins/examples/coral-guard-py/cases.yaml"))
        .expect("cases file loads");
    let report = run(&host, &path, &cases, &cfg).expect("cases run");
    println!("{}", report.table());
    assert!(report.all_passed(), "coral-guard-py cases failed");

    // Bad settings are refused at load by the host, against the schema the plugin declares.
    let mut bad = cfg.clone();
    bad.settings = serde_json::json!({"max_coral": 3, "ratio": "median"});
    let e = host.load(&bad).unwrap_err().to_string();
    assert!(
        e.contains("/max_coral: 3 is greater than the maximum of 1") && e.contains("/ratio"),
        "{e}"
    );
}

#[test]
fn python_plugin_gets_nothing_from_the_deny_all_wasi_context() {
    let Some((path, bytes)) = build_fixture("nosy") else {
        return;
    };
    let host = host();
    let decide_frames = |what: &str| -> (Outcome, Outcome, Outcome) {
        let mut cfg = python_cfg(&path, &bytes);
        cfg.settings = serde_json::json!({ "try": what });
        if what == "spin" {
            cfg.time_per_call = Duration::from_millis(500);
        }
        if what == "hog" {
            cfg.memory_limit_bytes = 96 << 20;
        }
        let mut p = host.load(&cfg).expect("nosy loads");
        assert_eq!(p.sandbox(), Sandbox::DenyAllWasi);
        let f = |i| frame(i, Some(0.4), &[("port", 9, 5)]);
        (p.decide(&f(0)), p.decide(&f(1)), p.decide(&f(2)))
    };

    // (what it tries, expected: Ok(reason contains) or Err(fail-safe kind, cause contains))
    type Want = Result<&'static str, (&'static str, &'static str)>;
    let cases: &[(&str, Want)] = &[
        ("read-file", Err(("decide_error", "no file readable"))),
        ("list-dir", Err(("decide_error", "cannot list /"))),
        ("write-file", Err(("decide_error", "cannot write"))),
        ("socket", Err(("decide_error", "cannot connect"))),
        ("env", Ok("env has 0 variables")),
        ("clock-random", Ok("time 0.000 monotonic 0 random")),
        ("spin", Err(("timeout", "time budget of 500ms"))),
        ("hog", Err(("memory", "memory refused"))),
        (
            "raise",
            Err((
                "python",
                "`decide` raised ValueError: a bug in the researcher's code at app.py:",
            )),
        ),
    ];
    let mut rows = Vec::new();
    let mut failures = Vec::new();
    let mut clock_reason = String::new();
    for (what, want) in cases {
        let (f0, f1, f2) = decide_frames(what);
        let recovered = !f0.fail_safe && !f2.fail_safe && f2.decision.reason == "ok";
        let (outcome, detail, ok) = match (want, &f1.cause) {
            (Ok(text), None) => (
                "decided".to_string(),
                f1.decision.reason.clone(),
                f1.decision.reason.contains(text),
            ),
            (Err((kind, text)), Some(cause)) => (
                format!("fail-safe [{}]", cause.kind()),
                cause.to_string(),
                cause.kind() == *kind
                    && cause.to_string().contains(text)
                    && f1.fail_safe
                    && !f1.decision.deploy,
            ),
            (_, cause) => (
                "UNEXPECTED".to_string(),
                format!("{cause:?} / {}", f1.decision.reason),
                false,
            ),
        };
        if *what == "clock-random" {
            clock_reason = f1.decision.reason.clone();
        }
        let ok = ok && recovered;
        if !ok {
            failures.push(format!("{what}: {outcome}: {detail}"));
        }
        rows.push((*what, outcome, if ok { "ok" } else { "FAIL" }, detail));
    }
    println!("\nnosy Python plugin in the deny-all WASI context:");
    println!(
        "{:<14} {:<22} {:<4} what the host says",
        "tries", "outcome", "ok"
    );
    for (what, outcome, ok, detail) in &rows {
        let mut d = detail.replace('\n', " | ");
        if d.len() > 160 {
            let mut cut = 160;
            while !d.is_char_boundary(cut) {
                cut -= 1;
            }
            d.truncate(cut);
            d.push_str("...");
        }
        println!("{what:<14} {outcome:<22} {ok:<4} {d}");
    }
    assert!(
        failures.is_empty(),
        "not contained:\n{}",
        failures.join("\n")
    );
    assert!(
        !Path::new("/tmp/rgs-nosy-was-here").exists(),
        "the plugin wrote a host file"
    );

    // Seeded randomness: the same frame gets the same bytes in a fresh instance and in
    // a fresh load; another seed gives other bytes.
    let (_, again, _) = decide_frames("clock-random");
    assert_eq!(
        again.decision.reason, clock_reason,
        "randomness is not seeded"
    );
    let mut cfg = python_cfg(&path, &bytes);
    cfg.settings = serde_json::json!({"try": "clock-random"});
    let mut p = host.load(&cfg).expect("loads");
    let other = frame(1, Some(0.4), &[("port", 9, 5)]);
    let same = p.decide(&other);
    assert_eq!(same.decision.reason, clock_reason);
    cfg.random_seed = 7;
    let mut p7 = host.load(&cfg).expect("loads");
    let seeded = p7.decide(&other);
    assert_ne!(seeded.decision.reason, clock_reason, "the seed is not used");
}

/// The line of `tests/python/<fixture>/app.py` holding `text` (1-based).
fn line_of(fixture: &str, text: &str) -> usize {
    let src = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("tests/python")
            .join(fixture)
            .join("app.py"),
    )
    .expect("fixture app.py");
    src.lines()
        .position(|l| l.contains(text))
        .map(|i| i + 1)
        .unwrap_or_else(|| panic!("{fixture}/app.py has no `{text}`"))
}

#[test]
fn a_python_plugins_mistakes_are_said_in_its_own_terms() {
    let Some((path, bytes)) = build_fixture("broken") else {
        return;
    };
    let host = host();
    let ratio = line_of("broken", "return deploy / others");
    let decide = line_of("broken", "score=ratio(1, 0)");
    let init = line_of("broken", "print(limits[\"max_coral\"])");
    let no_line = "componentize-py converts the value after `decide` has returned, so no line of the plugin's code is known: look at what `decide` returns)";
    let cases: Vec<(&str, String)> = vec![
        (
            "dict",
            format!(
                "`decide` returned dict, expected Decision (it has no attribute `reason`; {no_line}"
            ),
        ),
        (
            "none-returned",
            "`decide` returned None, expected Decision (it has no attribute `reason`".to_string(),
        ),
        (
            "score-text",
            "`decide` returned a value that does not convert to Decision: TypeError: must be real number, not str".to_string(),
        ),
        (
            "side-dict",
            "`decide` returned dict in `sides`, expected SideDecision".to_string(),
        ),
        (
            "zero-division",
            format!(
                "`decide` raised ZeroDivisionError: division by zero at app.py:{ratio} in ratio; traceback (most recent call last): app.py:{decide} in decide > app.py:{ratio} in ratio"
            ),
        ),
    ];
    for (bug, want) in &cases {
        let mut cfg = python_cfg(&path, &bytes);
        cfg.settings = serde_json::json!({ "bug": bug });
        let mut p = host.load(&cfg).expect("broken loads");
        let o = p.decide(&frame(0, Some(0.4), &[("port", 9, 5)]));
        let cause = o.cause.as_ref().expect("a fail-safe decision");
        let text = cause.to_string();
        println!("{bug}: [{}] {text}", cause.kind());
        assert!(o.fail_safe && !o.decision.deploy, "{bug}");
        assert_eq!(cause.kind(), "python", "{bug}: {text}");
        assert!(
            text.starts_with(want.as_str()),
            "{bug}:\n{text}\nwanted\n{want}"
        );
        // componentize-py's own panic is not the message
        assert!(
            !text.contains("panicked") && !text.contains("runtime/src/lib.rs"),
            "{bug}: {text}"
        );
        assert!(text.len() <= rgs_policy_host::MAX_CAUSE_BYTES, "{bug}");
        assert!(
            o.decision
                .reason
                .starts_with("fail-safe (no deploy): `decide` "),
            "{bug}: {}",
            o.decision.reason
        );
    }
    // a mistake in `init` refuses the load, naming the line
    let mut cfg = python_cfg(&path, &bytes);
    cfg.settings = serde_json::json!({ "bug": "init-raises" });
    let e = host.load(&cfg).unwrap_err().to_string();
    println!("init-raises: {e}");
    assert!(
        e.contains(&format!(
            "`init` refused the settings/assets: `init` raised KeyError: 'max_coral' at app.py:{init} in init"
        )),
        "{e}"
    );
    // and the plugin without a mistake decides
    cfg.settings = serde_json::json!({ "bug": "none" });
    let mut p = host.load(&cfg).expect("loads");
    let o = p.decide(&frame(0, Some(0.4), &[("port", 9, 5)]));
    assert!(!o.fail_safe && o.decision.reason == "ok", "{:?}", o.cause);
}
