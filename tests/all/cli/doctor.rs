//! `rgs doctor` and the execution-provider fallback (issue 20, section 3), part of the `cli`
//! test binary. Real parts: the CPU-only ONNX Runtime of `cargo xtask setup` (no TensorRT,
//! no CUDA), the tiny generated model, demo frames, a real TCP port on 127.0.0.1 that refuses.

use super::common::fixtures::*;
use super::common::rgs;
use super::common::skip::skip;
use std::path::{Path, PathBuf};

/// The usual survey profile (tensorrt, cuda, cpu), with `edit` applied to its text.
fn profile(dir: &Path, trigger: Option<String>, edit: impl Fn(String) -> String) -> PathBuf {
    let frames = dir.join("frames");
    if !frames.exists() {
        make_frames(&frames, 4);
    }
    let model = dir.join("tiny.onnx");
    if !model.exists() {
        make_model(dir, "tiny");
    }
    let mut setup = Setup::new(model, one_camera(&frames), dir.join("out"));
    if let Some(t) = trigger {
        setup.trigger = t;
    }
    let p = write_profile(dir, &setup);
    let text = std::fs::read_to_string(&p).expect("profile");
    std::fs::write(&p, edit(text)).expect("write profile");
    p
}

fn doctor_json(profile: &Path) -> (i32, serde_json::Value, String) {
    let out = rgs()
        .args(["doctor", "--format", "json", "--profile"])
        .arg(profile)
        .output()
        .expect("rgs doctor");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let json = serde_json::from_str(&stdout)
        .unwrap_or_else(|e| panic!("doctor JSON: {e}\n{stdout}\n{stderr}"));
    (out.status.code().unwrap_or(-1), json, stderr)
}

fn check<'a>(json: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    json["checks"]
        .as_array()
        .expect("checks")
        .iter()
        .find(|c| c["name"] == name)
        .unwrap_or_else(|| panic!("no check `{name}` in {json:#}"))
}

/// True (after a visible SKIPPED line) when this machine's ONNX Runtime has TensorRT:
/// these tests prove the fallback and the refusal with a library that lacks it.
fn has_tensorrt(test: &str) -> bool {
    let out = rgs()
        .args(["doctor", "--format", "json"])
        .output()
        .expect("rgs doctor");
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("doctor JSON");
    let offered = json["providers_available"].as_array().expect("providers");
    if offered.iter().any(|p| p == "TensorrtExecutionProvider") {
        skip(format!(
            "{test}: this ONNX Runtime offers TensorRT; the test needs the CPU-only build"
        ));
        return true;
    }
    false
}

fn line_col_of(text: &str, needle: &str) -> String {
    let (i, line) = text
        .lines()
        .enumerate()
        .find(|(_, l)| l.contains(needle))
        .unwrap_or_else(|| panic!("`{needle}` not in the profile"));
    format!("{}:{}", i + 1, line.find(needle).unwrap_or(0) + 1)
}

#[test]
fn tensorrt_then_cpu_falls_back_with_a_warning_and_the_log_records_cpu() {
    if has_tensorrt("fallback") {
        return;
    }
    let tmp = tempfile::tempdir().expect("tempdir");
    let p = profile(tmp.path(), None, |t| {
        t.replace(
            "  execution_providers:\n",
            "  provider_fallback: warn\n  execution_providers:\n",
        )
    });
    let out = rgs()
        .args(["run", "--progress", "never", "--profile"])
        .arg(&p)
        .output()
        .expect("rgs run");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains(
            "execution provider fallback: the model runs on `cpu`, not on the preferred `tensorrt`"
        ) && stderr.contains("no TensorRT execution provider")
            && stderr.contains("no CUDA execution provider"),
        "{stderr}"
    );
    assert!(stderr.contains("; provider cpu"), "{stderr}");
    let log = tmp.path().join("out/decisions.jsonl");
    let recs = rgs_log::read_log(&log).expect("log").records;
    assert_eq!(recs.len(), 4);
    assert!(recs.iter().all(|r| r.provider.as_deref() == Some("cpu")));

    // The doctor's estimate of a record is within half and one and a half times the
    // records this run wrote.
    let (_, json, _) = doctor_json(&p);
    let est = json["profile"]["disk"]["estimate"]["log_bytes_per_set"]
        .as_f64()
        .expect("estimate");
    let real = std::fs::metadata(&log).expect("log").len() as f64 / recs.len() as f64;
    assert!(
        est > real * 0.5 && est < real * 1.5,
        "estimated {est} B per record, the run wrote {real} B"
    );
}

