//! `rgs run` and `rgs replay` end to end, with real parts: ONNX Runtime running a model made
//! by the project's own generator, the built-in WebAssembly policies, frames made by the
//! demo generator (and the real Moorea photos when `../shared/data` is there), a real
//! kill -9, loopback UDP, a ROS 2 bag, GeoJSON checked by an independent validator and the
//! report rendered in headless Chromium.

use crate::common;

use common::fixtures::*;
use common::skip::skip;
use common::{moorea_images, python, repo_root, rgs};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn run_survey(profile: &Path, extra: &[&str]) -> std::process::Output {
    let mut cmd = rgs();
    cmd.arg("run")
        .arg("--profile")
        .arg(profile)
        .args(extra)
        .arg("--progress")
        .arg("never");
    let out = cmd.output().expect("rgs run");
    assert!(
        out.status.success(),
        "rgs run failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn records(log: &Path) -> Vec<rgs_log::DecisionRecord> {
    rgs_log::read_log(log).expect("log reads").records
}

/// Validates every log line against the committed JSON Schema with Python's `jsonschema`
/// (installed with check-jsonschema), an implementation independent of ours.
fn check_log_schema(log: &Path) {
    let schema = repo_root().join("schemas").join("decision-log.schema.json");
    let code = r#"
import json, sys, jsonschema
s = json.load(open(sys.argv[1]))
v = jsonschema.Draft202012Validator(s)
n = 0
for line in open(sys.argv[2]):
    errs = list(v.iter_errors(json.loads(line)))
    assert not errs, errs[0].message
    n += 1
print(n)
"#;
    let out = Command::new(python())
        .args(["-c", code])
        .arg(&schema)
        .arg(log)
        .output()
        .expect("python");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn end_to_end_on_project_made_frames() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let frames = tmp.path().join("frames");
    make_frames(&frames, 8);
    let model = make_model(tmp.path(), "tiny");
    let out = tmp.path().join("out");
    let triggers = tmp.path().join("triggers.jsonl");
    let profile = write_profile(
        tmp.path(),
        &Setup {
            trigger: format!("{{ file: \"{}\" }}", triggers.display()),
            extra_decision: format!(
                "  shadow:\n    - {{ name: threshold-half, policy: {{ path: \"{}\", sha256: \"{}\" }}, alpha: 0.5 }}",
                plugin_path("patch-threshold").display(),
                sha256(&plugin_path("patch-threshold"))
            ),
            ..Setup::new(model, one_camera(&frames), out.clone())
        },
    );
    let run = run_survey(&profile, &[]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("8 frame sets decided"), "{stderr}");
    let recs = records(&out.join("decisions.jsonl"));
    assert_eq!(
        recs.iter().map(|r| r.seq).collect::<Vec<_>>(),
        (0..8).collect::<Vec<_>>()
    );
    for r in &recs {
        assert_eq!(
            r.provider.as_deref(),
            Some("cpu"),
            "TensorRT and CUDA fall back to CPU here"
        );
        let a = r.analysis.as_ref().expect("analysed");
        assert_eq!(a.cameras[0].probs.len(), 28 * 3);
        assert!(
            r.gps.is_some() && r.timestamp_ms.is_some(),
            "EXIF GPS and time read"
        );
        assert_eq!(r.shadow.len(), 1, "the shadow policy decided too");
        assert_eq!(r.shadow[0].policy, "threshold-half");
        assert_eq!(r.actuation.len(), 1);
        assert!(r.latency_ms.inference > 0.0 && r.latency_ms.total >= r.latency_ms.inference);
        assert_eq!(r.hashes.plugin, sha256(&plugin_path("patch-threshold")));
    }
    check_log_schema(&out.join("decisions.jsonl"));
    // Every trigger sent is in the sink, and the dispenser never drops closer than 1 m
    // (frames are 0.5 m apart) nor more than its 5 devices.
    let drops: usize = recs
        .iter()
        .map(|r| r.actuation.iter().filter(|a| a.triggered).count())
        .sum();
    let sent = std::fs::read_to_string(&triggers).unwrap_or_default();
    assert!(
        drops > 0,
        "alpha 0 on these frames drops: a run without drops proves nothing"
    );
    assert_eq!(sent.lines().count(), drops);
    assert!(drops <= 5);
    for w in recs.windows(2) {
        assert!(
            !(w[0].actuation[0].triggered && w[1].actuation[0].triggered),
            "spacing kept"
        );
    }
    let overlays = std::fs::read_dir(out.join("overlays"))
        .expect("overlays")
        .count();
    assert_eq!(overlays, 8);
    // GeoJSON checked by the `geojson` package.
    let code = r#"
import geojson, sys
g = geojson.load(open(sys.argv[1]))
assert g.is_valid, g.errors()
pts = [f for f in g["features"] if f["geometry"]["type"] == "Point"]
print(len(pts))
"#;
    let out_g = Command::new(python())
        .args(["-c", code])
        .arg(out.join("track.geojson"))
        .output()
        .expect("python");
    assert!(
        out_g.status.success(),
        "{}",
        String::from_utf8_lossy(&out_g.stderr)
    );
    assert_eq!(String::from_utf8_lossy(&out_g.stdout).trim(), "8");
    render_report_in_chromium(&out.join("report.html"), 8);
}

fn render_report_in_chromium(report: &Path, rows: usize) {
    let Some(chromium) = common::cdp::chromium_binary() else {
        skip("report rendering: chromium is not installed (cargo xtask setup installs it)");
        return;
    };
    let profile_dir = tempfile::tempdir().expect("tempdir");
    let out = Command::new(chromium)
        .args(common::cdp::HEADLESS)
        .args([
            "--enable-logging=stderr",
            "--v=0",
            "--virtual-time-budget=2000",
        ])
        .arg(format!("--user-data-dir={}", profile_dir.path().display()))
        .arg("--dump-dom")
        .arg(format!(
            "file://{}",
            report.canonicalize().expect("report exists").display()
        ))
        .stdin(Stdio::null())
        .output()
        .expect("chromium runs");
    let dom = String::from_utf8_lossy(&out.stdout);
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(
        dom.contains(&format!("data-rgs-rendered=\"{rows}\"")),
        "the report's script ran and rendered {rows} rows:\n{log}"
    );
    assert_eq!(
        dom.matches("<tr><td").count() - 8,
        rows,
        "summary (8) + one row per frame set"
    );
    for bad in ["Uncaught", "SyntaxError", "TypeError", "ReferenceError"] {
        assert!(!log.contains(bad), "console error in the report: {log}");
    }
}

#[test]
fn kill_9_mid_run_leaves_a_valid_log_and_resume_finishes_it() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let frames = tmp.path().join("frames");
    make_frames(&frames, 12);
    let model = make_model(tmp.path(), "tiny");
    let out = tmp.path().join("out");
    let profile = write_profile(
        tmp.path(),
        &Setup {
            alpha: 0.2,
            trigger: format!("{{ file: \"{}\" }}", tmp.path().join("t.jsonl").display()),
            ..Setup::new(model, one_camera(&frames), out.clone())
        },
    );
    let log = out.join("decisions.jsonl");
    let mut child = rgs()
        .arg("run")
        .arg("--profile")
        .arg(&profile)
        .args(["--progress", "never", "--throttle-ms", "300"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn");
    let started = Instant::now();
    loop {
        let n = std::fs::read_to_string(&log)
            .map(|t| t.lines().count())
            .unwrap_or(0);
        if n >= 3 {
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "the run never wrote 3 records"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().expect("SIGKILL");
    let status = child.wait().expect("wait");
    assert!(!status.success(), "killed, not finished");
    let before = rgs_log::read_log(&log).expect("every complete line is a valid record");
    let n = before.records.len();
    assert!((3..12).contains(&n), "killed mid-run: {n} records");
    println!(
        "killed after {n} records (torn tail: {} bytes)",
        before.torn_tail_bytes
    );
    // Also cut the last write in half, as a power cut would.
    let last = serde_json::to_string(&before.records[n - 1]).expect("json");
    std::fs::OpenOptions::new()
        .append(true)
        .open(&log)
        .and_then(|mut f| std::io::Write::write_all(&mut f, &last.as_bytes()[..last.len() / 2]))
        .expect("tear");

    // Without --resume the run refuses to overwrite the log.
    let refused = rgs()
        .arg("run")
        .arg("--profile")
        .arg(&profile)
        .args(["--progress", "never"])
        .output()
        .expect("run");
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--resume"));

    let resumed = run_survey(&profile, &["--resume"]);
    let stderr = String::from_utf8_lossy(&resumed.stderr);
    assert!(stderr.contains(&format!("({n} resumed)")), "{stderr}");
    let after = records(&log);
    assert_eq!(
        after.iter().map(|r| r.seq).collect::<Vec<_>>(),
        (0..12).collect::<Vec<_>>()
    );
    assert_eq!(
        &after[..n],
        &before.records[..],
        "records before the kill are untouched"
    );
    check_log_schema(&log);
}

#[test]
fn replay_reproduces_every_decision_bit_for_bit_and_redecides_with_another_alpha() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let frames = tmp.path().join("frames");
    make_frames(&frames, 6);
    let model = make_model(tmp.path(), "tiny");
    let out = tmp.path().join("out");
    let setup = Setup {
        alpha: 0.05,
        ..Setup::new(model, one_camera(&frames), out.clone())
    };
    let profile = write_profile(tmp.path(), &setup);
    run_survey(&profile, &[]);
    let log = out.join("decisions.jsonl");
    let same = rgs()
        .arg("replay")
        .arg(&log)
        .arg("--profile")
        .arg(&profile)
        .arg("--json")
        .output()
        .expect("replay");
    assert!(
        same.status.success(),
        "{}",
        String::from_utf8_lossy(&same.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&same.stdout).expect("json");
    assert_eq!(v["records"], 6);
    assert_eq!(v["redecided"], 6);
    assert_eq!(
        v["not_identical"], 0,
        "same profile, same decisions, bit for bit: {v}"
    );
    assert!(
        v["deploys_recorded"].as_u64() > Some(0),
        "the recorded decisions include deploys (frames of ratio 2/26 > 0.05): {v}"
    );

    let other_dir = tempfile::tempdir().expect("tempdir");
    let everything = write_profile(
        other_dir.path(),
        &Setup {
            alpha: 0.0,
            out: other_dir.path().join("o"),
            ..setup
        },
    );
    let re = rgs()
        .arg("replay")
        .arg(&log)
        .arg("--profile")
        .arg(&everything)
        .arg("--json")
        .arg("--out")
        .arg(other_dir.path().join("redecided.jsonl"))
        .output()
        .expect("replay");
    assert!(
        re.status.success(),
        "{}",
        String::from_utf8_lossy(&re.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&re.stdout).expect("json");
    assert!(
        v["deploys_replayed"].as_u64() > v["deploys_recorded"].as_u64(),
        "alpha 0 deploys on the frames of ratio 1/27 too, alpha 0.05 does not: {v}"
    );
    assert!(
        v["deploy_changed"].as_u64() > Some(0),
        "another alpha changes at least one decision: {v}"
    );
    assert_eq!(records(&other_dir.path().join("redecided.jsonl")).len(), 6);
}

#[test]
fn two_cameras_per_side_with_a_missing_camera_and_udp_triggers() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let port = tmp.path().join("port");
    let stbd = tmp.path().join("starboard");
    make_frames(&port, 6);
    make_frames(&stbd, 6);
    // The starboard camera missed two frames.
    std::fs::remove_file(stbd.join("frame-0002.jpg")).expect("rm");
    std::fs::remove_file(stbd.join("frame-0004.jpg")).expect("rm");
    let model = make_model(tmp.path(), "tiny");
    let rx = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    rx.set_read_timeout(Some(Duration::from_millis(500)))
        .expect("timeout");
    let out = tmp.path().join("out");
    let profile = write_profile(
        tmp.path(),
        &Setup {
            fusion: "{ per-side: [port, starboard] }",
            trigger: format!("{{ udp: \"{}\" }}", rx.local_addr().expect("addr")),
            ..Setup::new(model, two_cameras(&port, &stbd), out.clone())
        },
    );
    run_survey(&profile, &[]);
    let recs = records(&out.join("decisions.jsonl"));
    assert_eq!(recs.len(), 6);
    let missing: Vec<u64> = recs
        .iter()
        .filter(|r| !r.missing_cameras.is_empty())
        .map(|r| r.seq)
        .collect();
    assert_eq!(
        missing,
        vec![2, 4],
        "frame sets 2 and 4 lack the starboard frame"
    );
    for r in &recs {
        let names: Vec<&str> = r.actuation.iter().map(|a| a.dispenser.as_str()).collect();
        assert_eq!(names, vec!["port", "starboard"], "one dispenser per side");
        if r.missing_cameras.contains(&"starboard".to_string()) {
            assert!(
                !r.actuation[1].triggered,
                "no drop on a side without a frame"
            );
            assert!(
                r.fail_safe_cause.is_none(),
                "decide-on-available: decided on the port camera"
            );
        }
    }
    let drops: usize = recs
        .iter()
        .map(|r| r.actuation.iter().filter(|a| a.triggered).count())
        .sum();
    assert!(
        drops > 0,
        "alpha 0 on these frames drops: a run without drops proves nothing"
    );
    let mut got = 0;
    let mut buf = [0u8; 1024];
    while let Ok(n) = rx.recv(&mut buf) {
        let v: serde_json::Value = serde_json::from_slice(&buf[..n]).expect("a JSON line");
        assert_eq!(v["type"], "drop");
        got += 1;
    }
    assert_eq!(got, drops, "every drop reached the UDP endpoint");
}

#[test]
fn a_ros2_bag_is_a_frame_source() {
    use std::collections::BTreeMap;
    let tmp = tempfile::tempdir().expect("tempdir");
    let frames = tmp.path().join("frames");
    make_frames(&frames, 4);
    let bag = tmp.path().join("survey.mcap");
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&bag).expect("create"));
        let mut w = mcap::Writer::new(f).expect("writer");
        let s = w
            .add_schema("sensor_msgs/msg/CompressedImage", "ros2msg", b"")
            .expect("schema");
        let c = w
            .add_channel(s, "/down/image/compressed", "cdr", &BTreeMap::new())
            .expect("channel");
        for i in 0..4u32 {
            let jpeg = std::fs::read(frames.join(format!("frame-{i:04}.jpg"))).expect("frame");
            let t = 1_764_579_600_000 + i64::from(i) * 500;
            let msg = rgs_sources::encode_compressed_image(t, "down", "jpeg", &jpeg);
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: c,
                    sequence: i,
                    log_time: t as u64 * 1_000_000,
                    publish_time: t as u64 * 1_000_000,
                },
                &msg,
            )
            .expect("write");
        }
        w.finish().expect("finish");
    }
    let model = make_model(tmp.path(), "tiny");
    let out = tmp.path().join("out");
    let profile = write_profile(
        tmp.path(),
        &Setup {
            alpha: 0.4,
            ..Setup::new(
                model,
                format!(
                    "  - {{ id: down, side: centre, source: {{ mcap: {{ path: \"{}\", topic: /down/image/compressed }} }} }}",
                    bag.display()
                ),
                out.clone(),
            )
        },
    );
    run_survey(&profile, &[]);
    let recs = records(&out.join("decisions.jsonl"));
    assert_eq!(recs.len(), 4);
    assert_eq!(
        recs[1].timestamp_ms,
        Some(1_764_579_600_500),
        "header stamps become frame times"
    );
    assert!(
        recs.iter().all(|r| r.analysis.is_some()),
        "every message analysed"
    );
    assert!(
        recs[0].frames[0]
            .source
            .ends_with("#/down/image/compressed@0")
    );
}

