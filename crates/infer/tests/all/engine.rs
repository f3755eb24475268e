//! The engine on real ONNX Runtime with generated models: contract checks, outputs, provider
//! fallback, NaN outputs, library resolution.

use crate::common;

use common::{model, tiny_cfg, write_test_image};
use rgs_infer::{Engine, InferError, Level, OutputKind, ProviderKind, ProviderSpec, Severity};

fn frame(dir: &tempfile::TempDir, name: &str, w: u32, h: u32) -> std::path::PathBuf {
    let p = dir.path().join(name);
    write_test_image(&p, w, h);
    p
}

#[test]
fn tiny_model_gives_28_probability_vectors() {
    let dir = tempfile::tempdir().unwrap();
    let f = frame(&dir, "a.jpg", 700, 400);
    let mut engine = Engine::new(tiny_cfg("tiny")).expect("engine");
    assert_eq!(engine.provider(), ProviderKind::Cpu);
    let a = engine.analyze(&f).expect("analysis");
    assert_eq!(a.patches.len(), 28);
    assert_eq!((a.rows, a.cols, a.width, a.height), (4, 7, 700, 400));
    for (i, p) in a.patches.iter().enumerate() {
        assert_eq!((p.row, p.col), ((i / 7) as u32, (i % 7) as u32));
        let sum: f32 = p.probabilities.iter().sum();
        assert!((sum - 1.0).abs() < 1e-5, "patch {i} sums to {sum}");
        let best = p.probabilities.iter().cloned().fold(f32::MIN, f32::max);
        assert_eq!(p.probabilities[p.argmax], best);
    }
    // the same frame again through the reused buffers gives the same result
    let b = engine.analyze(&f).expect("second analysis");
    assert_eq!(a.patches, b.patches);
    // patches differ (the gradient differs across the grid)
    assert_ne!(a.patches[0].probabilities, a.patches[27].probabilities);
}

#[test]
fn pipelined_matches_sequential() {
    let dir = tempfile::tempdir().unwrap();
    let frames: Vec<_> = (0..5)
        .map(|i| frame(&dir, &format!("f{i}.png"), 300 + 40 * i, 200 + 10 * i))
        .collect();
    let mut engine = Engine::new(tiny_cfg("tiny")).unwrap();
    let seq: Vec<_> = frames.iter().map(|f| engine.analyze(f).unwrap()).collect();
    let mut piped = Vec::new();
    let mut with_bad = frames.clone();
    with_bad.insert(2, dir.path().join("missing.jpg"));
    engine.analyze_pipelined(with_bad, |r| piped.push(r));
    assert_eq!(piped.len(), 6);
    assert!(
        matches!(piped[2], Err(InferError::Frame { .. })),
        "{:?}",
        piped[2]
    );
    let ok: Vec<_> = piped.into_iter().filter_map(Result::ok).collect();
    for (s, p) in seq.iter().zip(&ok) {
        assert_eq!(s.file, p.file);
        assert_eq!(s.patches, p.patches);
    }
}

#[test]
fn probabilities_model_is_used_as_is() {
    let dir = tempfile::tempdir().unwrap();
    let f = frame(&dir, "a.png", 350, 200);
    let mut logits = Engine::new(tiny_cfg("tiny")).unwrap();
    let mut cfg = tiny_cfg("tiny_probs");
    cfg.output = OutputKind::Probabilities;
    let mut probs = Engine::new(cfg).unwrap();
    let a = logits.analyze(&f).unwrap();
    let b = probs.analyze(&f).unwrap();
    for (x, y) in a.patches.iter().zip(&b.patches) {
        for (p, q) in x.probabilities.iter().zip(&y.probabilities) {
            assert!((p - q).abs() < 1e-5, "{p} vs {q}");
        }
    }
}

#[test]
fn fixed_batch_must_match_the_grid() {
    let dir = tempfile::tempdir().unwrap();
    let f = frame(&dir, "a.png", 350, 200);
    let mut engine = Engine::new(tiny_cfg("tiny_fixed28")).expect("fixed batch 28 fits 4x7");
    assert_eq!(engine.analyze(&f).unwrap().patches.len(), 28);
    let mut cfg = tiny_cfg("tiny_fixed28");
    cfg.grid_rows = 2;
    cfg.grid_cols = 2;
    let err = Engine::new(cfg).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, InferError::Contract { .. }), "{msg}");
    assert!(
        msg.contains("input batch dimension: model has 28, config has dynamic or 4"),
        "{msg}"
    );
}

