//! The measurements of `rgs bench`: the frames sequentially and pipelined through one engine,
//! the model alone, the decode limit on every core, the other JPEG decode choice, and the
//! Python research path on the same frames and model, in the same run.

use super::report::{BenchReport, PythonStats, StageStats, Stat};
use anyhow::{Result, anyhow, bail};
use rgs_infer::{Engine, InferenceConfig, PipelineOptions, StageTimings};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What to measure.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BenchOptions {
    /// Passes over the frames (after one warm-up pass).
    pub passes: usize,
    /// Also run the Python research path (`scripts/research_infer.py`).
    pub python: bool,
    /// Also measure the other JPEG decode choice (DCT scaling on/off) for comparison.
    pub compare_dct: bool,
    /// Decode workers of the pipeline (default: the cores left after the model's threads).
    pub workers: Option<usize>,
    /// Frames in flight in the pipeline (default: workers + 1).
    pub depth: Option<usize>,
}

/// What the benchmark is doing, for a progress display.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BenchStep {
    /// A stage begins: `units` of `name` to go (0: not counted).
    Stage {
        /// What is measured (`frames, sequential`, ...).
        name: &'static str,
        /// How many units it counts.
        units: u64,
    },
    /// One unit of the current stage done.
    Done,
}

/// JPEG/PNG/TIFF files of a directory, sorted.
pub fn list_frames(dir: &Path) -> Result<Vec<PathBuf>> {
    let rd =
        std::fs::read_dir(dir).map_err(|e| anyhow!("frames directory {}: {e}", dir.display()))?;
    let mut v: Vec<PathBuf> = rd
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.extension().and_then(|x| x.to_str()).is_some_and(|x| {
                matches!(
                    x.to_ascii_lowercase().as_str(),
                    "jpg" | "jpeg" | "png" | "tif" | "tiff"
                )
            })
        })
        .collect();
    v.sort();
    if v.is_empty() {
        bail!(
            "frames directory {} has no JPEG/PNG/TIFF files",
            dir.display()
        );
    }
    Ok(v)
}

/// Peak resident set size of this process in MiB (Linux `VmHWM`; 0 elsewhere).
pub fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map_or(0.0, |kb| kb / 1024.0)
}