#[test]
fn a_bad_frame_gets_the_fail_safe_decision_and_the_run_goes_on() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let frames = tmp.path().join("frames");
    make_frames(&frames, 3);
    std::fs::write(frames.join("frame-0001.jpg"), b"\xff\xd8 truncated").expect("corrupt");
    let model = make_model(tmp.path(), "tiny");
    let out = tmp.path().join("out");
    let profile = write_profile(
        tmp.path(),
        &Setup {
            ..Setup::new(model, one_camera(&frames), out.clone())
        },
    );
    run_survey(&profile, &[]);
    let recs = records(&out.join("decisions.jsonl"));
    assert_eq!(recs.len(), 3);
    let bad = recs
        .iter()
        .find(|r| r.analysis.is_none())
        .expect("the corrupt frame's record");
    assert!(bad.decision.fail_safe && !bad.decision.deploy);
    let cause = bad.fail_safe_cause.as_deref().expect("cause logged");
    assert!(cause.contains("frame-0001.jpg"), "{cause}");
    assert_eq!(
        recs.iter().filter(|r| r.analysis.is_some()).count(),
        2,
        "the others were decided"
    );
}

#[test]
fn real_moorea_photos_end_to_end() {
    let Some(images) = moorea_images() else {
        return;
    };
    let tmp = tempfile::tempdir().expect("tempdir");
    let mut photos: Vec<PathBuf> = std::fs::read_dir(&images)
        .expect("images")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("jpg")))
        .collect();
    photos.sort();
    // A list of their paths, not a copy: the data stays in ../shared/data (and not links:
    // a frames folder refuses symbolic links).
    let list = tmp.path().join("frames.txt");
    let text: String = photos
        .iter()
        .take(3)
        .map(|p| format!("{}\n", p.display()))
        .collect();
    std::fs::write(&list, text).expect("write the list");
    let trained = repo_root().join("models/mnv3s-human-patch.onnx");
    let model = if trained.exists() {
        trained
    } else {
        make_model(tmp.path(), "mobilenetv3_small")
    };
    let out = tmp.path().join("out");
    let profile = write_profile(
        tmp.path(),
        &Setup {
            input: 256,
            alpha: 0.4,
            ..Setup::new(
                model,
                format!(
                    "  - {{ id: down, side: centre, source: {{ list: \"{}\" }} }}",
                    list.display()
                ),
                out.clone(),
            )
        },
    );
    run_survey(&profile, &[]);
    let recs = records(&out.join("decisions.jsonl"));
    assert_eq!(recs.len(), 3);
    for r in &recs {
        assert!(r.analysis.is_some(), "{r:?}");
        println!(
            "{}: coverage {:?}, deploy {} ({})",
            r.frames[0].source, r.coverage, r.decision.deploy, r.decision.reason
        );
    }
}

