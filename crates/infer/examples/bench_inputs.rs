//! `cargo run -p rgs-infer --example bench_inputs -- OUT_DIR [--frames N] [--model M]`
//!
//! Makes what `rgs bench` is measured on: N (default 8) 5306 x 3040 JPEG frames (the paper's
//! frame size, quality 92) by upscaling the Moorea photos of `../shared/data` with PIL
//! BICUBIC into `OUT_DIR/frames`, and, without `--model`, the MobileNetV3-small-shaped test
//! model into `OUT_DIR`. Then prints the `rgs bench` command that measures them.

use std::path::{Path, PathBuf};
use std::process::Command;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mut out: Option<PathBuf> = None;
    let mut model: Option<PathBuf> = None;
    let mut count = 8usize;
    while let Some(a) = args.next() {
        match a.as_str() {
            "--model" => model = Some(args.next().ok_or("--model M")?.into()),
            "--frames" => count = args.next().ok_or("--frames N")?.parse()?,
            other => out = Some(PathBuf::from(other)),
        }
    }
    let out = out.ok_or("usage: bench_inputs OUT_DIR [--frames N] [--model M]")?;
    std::fs::create_dir_all(&out)?;
    let py = rgs_infer::python::interpreter()?;
    let model = match model {
        Some(m) => m,
        None => {
            let script = rgs_infer::python::script("gen_models.py");
            let st = Command::new(&py)
                .arg(script)
                .arg(&out)
                .arg("mobilenetv3_small")
                .status()?;
            if !st.success() {
                return Err("gen_models.py failed".into());
            }
            out.join("mobilenetv3_small.onnx")
        }
    };
    let src = rgs_infer::python::workspace_root().join("../shared/data/moorea-mcr-lter/images");
    let sources = jpegs(&src)?;
    let frames = out.join("frames");
    eprintln!(
        "making {count} 5306x3040 frames from {} into {}",
        src.display(),
        frames.display()
    );
    make_frames(&py, &sources, &frames, count, 5306, 3040)?;
    println!("rgs bench --model {} {}", model.display(), frames.display());
    Ok(())
}

/// The JPEGs of a directory, sorted.
fn jpegs(dir: &Path) -> Result<Vec<PathBuf>, Box<dyn std::error::Error>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.extension()
                .and_then(|x| x.to_str())
                .is_some_and(|x| matches!(x.to_ascii_lowercase().as_str(), "jpg" | "jpeg"))
        })
        .collect();
    v.sort();
    if v.is_empty() {
        return Err(format!("{} has no JPEG files", dir.display()).into());
    }
    Ok(v)
}

/// Makes `count` frames of `width x height` (JPEG quality 92) from source photos, by PIL
/// BICUBIC upscaling (cycling through the sources), into `out_dir`.
fn make_frames(
    py: &Path,
    sources: &[PathBuf],
    out_dir: &Path,
    count: usize,
    width: u32,
    height: u32,
) -> Result<(), Box<dyn std::error::Error>> {
    std::fs::create_dir_all(out_dir).map_err(|e| format!("{}: {e}", out_dir.display()))?;
    let code = "import sys\nfrom PIL import Image\nout, n, w, h = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])\nsrc = sys.argv[5:]\nfor i in range(n):\n    Image.open(src[i % len(src)]).convert('RGB').resize((w, h), Image.BICUBIC).save(f'{out}/frame{i:03}.jpg', quality=92)\n";
    let st = Command::new(py)
        .arg("-c")
        .arg(code)
        .arg(out_dir)
        .arg(count.to_string())
        .arg(width.to_string())
        .arg(height.to_string())
        .args(sources)
        .status()?;
    if !st.success() {
        return Err(format!("{} failed making the frames ({st})", py.display()).into());
    }
    Ok(())
}
