//! The plugin sandbox holds inside `rgs run`, the command that actuates: hostile policy
//! plugins (hand-written WAT, componentized with the real encoder) run under the shipped
//! patch-threshold profile with the real model on frames from the demo generator, and
//! every frame's record shows the bound held: a spinner is cut off by the wall-clock
//! budget, a plugin asking `wasi:random` for 64 MiB is refused at once, a 100 MB `Err`
//! gives small records and no forged log line, and statics never carry over a frame.

use crate::common;
#[path = "../../crates/policy-host/tests/common/wat_plugins.rs"]
pub(crate) mod wat_plugins;

use common::{repo_root, rgs};
use std::path::PathBuf;
use std::process::Output;

/// The wall-clock budget of one call in these profiles (`decision.limits.time_per_call_ms`):
/// 100 ms, so that a loaded 2-core CI machine still schedules the epoch ticker well inside
/// twice the budget, and short against seconds of spinning or 227 ms of random bytes.
const TIME_PER_CALL_MS: u64 = 100;

/// Frames of each run.
const FRAMES: usize = 4;

/// Replaces the one occurrence of `from` in `text` (the test breaks loudly if the shipped
/// profile no longer has it).
fn replace_once(text: &str, from: &str, to: &str) -> String {
    assert_eq!(
        text.matches(from).count(),
        1,
        "profiles/patch-threshold.yaml should contain `{from}` once"
    );
    text.replace(from, to)
}

struct Run {
    _dir: tempfile::TempDir,
    /// Each line of `decisions.jsonl` as written.
    lines: Vec<String>,
    stderr: String,
    /// `rgs run`'s exit code.
    code: Option<i32>,
}

impl Run {
    fn records(&self) -> Vec<serde_json::Value> {
        self.lines
            .iter()
            .map(|l| serde_json::from_str(l).expect("a record is JSON"))
            .collect()
    }
}

/// Runs `rgs run` on patch-threshold's profile with `plugin` as the policy and the
/// given `memory_mib`, `time_per_call_ms` and `fuel`.
fn run_with_plugin(plugin: &[u8], memory_mib: u32, time_per_call_ms: u64, fuel: u64) -> Run {
    let run = run_with_plugin_and_alarm(plugin, memory_mib, time_per_call_ms, fuel, 5);
    assert_eq!(
        run.code,
        Some(0),
        "rgs run ran to its end without an alarm: {:.4000}",
        run.stderr
    );
    run
}

/// [`run_with_plugin`], the alarm after `max_failures` failures in a row; any exit code but 2
/// (could not run) is returned.
fn run_with_plugin_and_alarm(
    plugin: &[u8],
    memory_mib: u32,
    time_per_call_ms: u64,
    fuel: u64,
    max_failures: u32,
) -> Run {
    let dir = tempfile::tempdir().expect("tempdir");
    let frames = dir.path().join("frames");
    common::demo_frames(&frames, FRAMES, 7);
    let wasm = dir.path().join("plugin.wasm");
    std::fs::write(&wasm, plugin).expect("write plugin");
    let root = repo_root();
    let shipped = std::fs::read_to_string(root.join("profiles/patch-threshold.yaml"))
        .expect("profiles/patch-threshold.yaml");
    let mut p = replace_once(
        &shipped,
        "path: ../models/",
        &format!("path: {}/models/", root.display()),
    );
    p = replace_once(
        &p,
        "engine_cache_dir: ../.cache/tensorrt",
        &format!(
            "engine_cache_dir: \"{}\"",
            dir.path().join("trt-cache").display()
        ),
    );
    p = replace_once(
        &p,
        "source: { folder: ../demo/frames/down }",
        &format!("source: {{ folder: \"{}\" }}", frames.display()),
    );
    p = replace_once(
        &p,
        "path: ../plugins/dist/patch-threshold.wasm",
        &format!("path: \"{}\"", wasm.display()),
    );
    let pin = p
        .lines()
        .skip_while(|l| !l.trim_start().starts_with("policy:"))
        .find(|l| l.trim_start().starts_with("sha256:"))
        .expect("the policy's sha256 line")
        .to_string();
    let indent = &pin[..pin.len() - pin.trim_start().len()];
    p = replace_once(
        &p,
        &pin,
        &format!(
            "{indent}sha256: \"{}\"",
            rgs_policy_host::sha256_hex(plugin)
        ),
    );
    p = replace_once(
        &p,
        "limits: { memory_mib: 16, time_per_call_ms: 20, fuel: 50000000 }",
        &format!(
            "limits: {{ memory_mib: {memory_mib}, time_per_call_ms: {time_per_call_ms}, fuel: {fuel} }}"
        ),
    );
    p = replace_once(
        &p,
        "max_consecutive_failures: 5",
        &format!("max_consecutive_failures: {max_failures}"),
    );
    let profile = dir.path().join("profile.yaml");
    std::fs::write(&profile, &p).expect("write profile");

    let v = rgs()
        .arg("validate")
        .arg(&profile)
        .output()
        .expect("rgs validate runs");
    assert!(
        v.status.success(),
        "the test profile does not validate:\n{}{}",
        String::from_utf8_lossy(&v.stdout),
        String::from_utf8_lossy(&v.stderr)
    );

    let out_dir = dir.path().join("out");
    let out: Output = rgs()
        .arg("run")
        .arg("--profile")
        .arg(&profile)
        .arg("--out")
        .arg(&out_dir)
        .args(["--progress", "never"])
        .output()
        .expect("rgs run runs");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        matches!(out.status.code(), Some(0 | 1)),
        "rgs run could not run ({}): {:.4000}",
        out.status,
        stderr
    );
    let log: PathBuf = out_dir.join("decisions.jsonl");
    let text = std::fs::read_to_string(&log).unwrap_or_else(|e| panic!("{}: {e}", log.display()));
    let lines: Vec<String> = text.lines().map(str::to_string).collect();
    assert_eq!(lines.len(), FRAMES, "one record per frame");
    Run {
        _dir: dir,
        lines,
        stderr,
        code: out.status.code(),
    }
}