/// Demo frames with their own seed (a different scene per seed).
fn make_frames_seeded(dir: &Path, count: usize, seed: u32) {
    common::demo_frames(dir, count, seed);
}

/// The committed, trained MobileNetV3-small (sees coral everywhere in the demo frames).
fn trained_model() -> PathBuf {
    repo_root().join("models").join("mnv3s-human-patch.onnx")
}

/// The committed, trained EfficientNet-Lite0 patch model (finds deploy patches in some
/// demo frames).
fn trained_effnet() -> PathBuf {
    repo_root()
        .join("models")
        .join("effnet-lite0-human-patch.onnx")
}

fn rgs_run(profile: &Path, extra: &[&str]) -> std::process::Output {
    rgs()
        .arg("run")
        .arg("--profile")
        .arg(profile)
        .args(extra)
        .args(["--progress", "never"])
        .output()
        .expect("rgs run")
}

#[test]
fn a_model_swapped_after_pinning_is_refused_before_the_first_frame() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let frames = tmp.path().join("frames");
    make_frames(&frames, 2);
    let model = make_model(tmp.path(), "tiny");
    let out = tmp.path().join("out");
    let profile = write_profile(
        tmp.path(),
        &Setup::new(model.clone(), one_camera(&frames), out.clone()),
    );
    // The profile pins the model as it was; then the file changes.
    let mut swapped = std::fs::read(&model).expect("model");
    swapped.extend_from_slice(b"\0swapped");
    std::fs::write(&model, &swapped).expect("swap");
    for cmd in [
        vec!["run"],
        vec!["analyze", "--profile"],
        vec!["eval", "coverage", "--profile"],
    ] {
        let mut c = rgs();
        c.args(&cmd);
        if cmd == ["run"] {
            c.arg("--profile");
        }
        c.arg(&profile);
        match cmd[0] {
            "analyze" => {
                c.arg(frames.join("frame-0000.jpg"));
            }
            "eval" => {
                c.args(["--points", "p.csv", "--labelset", "l.csv", "--images"])
                    .arg(&frames);
            }
            _ => {}
        }
        let o = c.output().expect("rgs");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{cmd:?} must refuse: {err}");
        assert!(
            err.contains("sha256-mismatch") && err.contains("classifier.model.sha256"),
            "{cmd:?}: the validator's own diagnostic, with its key path: {err}"
        );
        assert!(
            err.contains(&format!("{}:", profile.display())),
            "{cmd:?}: names the profile file and line: {err}"
        );
        assert_eq!(
            err.matches("is not a valid profile").count(),
            1,
            "{cmd:?}: said once: {err}"
        );
    }
    assert!(
        !out.join("decisions.jsonl").exists(),
        "no frame set was decided"
    );
    // The log's hashes are the hashes of the bytes that ran.
    let model = make_model(tmp.path(), "tiny");
    let bytes = std::fs::read(&model).expect("model");
    let profile = write_profile(
        tmp.path(),
        &Setup::new(model.clone(), one_camera(&frames), out.clone()),
    );
    let ran = rgs_run(&profile, &[]);
    assert_eq!(
        ran.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&ran.stderr)
    );
    let recs = records(&out.join("decisions.jsonl"));
    assert_eq!(recs.len(), 2);
    let profile_text = std::fs::read(&profile).expect("profile");
    for r in &recs {
        assert_eq!(r.hashes.model, rgs_policy_host::sha256_hex(&bytes));
        assert_eq!(r.hashes.profile, rgs_policy_host::sha256_hex(&profile_text));
    }
}

