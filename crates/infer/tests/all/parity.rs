//! Parity with the research pipeline on real reef images: the Python path of the research code
//! (`scripts/research_infer.py`: PIL decode, `img_to_grid`'s `np.array_split` cells, PIL
//! BICUBIC, ImageNet normalization, onnxruntime) against rgs-infer, on the committed TRAINED
//! models of `models/` (a random-weight model gives near-constant outputs that hide a
//! misplaced cell). Prints max abs difference and argmax agreement.

use crate::common;

use common::{committed_model, moorea_images, run_python};
use rgs_infer::{Engine, FrameAnalysis, InferenceConfig};
use std::path::{Path, PathBuf};

fn research(model: &Path, images: &[PathBuf]) -> Vec<Vec<Vec<f32>>> {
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
    /// classes that are the argmax of some patch of the reference
    classes_seen: usize,
    /// largest minus smallest reference probability of any one class over all patches
    spread: f32,
}

fn compare(ours: &[FrameAnalysis], theirs: &[Vec<Vec<f32>>]) -> Compare {
    let mut c = Compare {
        max_abs: 0.0,
        agree: 0,
        total: 0,
        classes_seen: 0,
        spread: 0.0,
    };
    let mut seen = std::collections::BTreeSet::new();
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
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
            seen.insert(qa);
            for (k, &v) in q.iter().enumerate().take(3) {
                lo[k] = lo[k].min(v);
                hi[k] = hi[k].max(v);
            }
        }
    }
    c.classes_seen = seen.len();
    c.spread = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f32::max);
    c
}

impl Compare {
    fn agreement_pct(&self) -> f64 {
        100.0 * self.agree as f64 / self.total.max(1) as f64
    }

    /// The reference outputs are those of a trained model, not near-constant ones: at least
    /// two classes win somewhere and some class probability moves by more than 0.5 over the
    /// patches (a misplaced cell must be able to show).
    fn assert_informative(&self, what: &str) {
        assert!(
            self.classes_seen >= 2 && self.spread > 0.5,
            "{what}: the reference outputs barely vary ({} classes win, spread {:.3}): not a trained model",
            self.classes_seen,
            self.spread
        );
    }
}

fn run_ours(cfg: InferenceConfig, images: &[PathBuf]) -> Vec<FrameAnalysis> {
    let mut engine = Engine::new(cfg).expect("engine");
    images
        .iter()
        .map(|p| engine.analyze(p).unwrap_or_else(|e| panic!("{e}")))
        .collect()
}

/// Full-resolution decoding of every Moorea photo (1880-1972 px: 4 x 7 cells of ~270 x 490 are
/// too small for DCT scaling at 256 x 256, so this is the exact path), through a committed
/// trained model.
///
/// Tolerance: both sides run the same float32 graph on the same ONNX Runtime version and cut
/// the same cells; the only input differences are the 8-bit bicubic resampling (PIL's and
/// fast_image_resize's fixed-point Catmull-Rom round a few values differently, by one level =
/// 0.017 after normalization) and the JPEG IDCT (libjpeg-turbo vs zune-jpeg, +-1-4 levels on a
/// few % of the pixels). 0.03 in probability and >= 99 % argmax agreement hold for those; the
/// old tiling (cell k at k * floor(W / cols)) moved these models' probabilities by up to 0.16
/// and flipped 6 % of the argmaxes, and a wrong channel order, bilinear resize or missing
/// normalization move them further.
fn parity_on_moorea(test: &str, model: &str) {
    let Some(images) = moorea_images(test) else {
        return;
    };
    let m = committed_model(model);
    let ours = run_ours(InferenceConfig::paper_default(&m), &images);
    assert!(ours.iter().all(|a| a.decode_scale == 1));
    let theirs = research(&m, &images);
    let c = compare(&ours, &theirs);
    let pct = c.agreement_pct();
    println!(
        "parity {model} (full resolution, {} Moorea photos, {} patches): max abs diff {:.5}, argmax agreement {}/{} = {pct:.2} % (reference: {} classes win, spread {:.3})",
        images.len(),
        c.total,
        c.max_abs,
        c.agree,
        c.total,
        c.classes_seen,
        c.spread
    );
    assert_eq!(c.total, 28 * images.len(), "every photo, every cell");
    c.assert_informative(model);
    assert!(
        c.max_abs <= 0.03,
        "{model}: max abs diff {} > 0.03",
        c.max_abs
    );
    assert!(pct >= 99.0, "{model}: argmax agreement {pct:.2} % < 99 %");
}