fn run_python(args: &[String]) -> Result<String> {
    let py = rgs_infer::python::interpreter()?;
    let out = std::process::Command::new(&py)
        .args(args)
        .output()
        .map_err(|e| anyhow!("starting {}: {e}", py.display()))?;
    if !out.status.success() {
        bail!(
            "{} failed ({}): {}",
            py.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(String::from_utf8_lossy(&out.stdout).to_string())
}

/// Timings of the measured passes, the decode scale and the size of the last frame.
type SequentialRun = (Vec<StageTimings>, u32, (u32, u32));

fn sequential(
    engine: &mut Engine,
    frames: &[PathBuf],
    passes: usize,
    observe: &mut dyn FnMut(BenchStep),
    name: &'static str,
) -> Result<SequentialRun> {
    let mut t = Vec::new();
    let mut scale = 1;
    let mut size = (0, 0);
    observe(BenchStep::Stage {
        name,
        units: ((passes + 1) * frames.len()) as u64,
    });
    for pass in 0..=passes {
        for f in frames {
            let a = engine.analyze(f)?;
            observe(BenchStep::Done);
            if pass > 0 {
                t.push(a.timings);
            }
            scale = a.decode_scale;
            size = (a.width, a.height);
        }
    }
    Ok((t, scale, size))
}

/// Runs the benchmark, telling `observe` each stage and unit done (for a progress display).
pub fn run(
    cfg: &InferenceConfig,
    frames_dir: &Path,
    opts: &BenchOptions,
    observe: &mut dyn FnMut(BenchStep),
) -> Result<BenchReport> {
    let frames = list_frames(frames_dir)?;
    let mut engine = Engine::new(cfg.clone())?;
    let (timings, decode_scale, frame_size) = sequential(
        &mut engine,
        &frames,
        opts.passes.max(1),
        observe,
        "frames, sequential",
    )?;
    let stages = StageStats::of(&timings);
    // pipelined: wall clock over all passes
    let mut options = PipelineOptions::for_engine(&engine);
    if let Some(w) = opts.workers {
        options.workers = w.max(1);
        options.depth = options.workers + 1;
    }
    if let Some(d) = opts.depth {
        options.depth = d.max(1);
    }
    let t = Instant::now();
    let mut n = 0usize;
    let mut first_err = None;
    let mut latency = Vec::new();
    let work: Vec<PathBuf> = (0..opts.passes.max(1))
        .flat_map(|_| frames.iter().cloned())
        .collect();
    observe(BenchStep::Stage {
        name: "frames, pipelined",
        units: work.len() as u64,
    });
    engine.analyze_all(work, options, |_, r| {
        n += 1;
        observe(BenchStep::Done);
        match r {
            Ok(a) => latency.push(a.analysis.timings.total_ms),
            Err(e) => {
                first_err.get_or_insert(e.into_infer());
            }
        }
        ControlFlow::Continue(())
    })?;
    if let Some(e) = first_err {
        return Err(e.into());
    }
    let pipelined_ms = t.elapsed().as_secs_f64() * 1e3 / n.max(1) as f64;
    observe(BenchStep::Stage {
        name: "model runs, model alone",
        units: 0,
    });
    let model_only = Stat::of(&engine.time_model_only(10 * opts.passes.max(1))?);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    observe(BenchStep::Stage {
        name: "frames, decode limit on every core",
        units: 0,
    });
    let decode_limit = engine.preparation_frames_per_s(&frames, cores, opts.passes.max(1))?;
    let model_limit = 1000.0 / model_only.median_ms;
    let other_decode = if opts.compare_dct {
        let mut other = cfg.clone();
        other.dct_scaling = !cfg.dct_scaling;
        let mut e2 = Engine::new(other)?;
        let (t2, _, _) = sequential(
            &mut e2,
            &frames,
            opts.passes.max(1),
            observe,
            "frames, the other decode choice",
        )?;
        let s2 = StageStats::of(&t2);
        Some((!cfg.dct_scaling, s2.decode, s2.total))
    } else {
        None
    };
    let python = if opts.python {
        observe(BenchStep::Stage {
            name: "frames, Python research path",
            units: 0,
        });
        Some(python_stats(cfg, &frames, opts.passes.max(1))?)
    } else {
        None
    };
    let ours = stages.total.median_ms;
    Ok(BenchReport {
        model: cfg.model_path.clone(),
        frames_dir: frames_dir.to_path_buf(),
        frames: frames.len(),
        frame_size,
        batch: cfg.batch(),
        provider: engine.provider().to_string(),
        threads: cfg.threads,
        dct_scaling: cfg.dct_scaling,
        decode_scale,
        stages,
        frames_per_s: 1000.0 / ours,
        pipelined_frames_per_s: 1000.0 / pipelined_ms,
        pipeline_workers: options.workers,
        pipeline_depth: options.depth,
        pipelined_latency: Stat::of(&latency),
        pipelined_over_sequential: ours / pipelined_ms,
        model_only,
        end_to_end_over_model: ours / model_only.median_ms,
        pipelined_over_model: pipelined_ms / model_only.median_ms,
        cores,
        decode_limit_frames_per_s: decode_limit,
        model_limit_frames_per_s: model_limit,
        pipelined_of_limit: (1000.0 / pipelined_ms) / decode_limit.min(model_limit),
        shared_cores_limit_frames_per_s: 1.0 / (1.0 / decode_limit + 1.0 / model_limit),
        peak_rss_mib: peak_rss_mib(),
        other_decode,
        speedup_vs_python: python.map(|p| p.total.median_ms / ours),
        pipelined_speedup_vs_python: python.map(|p| p.total.median_ms / pipelined_ms),
        python,
    })
}

fn python_stats(cfg: &InferenceConfig, frames: &[PathBuf], passes: usize) -> Result<PythonStats> {
    let f3 = |v: &[f32; 3]| {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    let mut args: Vec<String> = vec![
        rgs_infer::python::script("research_infer.py")
            .to_string_lossy()
            .into(),
        "--model".into(),
        cfg.model_path.to_string_lossy().into(),
        "--level".into(),
        cfg.level.as_str().into(),
        "--rows".into(),
        cfg.grid_rows.to_string(),
        "--cols".into(),
        cfg.grid_cols.to_string(),
        "--width".into(),
        cfg.input_width.to_string(),
        "--height".into(),
        cfg.input_height.to_string(),
        "--mean".into(),
        f3(&cfg.mean),
        "--std".into(),
        f3(&cfg.std),
        "--output".into(),
        cfg.output.as_str().into(),
        "--repeat".into(),
        (passes + 1).to_string(),
        "--no-probabilities".into(),
    ];
    args.extend(frames.iter().map(|p| p.to_string_lossy().to_string()));
    let out = run_python(&args)?;
    let v: serde_json::Value =
        serde_json::from_str(&out).map_err(|e| anyhow!("research_infer.py output: {e}"))?;
    let series = |k: &str| -> Vec<f64> {
        let all: Vec<f64> = v["timing_ms"][k]
            .as_array()
            .map(|a| a.iter().filter_map(|x| x.as_f64()).collect())
            .unwrap_or_default();
        // drop the warm-up pass
        all.into_iter().skip(frames.len()).collect()
    };
    let total = Stat::of(&series("total"));
    Ok(PythonStats {
        decode: Stat::of(&series("decode")),
        preprocess: Stat::of(&series("preprocess")),
        inference: Stat::of(&series("inference")),
        total,
        frames_per_s: 1000.0 / total.median_ms,
        peak_rss_mib: v["peak_rss_kib"].as_f64().unwrap_or(0.0) / 1024.0,
    })
}

#[cfg(test)]
mod tests {
    //! The benchmark runs end to end (Rust stages, pipelined, model alone, the other decode
    //! choice, the Python research path) and reports consistent figures. No timing is asserted.

    use super::*;
    use rgs_infer::{ProviderKind, ProviderSpec};

    /// An RGB test image (a smooth gradient with some structure) of the given size.
    fn write_test_image(path: &Path, width: u32, height: u32) {
        let img = image::RgbImage::from_fn(width, height, |x, y| {
            image::Rgb([
                (x * 255 / width.max(1)) as u8,
                (y * 255 / height.max(1)) as u8,
                ((x ^ y) & 0xff) as u8,
            ])
        });
        img.save(path).expect("writing a test image");
    }

    /// rgs-infer's generated `tiny` model (32 x 32 input) in `dir`, with its configuration
    /// (the paper's grid and classes, on the CPU).
    fn tiny_cfg(dir: &Path) -> InferenceConfig {
        let py = rgs_infer::python::interpreter().unwrap_or_else(|e| panic!("{e}"));
        let out = std::process::Command::new(py)
            .arg(rgs_infer::python::script("gen_models.py"))
            .arg(dir)
            .arg("tiny")
            .output()
            .expect("starting the project Python");
        assert!(
            out.status.success(),
            "gen_models.py failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let mut cfg = InferenceConfig::paper_default(dir.join("tiny.onnx"));
        cfg.input_width = 32;
        cfg.input_height = 32;
        cfg.providers = vec![ProviderSpec::new(ProviderKind::Cpu)];
        cfg
    }

    #[test]
    fn bench_reports_every_figure() {
        let dir = tempfile::tempdir().unwrap();
        for i in 0..3 {
            write_test_image(&dir.path().join(format!("f{i}.jpg")), 640 + 8 * i, 480);
        }
        std::fs::write(dir.path().join("notes.txt"), b"not a frame").unwrap();
        assert_eq!(list_frames(dir.path()).unwrap().len(), 3);
        let models = tempfile::tempdir().unwrap();
        let cfg = tiny_cfg(models.path());
        let opts = BenchOptions {
            passes: 1,
            python: true,
            compare_dct: true,
            workers: None,
            depth: None,
        };
        let mut stages = Vec::new();
        let r = run(&cfg, dir.path(), &opts, &mut |step| {
            if let BenchStep::Stage { name, .. } = step {
                stages.push(name);
            }
        })
        .expect("bench");
        println!("{r}");
        assert_eq!(
            stages,
            [
                "frames, sequential",
                "frames, pipelined",
                "model runs, model alone",
                "frames, decode limit on every core",
                "frames, the other decode choice",
                "frames, Python research path",
            ]
        );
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
        assert!(
            r.cores >= 1 && r.decode_limit_frames_per_s > 0.0 && r.model_limit_frames_per_s > 0.0
        );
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
        let msg = run(&cfg, empty.path(), &opts, &mut |_| {})
            .unwrap_err()
            .to_string();
        assert!(msg.contains("has no JPEG/PNG/TIFF files"), "{msg}");
    }
}
