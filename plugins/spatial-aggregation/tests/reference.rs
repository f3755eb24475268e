//! The plugin's network against a numpy reference of the same network with
//! random weights: weights made by `tools/make_weights.py` (PyTorch-like key
//! layout, .npz), converted by `tools/convert_weights.py` (the shipped tool),
//! read by the plugin; outputs compared with `tools/reference.py`.
//! Runs through the project's Python (`RGS_PYTHON`, else `.venv/bin/python`).

use rgs_policy_sdk::{Asset, Camera, FrameAnalysis, Level, Policy};
use rgs_policy_spatial_aggregation::{SpatialAggregation, net::Net, weights};
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("RGS_PYTHON") {
        return PathBuf::from(p);
    }
    let venv = root().join("../../.venv/bin/python");
    assert!(
        venv.exists(),
        "no Python for the reference test: RGS_PYTHON is unset and {} does not exist; run `cargo xtask setup`",
        venv.display()
    );
    venv
}

fn py(args: &[&std::ffi::OsStr]) -> String {
    let out = Command::new(python())
        .args(args)
        .output()
        .expect("python starts");
    assert!(
        out.status.success(),
        "python {:?} failed: {}",
        args,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).to_string()
}

fn tool(name: &str) -> PathBuf {
    root().join("tools").join(name)
}

fn convert(dir: &Path, seed: u32) -> Vec<u8> {
    let npz = dir.join(format!("w{seed}.npz"));
    let rgsw = dir.join(format!("w{seed}.rgsw"));
    py(&[
        tool("make_weights.py").as_os_str(),
        "random".as_ref(),
        seed.to_string().as_ref(),
        npz.as_os_str(),
    ]);
    py(&[
        tool("convert_weights.py").as_os_str(),
        npz.as_os_str(),
        rgsw.as_os_str(),
    ]);
    std::fs::read(&rgsw).expect("converted asset")
}

#[test]
fn network_matches_numpy_reference() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut rng = 0x9E3779B97F4A7C15u64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 11) as f64 / (1u64 << 53) as f64
    };
    for seed in [1u32, 2, 3] {
        let bytes = convert(dir.path(), seed);
        let net = Net::from_tensors(&weights::parse(&bytes).expect("asset parses")).expect("net");
        // Grids of several shapes: softmax-like probability triples per patch.
        let mut grids = Vec::new();
        for &(rows, cols) in &[(4usize, 7usize), (1, 1), (3, 5), (6, 2)] {
            let hw = rows * cols;
            let mut g = vec![0.0f32; 3 * hw];
            for p in 0..hw {
                let a: Vec<f64> = (0..3).map(|_| next() * 4.0).map(f64::exp).collect();
                let s: f64 = a.iter().sum();
                for ch in 0..3 {
                    g[ch * hw + p] = (a[ch] / s) as f32;
                }
            }
            grids.push((rows, cols, g));
        }
        let json: Vec<serde_json::Value> = grids
            .iter()
            .map(|(r, c, g)| serde_json::json!({"rows": r, "cols": c, "grid": g}))
            .collect();
        let gpath = dir.path().join("grids.json");
        std::fs::write(&gpath, serde_json::to_string(&json).expect("json")).expect("write");
        let rgsw = dir.path().join(format!("w{seed}.rgsw"));
        let out = py(&[
            tool("reference.py").as_os_str(),
            rgsw.as_os_str(),
            gpath.as_os_str(),
        ]);
        let want: Vec<f64> = serde_json::from_str(out.trim()).expect("reference output");
        for ((r, c, g), w) in grids.iter().zip(&want) {
            let got = net.forward(g, *r, *c).expect("forward");
            println!("seed {seed} grid {r}x{c}: plugin {got:.7} numpy {w:.7}");
            assert!(
                (f64::from(got) - w).abs() < 1e-5,
                "seed {seed}, {r}x{c}: plugin {got} vs numpy {w}"
            );
        }
    }
}

#[test]
fn rust_writer_and_python_tool_write_the_same_bytes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bytes = convert(dir.path(), 7);
    let t = weights::parse(&bytes).expect("parses");
    assert_eq!(weights::write(&t), bytes);
}

#[test]
fn policy_decides_from_the_asset() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bytes = convert(dir.path(), 4);
    let mut p = SpatialAggregation::init(
        "",
        vec![Asset {
            name: "weights".into(),
            bytes,
        }],
    )
    .expect("init");
    let probs: Vec<f32> = (0..28).flat_map(|_| [0.1f32, 0.1, 0.8]).collect();
    let frame = FrameAnalysis {
        frame_index: 0,
        timestamp_ns: None,
        level: Level::Patch,
        classes: vec!["no_deploy".into(), "coral".into(), "deploy".into()],
        alpha: Some(0.3),
        cameras: vec![Camera {
            id: "port-0".into(),
            side: "port".into(),
            rows: 4,
            cols: 7,
            probs,
        }],
    };
    let scores = p.camera_scores(&frame).expect("scores");
    let d = p.decide(&frame).expect("decides");
    assert_eq!(d.score, scores[0].clamp(0.0, 1.0));
    assert_eq!(d.deploy, d.score > 0.3);
    assert_eq!(d.coverage, Some(0.0));
}

#[test]
fn malformed_assets_are_refused_with_the_reason() {
    let e = weights::parse(b"NOPE").unwrap_err().to_string();
    assert!(e.contains("magic"), "{e}");
    let e = weights::parse(b"RGSW\x01\0\0\0\x01\0\0\0\x05\0conv1")
        .unwrap_err()
        .to_string();
    assert!(e.contains("truncated"), "{e}");
    let dir = tempfile::tempdir().expect("tempdir");
    let bytes = convert(dir.path(), 5);
    let mut t = weights::parse(&bytes).expect("parses");
    t.get_mut("fc2.weight").expect("fc2").dims = vec![128, 64];
    let e = Net::from_tensors(&t).unwrap_err().to_string();
    assert!(e.contains("fc2.weight") && e.contains("shape"), "{e}");
    let e = SpatialAggregation::init("", vec![])
        .unwrap_err()
        .to_string();
    assert!(e.contains("weights"), "{e}");
}