#[test]
fn refuse_stops_the_run_naming_tensorrt_and_the_key() {
    if has_tensorrt("refusal") {
        return;
    }
    let tmp = tempfile::tempdir().expect("tempdir");
    let p = profile(tmp.path(), None, |t| {
        t.replace(
            "  execution_providers:\n",
            "  provider_fallback: refuse\n  execution_providers:\n",
        )
    });
    let text = std::fs::read_to_string(&p).expect("profile");
    let at = format!(
        "{}:{}",
        p.display(),
        line_col_of(&text, "provider_fallback")
    );
    let out = rgs()
        .args(["run", "--progress", "never", "--profile"])
        .arg(&p)
        .output()
        .expect("rgs run");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("execution provider `tensorrt` did not start")
            && stderr.contains("no TensorRT execution provider")
            && stderr.contains(&format!("`provider_fallback: refuse` at {at}"))
            && stderr.contains("the next in the list is `cuda`"),
        "{stderr}"
    );
    assert!(
        !tmp.path().join("out/decisions.jsonl").exists(),
        "a refused run writes no log"
    );
    // The doctor says the same, exit 1; `rgs validate` only notes it (the profile is
    // valid: which providers start is this machine's affair).
    let (code, json, _) = doctor_json(&p);
    assert_eq!(code, 1, "{json:#}");
    assert_eq!(check(&json, "classifier")["status"], "fail");
    assert!(json["profile"]["models"][0]["provider"].is_null());
    let v = rgs()
        .args(["validate", "--color", "never"])
        .arg(&p)
        .output()
        .expect("rgs validate");
    let vout = String::from_utf8_lossy(&v.stdout);
    assert_eq!(v.status.code(), Some(0), "{vout}");
    assert!(
        vout.contains("`rgs run` does not start on this machine"),
        "{vout}"
    );
}

#[test]
fn doctor_json_names_the_providers_the_choice_and_the_engine_cache_key() {
    if has_tensorrt("doctor JSON") {
        return;
    }
    let tmp = tempfile::tempdir().expect("tempdir");
    let cache = tmp.path().join("trt-cache");
    let p = profile(tmp.path(), None, |t| {
        t.replacen(
            "    - provider: tensorrt\n",
            &format!(
                "    - provider: tensorrt\n      engine_cache_dir: \"{}\"\n",
                cache.display()
            ),
            1,
        )
    });
    let (code, json, stderr) = doctor_json(&p);
    assert_eq!(code, 0, "{json:#}\n{stderr}");
    assert_eq!(json["verdict"], "can-run");
    let offered = json["providers_available"].as_array().expect("providers");
    assert!(
        offered.iter().any(|p| p == "CPUExecutionProvider"),
        "{offered:?}"
    );
    let m = &json["profile"]["models"][0];
    assert_eq!(m["model"], "classifier");
    assert_eq!(m["provider"], "cpu");
    assert_eq!(m["fallback"], "warn");
    let pref: Vec<(String, bool)> = m["preference"]
        .as_array()
        .expect("preference")
        .iter()
        .map(|e| {
            (
                e["provider"].as_str().unwrap_or("").to_string(),
                e["offered"].as_bool().unwrap_or(true),
            )
        })
        .collect();
    assert_eq!(
        pref,
        [
            ("tensorrt".to_string(), false),
            ("cuda".to_string(), false),
            ("cpu".to_string(), true)
        ]
    );
    assert!(
        m["why"]
            .as_str()
            .unwrap_or("")
            .contains("tensorrt: this ONNX Runtime build has no TensorRT")
    );
    assert_eq!(check(&json, "classifier")["status"], "warn");
    // The engine cache key: <dir>/<model sha256>/<TensorRT version>, here (no libnvinfer)
    // the ONNX Runtime release of the loaded library, with the note saying so.
    let sha = sha256(&tmp.path().join("tiny.onnx"));
    let lib = std::fs::canonicalize(std::env::var("ORT_DYLIB_PATH").unwrap_or_else(|_| {
        super::common::repo_root()
            .join(".tools/onnxruntime/lib/libonnxruntime.so")
            .display()
            .to_string()
    }))
    .expect("the ONNX Runtime library");
    let release = lib
        .file_name()
        .and_then(|n| n.to_str())
        .and_then(|n| n.split_once(".so."))
        .map(|(_, v)| v.to_string())
        .expect("libonnxruntime.so.X.Y.Z");
    assert_eq!(json["onnxruntime"]["version"], release.as_str());
    assert_eq!(
        m["engine_cache"].as_str().map(PathBuf::from),
        Some(cache.join(&sha).join(format!("onnxruntime-{release}")))
    );
    assert!(
        m["engine_cache_note"]
            .as_str()
            .unwrap_or("")
            .contains("TensorRT version unknown")
    );
    assert!(!cache.exists(), "no engine is built without TensorRT");
    // Disk, clock, GPU and the reachable parts are reported.
    assert!(json["profile"]["disk"]["free_bytes"].as_u64().unwrap_or(0) > 0);
    assert!(
        json["profile"]["disk"]["estimate"]["bytes_per_hour"]
            .as_f64()
            .unwrap_or(0.0)
            > 0.0
    );
    assert!(json["gpu"]["visible"].is_boolean());
    assert!(json["clock"]["method"].is_string());
    assert_eq!(check(&json, "camera down")["status"], "ok");
    assert_eq!(check(&json, "trigger")["status"], "ok");
    // The text form: one screen, same verdict.
    let text = rgs()
        .args(["doctor", "--profile"])
        .arg(&p)
        .output()
        .expect("doctor");
    let t = String::from_utf8_lossy(&text.stdout);
    assert_eq!(text.status.code(), Some(0), "{t}");
    assert!(
        t.contains("warn classifier") && t.contains("verdict: can run here"),
        "{t}"
    );
    assert!(t.lines().count() < 25, "one screen:\n{t}");
}