#[test]
fn a_run_that_cannot_start_says_why_once() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let model = make_model(tmp.path(), "tiny");
    let missing = tmp.path().join("no-such-frames");
    let profile = write_profile(
        tmp.path(),
        &Setup::new(model, one_camera(&missing), tmp.path().join("out")),
    );
    let o = rgs_run(&profile, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    // the validator's finding, at the camera's key, names the folder
    let finding = err
        .lines()
        .find(|l| l.starts_with("error[missing-source]"))
        .unwrap_or_else(|| panic!("a finding: {err}"));
    assert!(finding.contains("no-such-frames"), "{finding}");
    assert!(err.contains("(at `cameras[0].source.folder`)"), "{err}");
    let errors: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("rgs: error:"))
        .collect();
    assert_eq!(errors.len(), 1, "said once: {err}");
    let line = errors[0];
    let mut parts: Vec<&str> = line.split(": ").collect();
    let n = parts.len();
    parts.sort();
    parts.dedup();
    assert_eq!(parts.len(), n, "no part of the message repeated: {line}");
}

#[test]
fn two_cameras_each_overlay_shows_its_own_frame() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let port = tmp.path().join("port");
    let stbd = tmp.path().join("starboard");
    make_frames_seeded(&port, 3, 11);
    make_frames_seeded(&stbd, 3, 29);
    let out = tmp.path().join("out");
    let profile = write_profile(
        tmp.path(),
        &Setup {
            input: 256,
            fusion: "{ per-side: [port, starboard] }",
            ..Setup::new(trained_model(), two_cameras(&port, &stbd), out.clone())
        },
    );
    run_survey(&profile, &[]);
    // A grey thumbnail of the picture below the banner.
    let thumb = |p: &Path| -> Vec<f32> {
        let img = image::open(p)
            .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
            .to_luma8();
        let (w, h) = img.dimensions();
        let body = image::imageops::crop_imm(&img, 0, h / 4, w, h - h / 4).to_image();
        image::imageops::resize(&body, 32, 16, image::imageops::FilterType::Triangle)
            .pixels()
            .map(|p| f32::from(p.0[0]))
            .collect()
    };
    let dist = |a: &[f32], b: &[f32]| -> f32 {
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f32>() / a.len() as f32
    };
    let recs = records(&out.join("decisions.jsonl"));
    assert_eq!(recs.len(), 3);
    let mut compared = 0;
    for r in &recs {
        for f in &r.frames {
            let other = r
                .frames
                .iter()
                .find(|g| g.camera != f.camera)
                .expect("both cameras in the set");
            let overlay = out
                .join("overlays")
                .join(format!("{:06}-{}.jpg", r.seq, f.camera));
            let o = thumb(&overlay);
            let own = dist(&o, &thumb(Path::new(&f.source)));
            let theirs = dist(&o, &thumb(Path::new(&other.source)));
            assert!(
                own < theirs,
                "overlay {} is closer to {} ({theirs:.1}) than to its own frame {} ({own:.1})",
                overlay.display(),
                other.source,
                f.source
            );
            compared += 1;
        }
    }
    assert_eq!(compared, 6);
}

