//! The benchmark runs end to end (Rust stages, pipelined, model alone, the other decode choice,
//! the Python research path) and reports consistent figures. No timing is asserted.

mod common;

use common::{tiny_cfg, write_test_image};
use rgs_infer::bench::{BenchOptions, list_frames, run};

#[test]
fn bench_reports_every_figure() {
    let dir = tempfile::tempdir().unwrap();
    for i in 0..3 {
        write_test_image(&dir.path().join(format!("f{i}.jpg")), 640 + 8 * i, 480);
    }
    std::fs::write(dir.path().join("notes.txt"), b"not a frame").unwrap();
    assert_eq!(list_frames(dir.path()).unwrap().len(), 3);
    let cfg = tiny_cfg("tiny");
    let opts = BenchOptions {
        passes: 1,
        python: true,
        compare_dct: true,
        workers: None,
        depth: None,
    };
    let r = run(&cfg, dir.path(), &opts).expect("bench");
    println!("{r}");
    assert_eq!((r.frames, r.batch, r.provider.as_str()), (3, 28, "cpu"));
    assert_eq!(r.frame_size, (656, 480));
    for s in [
        r.stages.decode,
        r.stages.preprocess,
        r.stages.inference,
        r.stages.total,
        r.model_only,
    ] {
        assert!(s.median_ms > 0.0 && s.p95_ms >= s.median_ms, "{s:?}");
    }
    assert!(r.stages.total.median_ms >= r.stages.inference.median_ms);
    assert!(r.frames_per_s > 0.0 && r.pipelined_frames_per_s > 0.0);
    assert!(r.peak_rss_mib > 0.0);
    // The limits: decode alone on every core, the model alone, the pipeline against the
    // smaller (consistent figures, no timing asserted).
    assert!(r.cores >= 1 && r.decode_limit_frames_per_s > 0.0 && r.model_limit_frames_per_s > 0.0);
    let smaller = r.decode_limit_frames_per_s.min(r.model_limit_frames_per_s);
    assert!((r.pipelined_of_limit - r.pipelined_frames_per_s / smaller).abs() < 1e-9);
    let p = r.python.expect("python figures");
    assert!(p.total.median_ms > 0.0 && p.peak_rss_mib > 0.0);
    assert!(r.speedup_vs_python.unwrap() > 0.0);
    let (other_on, decode, total) = r.other_decode.expect("other decode");
    assert!(!other_on && decode.median_ms > 0.0 && total.median_ms > 0.0);
    let text = r.to_string();
    for needle in [
        "read",
        "decode",
        "tile+resize+normalize",
        "inference",
        "total",
        "frames/s",
        "peak RSS",
        "provider cpu",
        "speed-up vs Python",
        "limits: decode",
        "of the smaller",
    ] {
        assert!(text.contains(needle), "missing {needle} in\n{text}");
    }
    // a directory without frames is a clear error
    let empty = tempfile::tempdir().unwrap();
    let msg = run(&cfg, empty.path(), &opts).unwrap_err().to_string();
    assert!(msg.contains("has no JPEG/PNG/TIFF files"), "{msg}");
}
