//! `cargo run --release -p rgs-infer --example bench -- [FRAMES_DIR] [--model M] [--frames N]
//! [--threads T] [--passes P] [--no-python]`
//!
//! Without FRAMES_DIR: makes N (default 8) 5306 x 3040 JPEG frames (the paper's frame size) by
//! upscaling the Moorea photos of `../shared/data` with PIL into a temp dir. Without `--model`:
//! generates the MobileNetV3-small-shaped test model. Then prints [`rgs_infer::bench::run`].

use rgs_infer::InferenceConfig;
use rgs_infer::bench::{BenchOptions, make_frames, run};
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mut frames_dir: Option<PathBuf> = None;
    let mut model: Option<PathBuf> = None;
    let mut count = 8usize;
    let mut threads = 0usize;
    let mut opts = BenchOptions::default();
    let mut dct = true;
    while let Some(a) = args.next() {
        match a.as_str() {
            "--model" => model = args.next().map(PathBuf::from),
            "--frames" => count = args.next().ok_or("--frames N")?.parse()?,
            "--threads" => threads = args.next().ok_or("--threads T")?.parse()?,
            "--passes" => opts.passes = args.next().ok_or("--passes P")?.parse()?,
            "--no-python" => opts.python = false,
            "--no-dct" => dct = false,
            other => frames_dir = Some(PathBuf::from(other)),
        }
    }
    let tmp = std::env::temp_dir().join(format!("rgs-bench-{}", std::process::id()));
    let model = match model {
        Some(m) => m,
        None => {
            std::fs::create_dir_all(&tmp)?;
            let py = rgs_infer::python::interpreter()?;
            let script = rgs_infer::python::script("gen_models.py");
            let st = std::process::Command::new(py)
                .arg(script)
                .arg(&tmp)
                .arg("mobilenetv3_small")
                .status()?;
            if !st.success() {
                return Err("gen_models.py failed".into());
            }
            tmp.join("mobilenetv3_small.onnx")
        }
    };
    let frames_dir = match frames_dir {
        Some(d) => d,
        None => {
            let src =
                rgs_infer::python::workspace_root().join("../shared/data/moorea-mcr-lter/images");
            let sources = rgs_infer::bench::list_frames(&src)?;
            let dir = tmp.join("frames");
            eprintln!(
                "making {count} 5306x3040 frames from {} into {}",
                src.display(),
                dir.display()
            );
            make_frames(&sources, &dir, count, 5306, 3040)?;
            dir
        }
    };
    let mut cfg = InferenceConfig::paper_default(&model);
    cfg.threads = threads;
    cfg.dct_scaling = dct;
    let report = run(&cfg, &frames_dir, &opts)?;
    println!("{report}");
    if tmp.exists() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    Ok(())
}