#[test]
fn a_late_frame_set_does_not_actuate_unless_the_profile_says_so() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let frames = tmp.path().join("frames");
    make_frames(&frames, 6);
    let mut drops_by_mode = Vec::new();
    for on_late in ["skip", "actuate"] {
        let dir = tmp.path().join(on_late);
        std::fs::create_dir_all(&dir).expect("mkdir");
        let out = dir.join("out");
        // A 5 ms budget: no frame set is analysed and decided that fast here.
        let profile = write_profile(
            &dir,
            &Setup {
                vessel: format!(
                    "{{ name: RV Late, speed_mps: 1.0, latency_budget_ms: 5, on_late: {on_late} }}"
                ),
                input: 256,
                extra_decision:
                    "  limits: { memory_mib: 64, time_per_call_ms: 5, fuel: 100000000 }".into(),
                ..Setup::new(trained_effnet(), one_camera(&frames), out.clone())
            },
        );
        let run = run_survey(&profile, &[]);
        let err = String::from_utf8_lossy(&run.stderr);
        let recs = records(&out.join("decisions.jsonl"));
        assert_eq!(recs.len(), 6);
        assert!(
            recs.iter().all(|r| r.late_by_ms.is_some_and(|ms| ms > 0.0)),
            "every record says it was late, by how much"
        );
        assert!(
            err.contains("6 late"),
            "the summary counts late sets: {err}"
        );
        let deploys = recs.iter().filter(|r| r.decision.deploy).count();
        assert!(
            deploys > 0,
            "the policy wanted to drop somewhere ({on_late})"
        );
        let drops: usize = recs
            .iter()
            .map(|r| r.actuation.iter().filter(|a| a.triggered).count())
            .sum();
        if on_late == "skip" {
            assert_eq!(drops, 0, "late: nothing dropped");
            for r in recs.iter().filter(|r| r.decision.deploy) {
                assert_eq!(r.actuation[0].outcome, "late", "{:?}", r.actuation);
            }
        }
        drops_by_mode.push(drops);
    }
    assert!(
        drops_by_mode[1] > 0,
        "on_late: actuate drops anyway: {drops_by_mode:?}"
    );
}