#[test]
fn doctor_exits_1_for_an_unreachable_trigger_or_a_missing_camera_folder_and_2_for_a_bad_profile() {
    let tmp = tempfile::tempdir().expect("tempdir");
    // A port that was just listening and is closed: connecting is refused.
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
        l.local_addr().expect("addr").port()
    };
    let p = profile(
        tmp.path(),
        Some(format!("{{ tcp: \"127.0.0.1:{port}\" }}")),
        |t| t,
    );
    let (code, json, _) = doctor_json(&p);
    assert_eq!(code, 1, "{json:#}");
    assert_eq!(json["verdict"], "cannot-run");
    let t = check(&json, "trigger");
    assert_eq!(t["status"], "fail");
    assert!(
        t["detail"]
            .as_str()
            .unwrap_or("")
            .contains(&format!("127.0.0.1:{port}")),
        "{t}"
    );
    assert_eq!(check(&json, "camera down")["status"], "ok");

    // The same sink listening: exit 0.
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = listener.local_addr().expect("addr").port();
    let p = profile(
        tmp.path(),
        Some(format!("{{ tcp: \"127.0.0.1:{port}\" }}")),
        |t| t,
    );
    let (code, json, _) = doctor_json(&p);
    assert_eq!(code, 0, "{json:#}");
    assert_eq!(check(&json, "trigger")["status"], "ok");
    drop(listener);

    // A camera folder that is not there.
    let missing = tmp.path().join("no-such-folder");
    let p = profile(tmp.path(), None, |t| {
        t.replace(
            &tmp.path().join("frames").display().to_string(),
            &missing.display().to_string(),
        )
    });
    let (code, json, _) = doctor_json(&p);
    assert_eq!(code, 1, "{json:#}");
    let c = check(&json, "camera down");
    assert_eq!(c["status"], "fail");
    assert!(
        c["detail"]
            .as_str()
            .unwrap_or("")
            .contains("no-such-folder"),
        "{c}"
    );

    // A profile the validator refuses: exit 2, its report on stderr, nothing on stdout.
    let p = profile(tmp.path(), None, |t| {
        t.replace(
            "  execution_providers:\n",
            "  provider_fallback: maybe\n  execution_providers:\n",
        )
    });
    let out = rgs()
        .args(["doctor", "--profile"])
        .arg(&p)
        .output()
        .expect("doctor");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("unknown variant `maybe`")
            && stderr.contains("classifier.provider_fallback"),
        "{stderr}"
    );
    assert!(out.stdout.is_empty());
}
