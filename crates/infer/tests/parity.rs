//! Parity with the research pipeline on real reef images: the Python path (PIL decode, the same
//! grid, PIL BICUBIC, onnxruntime; `scripts/research_infer.py`) against rgs-infer, on the
//! generated MobileNetV3-small-shaped model. Prints max abs difference and argmax agreement.

mod common;

use common::{model, moorea_images, run_python};
use rgs_infer::{Engine, FrameAnalysis, InferenceConfig};
use std::path::PathBuf;

fn research(model: &std::path::Path, images: &[PathBuf]) -> Vec<Vec<Vec<f32>>> {
    let script = rgs_infer::python::script("research_infer.py");
    let mut args = vec![
        script.to_str().unwrap().to_string(),
        "--model".into(),
        model.to_str().unwrap().into(),
    ];
    args.extend(images.iter().map(|p| p.to_str().unwrap().to_string()));
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let out: serde_json::Value = serde_json::from_str(&run_python(&args)).expect("research JSON");
    out["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            f["probabilities"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| {
                    p.as_array()
                        .unwrap()
                        .iter()
                        .map(|v| v.as_f64().unwrap() as f32)
                        .collect()
                })
                .collect()
        })
        .collect()
}

struct Compare {
    max_abs: f32,
    agree: usize,
    total: usize,
}

fn compare(ours: &[FrameAnalysis], theirs: &[Vec<Vec<f32>>]) -> Compare {
    let mut c = Compare {
        max_abs: 0.0,
        agree: 0,
        total: 0,
    };
    assert_eq!(ours.len(), theirs.len());
    for (a, t) in ours.iter().zip(theirs) {
        assert_eq!(a.patches.len(), t.len(), "{}", a.file.display());
        for (p, q) in a.patches.iter().zip(t) {
            for (x, y) in p.probabilities.iter().zip(q) {
                c.max_abs = c.max_abs.max((x - y).abs());
            }
            let qa = (0..q.len()).fold(0, |b, i| if q[i] > q[b] { i } else { b });
            c.total += 1;
            c.agree += usize::from(qa == p.argmax);
        }
    }
    c
}

fn run_ours(cfg: InferenceConfig, images: &[PathBuf]) -> Vec<FrameAnalysis> {
    let mut engine = Engine::new(cfg).expect("engine");
    images
        .iter()
        .map(|p| engine.analyze(p).unwrap_or_else(|e| panic!("{e}")))
        .collect()
}

/// Full-resolution decoding (the Moorea photos' 280 x 490 cells are too small for DCT
/// scaling at 256 x 256, so this is the exact path).
///
/// Tolerance: both sides run the same float32 graph on the same ONNX Runtime version; the
/// only input difference is the 8-bit bicubic resampling (PIL's and fast_image_resize's
/// fixed-point Catmull-Rom round a few pixels differently, by one level = 0.017 after
/// normalization) and the JPEG IDCT (libjpeg-turbo vs zune-jpeg, also +-1 level). Such
/// differences move this random-weight model's probabilities by well under 0.02 (measured
/// max: printed below); 0.03 leaves headroom while still catching any real mistake (a
/// one-pixel grid shift, a wrong channel order, bilinear instead of bicubic, missing
/// normalization all move probabilities by > 0.05). Argmax may only flip on patches whose
/// top two classes are within that noise: >= 99 % agreement.
#[test]
fn parity_full_resolution_moorea() {
    let Some(images) = moorea_images("parity_full_resolution_moorea") else {
        return;
    };
    let m = model("mobilenetv3_small");
    let ours = run_ours(InferenceConfig::paper_default(&m), &images);
    assert!(ours.iter().all(|a| a.decode_scale == 1));
    let theirs = research(&m, &images);
    let c = compare(&ours, &theirs);
    let pct = 100.0 * c.agree as f64 / c.total as f64;
    println!(
        "parity (full resolution, {} Moorea frames, {} patches): max abs diff {:.5}, argmax agreement {}/{} = {pct:.2} %",
        images.len(),
        c.total,
        c.max_abs,
        c.agree,
        c.total
    );
    assert!(c.max_abs <= 0.03, "max abs diff {} > 0.03", c.max_abs);
    assert!(pct >= 99.0, "argmax agreement {pct:.2} % < 99 %");
}

/// Reduced-scale (DCT 1/2) decoding on frames of the paper's size, 5306 x 3040, made by
/// upscaling the 17 Moorea photos with PIL (476 patches): its effect on argmax agreement must
/// stay >= 99 %. Measured: full decode 474/476 (99.58 %), DCT 1/2 473/476 (99.37 %); the DCT
/// path's max abs difference is not larger than the full decode's (the reduced IDCT is a
/// low-pass like the antialiasing bicubic it feeds), only a near-tie patch more flips.
#[test]
fn parity_dct_scaled_paper_size_frames() {
    let Some(images) = moorea_images("parity_dct_scaled_paper_size_frames") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let src: Vec<PathBuf> = images.clone();
    let mut args = vec![
        "-c".to_string(),
        "import sys\nfrom PIL import Image\nout = sys.argv[1]\nfor i, p in enumerate(sys.argv[2:]):\n    Image.open(p).convert('RGB').resize((5306, 3040), Image.BICUBIC).save(f'{out}/frame{i:02}.jpg', quality=92)\n".to_string(),
        dir.path().to_str().unwrap().to_string(),
    ];
    args.extend(src.iter().map(|p| p.to_str().unwrap().to_string()));
    run_python(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let frames: Vec<PathBuf> = (0..src.len())
        .map(|i| dir.path().join(format!("frame{i:02}.jpg")))
        .collect();
    let m = model("mobilenetv3_small");
    let theirs = research(&m, &frames);
    let mut full_cfg = InferenceConfig::paper_default(&m);
    full_cfg.dct_scaling = false;
    let full = run_ours(full_cfg, &frames);
    let scaled = run_ours(InferenceConfig::paper_default(&m), &frames);
    assert!(full.iter().all(|a| a.decode_scale == 1));
    assert!(
        scaled.iter().all(|a| a.decode_scale == 2),
        "5306x3040 at 4x7 decodes at 1/2"
    );
    let cf = compare(&full, &theirs);
    let cs = compare(&scaled, &theirs);
    let pf = 100.0 * cf.agree as f64 / cf.total as f64;
    let ps = 100.0 * cs.agree as f64 / cs.total as f64;
    println!(
        "parity (5306x3040, {} frames, {} patches): full decode max abs diff {:.5}, argmax {pf:.2} %; DCT 1/2 decode max abs diff {:.5}, argmax {ps:.2} %",
        frames.len(),
        cf.total,
        cf.max_abs,
        cs.max_abs
    );
    assert!(
        cf.max_abs <= 0.03 && pf >= 99.0,
        "full decode: {} / {pf:.2} %",
        cf.max_abs
    );
    assert!(
        ps >= 99.0,
        "DCT-scaled decode argmax agreement {ps:.2} % < 99 %"
    );
}