#[test]
fn replay_check_exits_1_when_a_decision_differs() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let frames = tmp.path().join("frames");
    make_frames(&frames, 6);
    let out = tmp.path().join("out");
    let setup = Setup {
        input: 256,
        alpha: 0.4,
        ..Setup::new(trained_model(), one_camera(&frames), out.clone())
    };
    let profile = write_profile(tmp.path(), &setup);
    run_survey(&profile, &[]);
    let log = out.join("decisions.jsonl");
    let check = |p: &Path| {
        rgs()
            .arg("replay")
            .arg(&log)
            .arg("--profile")
            .arg(p)
            .arg("--check")
            .output()
            .expect("replay")
    };
    let same = check(&profile);
    assert_eq!(
        same.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&same.stderr)
    );
    let other = tempfile::tempdir().expect("tempdir");
    let changed = write_profile(
        other.path(),
        &Setup {
            alpha: 0.0,
            out: other.path().join("o"),
            ..setup
        },
    );
    let diff = check(&changed);
    let text = String::from_utf8_lossy(&diff.stdout);
    assert!(
        !text.contains(" 0 not bit-identical"),
        "alpha 0 changes at least one decision: {text}"
    );
    assert_eq!(diff.status.code(), Some(1), "{text}");
}

#[test]
fn decode_workers_ahead_of_the_model_give_the_loop_threads_decisions_and_overlays() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (port, stbd) = (tmp.path().join("port"), tmp.path().join("stbd"));
    make_frames(&port, 9);
    make_frames_seeded(&stbd, 9, 7);
    std::fs::write(port.join("frame-0004.jpg"), b"\xff\xd8 truncated").expect("corrupt");
    std::fs::remove_file(stbd.join("frame-0006.jpg")).expect("a missing frame");
    let model = make_model(tmp.path(), "tiny");
    let profile = write_profile(
        tmp.path(),
        &Setup::new(model, two_cameras(&port, &stbd), tmp.path().join("unused")),
    );
    let run = |workers: &str| {
        let out = tmp.path().join(format!("out-{workers}"));
        let o = run_survey(
            &profile,
            &[
                "--decode-workers",
                workers,
                "--out",
                out.to_str().expect("utf-8"),
            ],
        );
        let log = String::from_utf8_lossy(&o.stderr).to_string();
        (out, log)
    };
    let (on_loop, log0) = run("0");
    let (ahead, log3) = run("3");
    assert!(
        log0.contains("frames decoded on the loop's thread"),
        "{log0}"
    );
    assert!(
        log3.contains("ahead of the model by 3 decode workers"),
        "{log3}"
    );
    let (a, b) = (
        records(&on_loop.join("decisions.jsonl")),
        records(&ahead.join("decisions.jsonl")),
    );
    assert_eq!(a.len(), 9);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.seq, y.seq);
        assert_eq!(x.frames, y.frames, "set {}", x.seq);
        assert_eq!(x.analysis, y.analysis, "set {}", x.seq);
        let timeless = |d: &rgs_log::PolicyDecision| rgs_log::PolicyDecision {
            latency_us: 0,
            ..d.clone()
        };
        assert_eq!(
            timeless(&x.decision),
            timeless(&y.decision),
            "set {}",
            x.seq
        );
        assert_eq!(x.fail_safe_cause, y.fail_safe_cause, "set {}", x.seq);
        assert_eq!(x.missing_cameras, y.missing_cameras, "set {}", x.seq);
    }
    let faulted: Vec<_> = b
        .iter()
        .filter(|r| r.missing_cameras.iter().any(|c| c == "port"))
        .collect();
    assert_eq!(faulted.len(), 1, "the corrupt port frame's set");
    assert!(
        faulted[0]
            .fail_safe_cause
            .as_deref()
            .is_some_and(|c| c.contains("frame-0004.jpg")),
        "{:?}",
        faulted[0].fail_safe_cause
    );
    // The overlays are drawn from the frames the workers decoded: byte for byte the same.
    let listing = |d: &Path| {
        let mut v: Vec<_> = std::fs::read_dir(d.join("overlays"))
            .expect("overlays")
            .map(|e| e.expect("entry").path())
            .collect();
        v.sort();
        v
    };
    let (oa, ob) = (listing(&on_loop), listing(&ahead));
    assert!(oa.len() >= 16, "{} overlays", oa.len());
    assert_eq!(oa.len(), ob.len());
    for (x, y) in oa.iter().zip(&ob) {
        assert_eq!(x.file_name(), y.file_name());
        assert!(
            std::fs::read(x).expect("overlay") == std::fs::read(y).expect("overlay"),
            "{} differs",
            y.display()
        );
    }
}