#[test]
fn wrong_metadata_names_both_values() {
    let err = Engine::new(tiny_cfg("tiny_wrong_meta")).unwrap_err();
    let InferError::Contract { problems, .. } = &err else {
        panic!("expected a contract error, got {err}")
    };
    let all = problems.join("\n");
    for needle in [
        "rgs.classes (count): model has 4 [coral,deploy,no_deploy,sand], config has 3 [no_deploy,coral,deploy]",
        "rgs.level: model has image, config has patch",
        "rgs.input (WIDTHxHEIGHT): model has 64x64, config has 32x32",
        "rgs.mean: model has 0.5,0.5,0.5, config has 0.485,0.456,0.406",
        "rgs.std: model has 0.5,0.5,0.5, config has 0.229,0.224,0.225",
        "rgs.output: model has probabilities, config has logits",
    ] {
        assert!(all.contains(needle), "missing `{needle}` in:\n{all}");
    }
    // class names in another order, same count
    let mut cfg = tiny_cfg("tiny");
    cfg.classes = vec!["coral".into(), "no_deploy".into(), "deploy".into()];
    let msg = Engine::new(cfg).unwrap_err().to_string();
    assert!(msg.contains("rgs.classes (names in order): model has 3 [no_deploy,coral,deploy], config has 3 [coral,no_deploy,deploy]"), "{msg}");
    // shape checks: input size and class count
    let mut cfg = tiny_cfg("tiny_nometa");
    cfg.input_width = 64;
    cfg.classes.push("sand".into());
    let msg = Engine::new(cfg).unwrap_err().to_string();
    assert!(
        msg.contains("input width: model has 32, config has 64"),
        "{msg}"
    );
    assert!(
        msg.contains("output class count: model has 3, config has 4"),
        "{msg}"
    );
}

#[test]
fn model_without_metadata_runs_with_a_warning() {
    let engine = Engine::new(tiny_cfg("tiny_nometa"))
        .expect("no metadata is fine when the config declares all");
    let f = engine.findings();
    assert_eq!(f.len(), 1, "{f:?}");
    assert_eq!(f[0].severity, Severity::Warning);
    assert!(f[0].model.contains("metadata absent"));
}

#[test]
fn image_level_runs_one_vector() {
    let dir = tempfile::tempdir().unwrap();
    let f = frame(&dir, "a.jpg", 320, 240);
    let mut cfg = tiny_cfg("tiny_image");
    cfg.level = Level::Image;
    let mut engine = Engine::new(cfg).unwrap();
    let a = engine.analyze(&f).unwrap();
    assert_eq!((a.rows, a.cols, a.patches.len()), (1, 1, 1));
    // a patch-level config refuses the image-level model
    let msg = Engine::new(tiny_cfg("tiny_image")).unwrap_err().to_string();
    assert!(
        msg.contains("rgs.level: model has image, config has patch"),
        "{msg}"
    );
}

#[test]
fn nan_output_is_an_error_for_that_frame() {
    let dir = tempfile::tempdir().unwrap();
    let f = frame(&dir, "a.png", 350, 200);
    let mut engine = Engine::new(tiny_cfg("tiny_nan")).unwrap();
    match engine.analyze(&f) {
        Err(InferError::NonFinite {
            path, patch, value, ..
        }) => {
            assert_eq!(path, f);
            assert_eq!(patch, 0);
            assert!(value.is_nan());
        }
        other => panic!("expected NonFinite, got {other:?}"),
    }
}