#[test]
fn parity_full_resolution_moorea_mobilenet_v3() {
    parity_on_moorea(
        "parity_full_resolution_moorea_mobilenet_v3",
        "mnv3s-human-patch",
    );
}

#[test]
fn parity_full_resolution_moorea_efficientnet_lite0() {
    parity_on_moorea(
        "parity_full_resolution_moorea_efficientnet_lite0",
        "effnet-lite0-human-patch",
    );
}

/// Reduced-scale (DCT 1/2) decoding: the 17 Moorea photos upscaled with PIL to 5303 x 3043, the
/// paper's frame size give or take a few pixels so that neither side divides evenly
/// (5303 = 7 * 757 + 4, 3043 = 4 * 760 + 3: the `np.array_split` offsets move cells by up to
/// 4 px against k * floor(W / cols), and the half-scale decode is 2652 x 1522, rounded up). The
/// cells are defined on the full-resolution frame and mapped onto the half-scale decode at
/// exactly 1/2 with sub-pixel precision. Both decodes must meet the Moorea tolerance. Measured
/// with the ratio 2652 / 5303 instead of 1/2 (cells shifted by up to 0.4 reduced pixels on the
/// right and bottom): DCT max abs diff 0.037, argmax 98.1 %; with 1/2: 0.010, 99.8 %.
#[test]
fn parity_dct_scaled_uneven_paper_size_frames() {
    let Some(images) = moorea_images("parity_dct_scaled_uneven_paper_size_frames") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mut args = vec![
        "-c".to_string(),
        "import sys\nfrom PIL import Image\nout = sys.argv[1]\nfor i, p in enumerate(sys.argv[2:]):\n    Image.open(p).convert('RGB').resize((5303, 3043), Image.BICUBIC).save(f'{out}/frame{i:02}.jpg', quality=92)\n".to_string(),
        dir.path().to_str().unwrap().to_string(),
    ];
    args.extend(images.iter().map(|p| p.to_str().unwrap().to_string()));
    run_python(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let frames: Vec<PathBuf> = (0..images.len())
        .map(|i| dir.path().join(format!("frame{i:02}.jpg")))
        .collect();
    let m = committed_model("mnv3s-human-patch");
    let theirs = research(&m, &frames);
    let mut full_cfg = InferenceConfig::paper_default(&m);
    full_cfg.dct_scaling = false;
    let full = run_ours(full_cfg, &frames);
    let scaled = run_ours(InferenceConfig::paper_default(&m), &frames);
    assert!(full.iter().all(|a| a.decode_scale == 1));
    assert!(
        scaled.iter().all(|a| a.decode_scale == 2),
        "5303x3043 at 4x7 decodes at 1/2"
    );
    let cf = compare(&full, &theirs);
    let cs = compare(&scaled, &theirs);
    let (pf, ps) = (cf.agreement_pct(), cs.agreement_pct());
    println!(
        "parity mnv3s-human-patch (5303x3043, {} frames, {} patches): full decode max abs diff {:.5}, argmax {pf:.2} %; DCT 1/2 decode max abs diff {:.5}, argmax {ps:.2} %",
        frames.len(),
        cf.total,
        cf.max_abs,
        cs.max_abs
    );
    assert_eq!(cf.total, 28 * frames.len());
    cf.assert_informative("mnv3s-human-patch on 5303x3043");
    assert!(
        cf.max_abs <= 0.03 && pf >= 99.0,
        "full decode: {} / {pf:.2} %",
        cf.max_abs
    );
    assert!(
        cs.max_abs <= 0.03 && ps >= 99.0,
        "DCT-scaled decode: {} / {ps:.2} %",
        cs.max_abs
    );
}