/// Every record's decision is fail-safe with a cause of `kind`, ready within twice the
/// call budget; returns the latencies in µs.
fn each_frame_fails_safe_in_time(run: &Run, kind: &str) -> Vec<u64> {
    let mut latencies = Vec::new();
    for (i, r) in run.records().iter().enumerate() {
        let d = &r["decision"];
        let latency = d["latency_us"].as_u64().expect("latency_us");
        let cause = d["cause"].as_str().unwrap_or_default();
        assert_eq!(d["fail_safe"], true, "frame {i}: {d}");
        assert_eq!(d["deploy"], false, "frame {i}: {d}");
        assert!(
            cause.ends_with(&format!("({kind})")),
            "frame {i}: cause `{cause}`, wanted kind {kind}"
        );
        assert!(
            r["fail_safe_cause"]
                .as_str()
                .is_some_and(|c| c.contains(kind)),
            "frame {i}: {}",
            r["fail_safe_cause"]
        );
        assert!(
            latency <= 2 * TIME_PER_CALL_MS * 1000,
            "frame {i}: the decision took {latency} us against a budget of {TIME_PER_CALL_MS} ms ({cause})"
        );
        latencies.push(latency);
    }
    latencies
}

#[test]
fn a_spinning_plugin_is_cut_off_on_every_frame() {
    // 2e9 fuel: about 100 times the 20 ms budget of spinning; only the epoch deadline
    // can stop it in time.
    let run = run_with_plugin(&wat_plugins::spinner(), 16, TIME_PER_CALL_MS, 2_000_000_000);
    let lat = each_frame_fails_safe_in_time(&run, "timeout");
    println!("spinner under rgs run, latency per frame (us): {lat:?}");
}

#[test]
fn a_plugin_asking_for_64_mib_of_random_is_refused_on_every_frame() {
    // Memory enough to receive the bytes: only the size of the host call is at stake.
    let run = run_with_plugin(
        &wat_plugins::random_asker(64 << 20),
        128,
        TIME_PER_CALL_MS,
        2_000_000_000,
    );
    let lat = each_frame_fails_safe_in_time(&run, "host_limit");
    for r in run.records() {
        let cause = r["decision"]["cause"]
            .as_str()
            .unwrap_or_default()
            .to_string();
        assert!(
            cause.contains("get-random-bytes asked for 67108864 bytes"),
            "{cause}"
        );
    }
    println!("64 MiB random under rgs run, latency per frame (us): {lat:?}");
}

#[test]
fn a_100_mb_error_gives_small_records_and_no_forged_line() {
    let len = 100_000_000;
    // Memory for the string, and time to write it (the bound at stake is the text).
    let run = run_with_plugin(&wat_plugins::huge_error(len), 128, 1000, 2_000_000_000);
    let sizes: Vec<usize> = run.lines.iter().map(String::len).collect();
    for (i, r) in run.records().iter().enumerate() {
        assert!(sizes[i] < 64 << 10, "record {i} is {} bytes", sizes[i]);
        let cause = r["decision"]["cause"].as_str().unwrap_or_default();
        assert!(cause.ends_with("(decide_error)"), "frame {i}: {cause:.300}");
        assert!(cause.contains("bytes cut]"), "frame {i}: {cause:.300}");
        assert!(!cause.contains('\n'), "frame {i}: a newline in the cause");
    }
    let forged: Vec<&str> = run
        .stderr
        .lines()
        .filter(|l| l.starts_with(wat_plugins::FORGED_LINE) || l.starts_with('A'))
        .collect();
    assert!(
        forged.is_empty(),
        "{} lines of stderr come from the plugin, e.g. {:.200}",
        forged.len(),
        forged[0]
    );
    assert!(
        run.stderr.len() < 64 << 10,
        "stderr is {} bytes",
        run.stderr.len()
    );
    println!(
        "{len}-byte Err under rgs run: record sizes {sizes:?} bytes, stderr {} bytes",
        run.stderr.len()
    );
}

#[test]
fn a_static_counter_reads_the_same_on_every_frame() {
    let run = run_with_plugin(
        &wat_plugins::static_counter(),
        16,
        TIME_PER_CALL_MS,
        50_000_000,
    );
    for (i, r) in run.records().iter().enumerate() {
        let d = &r["decision"];
        assert_eq!(d["fail_safe"], false, "frame {i}: {d}");
        assert_eq!(d["reason"], "g=1 m=1", "frame {i}: {d}");
    }
}

#[test]
fn the_consecutive_failure_alarm_makes_rgs_run_exit_1_and_say_why_last() {
    // The spinner fails every frame; the alarm is raised after 2 in a row.
    let run = run_with_plugin_and_alarm(
        &wat_plugins::spinner(),
        16,
        TIME_PER_CALL_MS,
        2_000_000_000,
        2,
    );
    each_frame_fails_safe_in_time(&run, "timeout");
    assert_eq!(run.code, Some(1), "{:.4000}", run.stderr);
    let last = run.stderr.lines().last().unwrap_or_default();
    assert!(
        last.contains("exit 1") && last.contains("max_consecutive_failures"),
        "the last line says why: {last}"
    );
}