#[test]
fn providers_fall_back_in_order_and_report_the_one_in_use() {
    let mut cfg = tiny_cfg("tiny");
    let cache = tempfile::tempdir().unwrap();
    cfg.providers = vec![
        ProviderSpec {
            kind: ProviderKind::TensorRt,
            device_id: 0,
            fp16: true,
            engine_cache_dir: Some(cache.path().to_path_buf()),
        },
        ProviderSpec::new(ProviderKind::Cuda),
        ProviderSpec::new(ProviderKind::Cpu),
    ];
    let engine = Engine::new(cfg).unwrap();
    let attempts = engine.provider_attempts();
    let used = engine.provider();
    // every attempt before the one in use failed with a reason, the last one is in use
    let (last, before) = attempts.split_last().unwrap();
    assert_eq!(last.provider, used);
    assert!(last.failure.is_none());
    for a in before {
        let reason = a.failure.as_deref().unwrap_or("");
        assert!(!reason.is_empty(), "{a:?}");
        println!("{} failed: {reason}", a.provider);
    }
    let available = rgs_infer::runtime::available_providers();
    if !available.contains(&ProviderKind::TensorRt) && !available.contains(&ProviderKind::Cuda) {
        assert_eq!(used, ProviderKind::Cpu);
        assert_eq!(attempts.len(), 3);
        assert!(
            before[0]
                .failure
                .as_deref()
                .unwrap()
                .contains("no TensorRT execution provider")
        );
    }
    // only CUDA, unavailable, and no CPU: a clear error listing the attempt
    if !available.contains(&ProviderKind::Cuda) {
        let mut cfg = tiny_cfg("tiny");
        cfg.providers = vec![ProviderSpec::new(ProviderKind::Cuda)];
        let msg = Engine::new(cfg).unwrap_err().to_string();
        assert!(msg.contains("no execution provider of the list worked: cuda: this ONNX Runtime build has no CUDA"), "{msg}");
    }
}

#[test]
fn the_offered_list_is_onnx_runtimes_own_and_agrees_with_the_kinds() {
    let offered = rgs_infer::providers::offered(None).expect("GetAvailableProviders");
    assert!(
        offered.iter().any(|p| p == "CPUExecutionProvider"),
        "{offered:?}"
    );
    for kind in rgs_infer::runtime::available_providers() {
        assert!(
            offered
                .iter()
                .any(|p| p == rgs_infer::providers::ort_name(kind)),
            "{kind} is available but not in {offered:?}"
        );
    }
}

#[test]
fn refuse_tries_only_the_first_provider_and_names_it() {
    let available = rgs_infer::runtime::available_providers();
    if available.contains(&ProviderKind::TensorRt) {
        println!("SKIPPED: this ONNX Runtime has TensorRT; the refusal needs a build without it");
        return;
    }
    let mut cfg = tiny_cfg("tiny");
    cfg.providers = vec![
        ProviderSpec::new(ProviderKind::TensorRt),
        ProviderSpec::new(ProviderKind::Cpu),
    ];
    cfg.provider_fallback = rgs_infer::ProviderFallback::Refuse;
    cfg.provider_fallback_at = Some("p.yaml:12:3".into());
    match Engine::new(cfg.clone()) {
        Err(InferError::ProviderRefused {
            provider,
            reason,
            next,
            ..
        }) => {
            assert_eq!(provider, ProviderKind::TensorRt);
            assert_eq!(next, Some(ProviderKind::Cpu));
            assert!(
                reason.contains("no TensorRT execution provider"),
                "{reason}"
            );
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    let msg = Engine::new(cfg.clone()).unwrap_err().to_string();
    assert!(
        msg.contains("`provider_fallback: refuse` at p.yaml:12:3"),
        "{msg}"
    );
    // warn: the same list runs on the CPU, the first attempt saying why it did not start
    cfg.provider_fallback = rgs_infer::ProviderFallback::Warn;
    let engine = Engine::new(cfg).expect("falls back");
    assert_eq!(engine.provider(), ProviderKind::Cpu);
    assert_eq!(engine.provider_attempts().len(), 2);
    assert!(engine.provider_attempts()[0].failure.is_some());
}

#[test]
fn describe_shows_inputs_outputs_metadata_providers() {
    let info = rgs_infer::describe(&model("mobilenetv3_small"), None).unwrap();
    assert_eq!(info.inputs.len(), 1);
    assert_eq!(info.inputs[0].shape, vec![-1, 3, 256, 256]);
    assert_eq!(info.inputs[0].dim_names[0], "N");
    assert_eq!(info.outputs[0].shape, vec![-1, 3]);
    assert_eq!(
        info.metadata.get("rgs.classes").map(String::as_str),
        Some("no_deploy,coral,deploy")
    );
    assert_eq!(
        info.metadata.get("rgs.backbone").map(String::as_str),
        Some("mobilenet_v3_small")
    );
    assert!(info.providers_available.contains(&"cpu".to_string()));
    assert_eq!(info.sha256.len(), 64);
    let findings = rgs_infer::check_contract(
        &info,
        &rgs_infer::InferenceConfig::paper_default(&info.path),
    );
    assert!(
        findings.iter().all(|f| f.severity == Severity::Warning),
        "{findings:?}"
    );
}

#[test]
fn missing_model_file_is_a_clear_error() {
    let mut cfg = tiny_cfg("tiny");
    cfg.model_path = "/nonexistent/model.onnx".into();
    let msg = Engine::new(cfg).unwrap_err().to_string();
    assert_eq!(msg, "model /nonexistent/model.onnx: no such file");
}

/// Runs in a child process (ONNX Runtime loads once per process): a missing library is an
/// error naming the path and the fix, not a panic.
#[test]
fn missing_onnxruntime_library_is_a_clear_error() {
    if std::env::var_os("RGS_INFER_CHILD").is_some() {
        let msg = Engine::new(tiny_cfg("tiny")).unwrap_err().to_string();
        println!("CHILD-ERROR: {msg}");
        return;
    }
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "engine::missing_onnxruntime_library_is_a_clear_error",
            "--nocapture",
        ])
        .env("RGS_INFER_CHILD", "1")
        .env("ORT_DYLIB_PATH", "/nonexistent/lib/libonnxruntime.so")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "child failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("CHILD-ERROR: ONNX Runtime library /nonexistent/lib/libonnxruntime.so: no such file (from Env). Fix: run `cargo xtask setup`"),
        "{stdout}"
    );
}

#[test]
fn resolution_order_env_then_explicit_then_project_local() {
    // ORT_DYLIB_PATH is set by `cargo xtask test`; without it the explicit path wins.
    let explicit = std::path::Path::new("/opt/ort/libonnxruntime.so");
    let (path, source) = rgs_infer::resolve_dylib(Some(explicit)).unwrap();
    match std::env::var_os("ORT_DYLIB_PATH").filter(|v| !v.is_empty()) {
        Some(env) => {
            assert_eq!(path, std::path::PathBuf::from(env));
            assert_eq!(source, rgs_infer::runtime::DylibSource::Env);
        }
        None => {
            assert_eq!(path, explicit);
            let (local, source) = rgs_infer::resolve_dylib(None).unwrap();
            assert_eq!(source, rgs_infer::runtime::DylibSource::ProjectLocal);
            assert!(local.ends_with(".tools/onnxruntime/lib/libonnxruntime.so"));
        }
    }
}

#[test]
fn dct_scaled_decode_handles_uneven_sizes() {
    let dir = tempfile::tempdir().unwrap();
    let mut scaled = Engine::new(tiny_cfg("tiny")).unwrap();
    let mut cfg = tiny_cfg("tiny");
    cfg.dct_scaling = false;
    let mut full = Engine::new(cfg).unwrap();
    // 1880x1956: cells 268x489 -> 1/8 (245 rows: the last cell ends on a rounded edge);
    // 1001x777: cells 143x194 -> 1/4; 300x200: cells 42x50 -> full resolution
    for (w, h, scale) in [(1880, 1956, 8), (1001, 777, 4), (300, 200, 1)] {
        let f = frame(&dir, &format!("f{w}x{h}.jpg"), w, h);
        let a = scaled
            .analyze(&f)
            .unwrap_or_else(|e| panic!("{w}x{h}: {e}"));
        assert_eq!(a.decode_scale, scale, "{w}x{h}");
        assert_eq!((a.width, a.height), (w, h), "full-resolution size reported");
        let b = full.analyze(&f).unwrap();
        assert_eq!(b.decode_scale, 1);
        let max_diff = a
            .patches
            .iter()
            .zip(&b.patches)
            .flat_map(|(x, y)| {
                x.probabilities
                    .iter()
                    .zip(&y.probabilities)
                    .map(|(p, q)| (p - q).abs())
            })
            .fold(0.0f32, f32::max);
        println!("{w}x{h}: DCT 1/{scale} vs full decode: max abs diff {max_diff:.4}");
        // the test image's XOR texture is the worst case for a reduced IDCT (pure high
        // frequencies); a sanity bound only: the real-image effect is in tests/parity.rs
        assert!(max_diff < 0.25, "{w}x{h}: {max_diff}");
    }
}
