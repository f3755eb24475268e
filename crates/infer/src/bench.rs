//! The benchmark behind `rgs bench`: per-stage median and p95 (read, decode,
//! tile+resize+normalize, inference, total), frames/s sequential and pipelined, the model's
//! own inference time, peak RSS, the provider, and the Python research path on the same frames
//! and model, measured in the same run, as a ratio.

use crate::config::InferenceConfig;
use crate::engine::{Engine, StageTimings};
use crate::error::InferError;
use crate::pipeline::PipelineOptions;
use serde::Serialize;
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
    /// Frames in flight in the pipeline (default: workers + 2).
    pub depth: Option<usize>,
}

impl Default for BenchOptions {
    fn default() -> Self {
        Self {
            passes: 3,
            python: true,
            compare_dct: true,
            workers: None,
            depth: None,
        }
    }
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

/// Median and 95th percentile in milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Stat {
    /// Median.
    pub median_ms: f64,
    /// 95th percentile (nearest rank).
    pub p95_ms: f64,
}

impl Stat {
    /// From samples (empty: zeros).
    pub fn of(samples: &[f64]) -> Self {
        if samples.is_empty() {
            return Self::default();
        }
        let mut v = samples.to_vec();
        v.sort_by(f64::total_cmp);
        let rank = |q: f64| v[(((v.len() as f64) * q).ceil() as usize).clamp(1, v.len()) - 1];
        let median = if v.len() % 2 == 1 {
            v[v.len() / 2]
        } else {
            (v[v.len() / 2 - 1] + v[v.len() / 2]) / 2.0
        };
        Self {
            median_ms: median,
            p95_ms: rank(0.95),
        }
    }
}

/// Per-stage statistics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StageStats {
    /// Reading the file.
    pub read: Stat,
    /// Decoding.
    pub decode: Stat,
    /// Tile + resize + normalize.
    pub preprocess: Stat,
    /// Inference (run + softmax).
    pub inference: Stat,
    /// End to end.
    pub total: Stat,
}

impl StageStats {
    fn of(t: &[StageTimings]) -> Self {
        let pick = |f: fn(&StageTimings) -> f64| Stat::of(&t.iter().map(f).collect::<Vec<_>>());
        Self {
            read: pick(|s| s.read_ms),
            decode: pick(|s| s.decode_ms),
            preprocess: pick(|s| s.preprocess_ms),
            inference: pick(|s| s.inference_ms),
            total: pick(|s| s.total_ms),
        }
    }
}

/// The Python research path's figures.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PythonStats {
    /// PIL decode.
    pub decode: Stat,
    /// Crop + PIL BICUBIC + normalize + stack.
    pub preprocess: Stat,
    /// onnxruntime run + softmax.
    pub inference: Stat,
    /// End to end.
    pub total: Stat,
    /// Frames per second (1000 / median total).
    pub frames_per_s: f64,
    /// Peak RSS of the Python process in MiB.
    pub peak_rss_mib: f64,
}

/// Everything `rgs bench` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchReport {
    /// Model file.
    pub model: PathBuf,
    /// Frames directory.
    pub frames_dir: PathBuf,
    /// Number of frames.
    pub frames: usize,
    /// Width x height of the first frame.
    pub frame_size: (u32, u32),
    /// Patches per frame.
    pub batch: usize,
    /// Execution provider in use.
    pub provider: String,
    /// ONNX Runtime intra-op threads (0 = ONNX Runtime's default).
    pub threads: usize,
    /// Whether DCT-scaled decoding was on, and the scale used on the first frame.
    pub dct_scaling: bool,
    /// Decode scale denominator of the first frame.
    pub decode_scale: u32,
    /// Sequential per-stage statistics.
    pub stages: StageStats,
    /// Sequential frames/s (1000 / median total).
    pub frames_per_s: f64,
    /// Pipelined frames/s (decode workers ahead of the model), wall clock.
    pub pipelined_frames_per_s: f64,
    /// Decode workers of the pipeline.
    pub pipeline_workers: usize,
    /// Input tensors in circulation (frames in flight) in the pipeline.
    pub pipeline_depth: usize,
    /// Per-frame latency in the pipeline: from the start of its read to its analysis.
    pub pipelined_latency: Stat,
    /// Pipelined frames/s over sequential frames/s.
    pub pipelined_over_sequential: f64,
    /// The model alone (session.run on a prepared tensor).
    pub model_only: Stat,
    /// Median end-to-end / median model-only.
    pub end_to_end_over_model: f64,
    /// Pipelined wall time per frame / median model-only.
    pub pipelined_over_model: f64,
    /// Cores the decode limit was measured on.
    pub cores: usize,
    /// The decode limit: frames/s of read + decode + preprocess alone, on every core.
    pub decode_limit_frames_per_s: f64,
    /// The model limit: frames/s of the model alone (1000 / median model-only).
    pub model_limit_frames_per_s: f64,
    /// Pipelined frames/s as a fraction of the smaller limit.
    pub pipelined_of_limit: f64,
    /// What decode and model together allow when they share the same cores (CPU provider):
    /// `1 / (1/decode + 1/model)`, each limit measured on every core.
    pub shared_cores_limit_frames_per_s: f64,
    /// Peak RSS of this process in MiB (VmHWM).
    pub peak_rss_mib: f64,
    /// The other decode choice (DCT scaling toggled): its decode and total statistics.
    pub other_decode: Option<(bool, Stat, Stat)>,
    /// The Python research path on the same frames and model.
    pub python: Option<PythonStats>,
    /// Python median total / our median total.
    pub speedup_vs_python: Option<f64>,
    /// Python median total / our pipelined wall time per frame.
    pub pipelined_speedup_vs_python: Option<f64>,
}

/// JPEG/PNG/TIFF files of a directory, sorted.
pub fn list_frames(dir: &Path) -> Result<Vec<PathBuf>, InferError> {
    let rd = std::fs::read_dir(dir)
        .map_err(|e| InferError::Tool(format!("frames directory {}: {e}", dir.display())))?;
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
        return Err(InferError::Tool(format!(
            "frames directory {} has no JPEG/PNG/TIFF files",
            dir.display()
        )));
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

/// Makes `count` frames of `width x height` (JPEG quality 92) from source photos, by PIL
/// BICUBIC upscaling (cycling through the sources), into `out_dir`. Needs the project Python.
pub fn make_frames(
    sources: &[PathBuf],
    out_dir: &Path,
    count: usize,
    width: u32,
    height: u32,
) -> Result<Vec<PathBuf>, InferError> {
    std::fs::create_dir_all(out_dir)
        .map_err(|e| InferError::Tool(format!("{}: {e}", out_dir.display())))?;
    let code = "import sys\nfrom PIL import Image\nout, n, w, h = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])\nsrc = sys.argv[5:]\nfor i in range(n):\n    Image.open(src[i % len(src)]).convert('RGB').resize((w, h), Image.BICUBIC).save(f'{out}/frame{i:03}.jpg', quality=92)\n";
    let mut args: Vec<String> = vec![
        "-c".into(),
        code.into(),
        out_dir.to_string_lossy().into(),
        count.to_string(),
        width.to_string(),
        height.to_string(),
    ];
    args.extend(sources.iter().map(|p| p.to_string_lossy().to_string()));
    run_python(&args)?;
    Ok((0..count)
        .map(|i| out_dir.join(format!("frame{i:03}.jpg")))
        .collect())
}

fn run_python(args: &[String]) -> Result<String, InferError> {
    let py = crate::python::interpreter()?;
    let out = std::process::Command::new(&py)
        .args(args)
        .output()
        .map_err(|e| InferError::Tool(format!("starting {}: {e}", py.display())))?;
    if !out.status.success() {
        return Err(InferError::Tool(format!(
            "{} failed ({}): {}",
            py.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr)
        )));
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
) -> Result<SequentialRun, InferError> {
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

/// Runs the benchmark.
pub fn run(
    cfg: &InferenceConfig,
    frames_dir: &Path,
    opts: &BenchOptions,
) -> Result<BenchReport, InferError> {
    run_observed(cfg, frames_dir, opts, &mut |_| {})
}

/// Runs the benchmark, telling `observe` each stage and unit done (for a progress display).
pub fn run_observed(
    cfg: &InferenceConfig,
    frames_dir: &Path,
    opts: &BenchOptions,
    observe: &mut dyn FnMut(BenchStep),
) -> Result<BenchReport, InferError> {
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
        return Err(e);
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

fn python_stats(
    cfg: &InferenceConfig,
    frames: &[PathBuf],
    passes: usize,
) -> Result<PythonStats, InferError> {
    let f3 = |v: &[f32; 3]| {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    let mut args: Vec<String> = vec![
        crate::python::script("research_infer.py")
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
    let v: serde_json::Value = serde_json::from_str(&out)
        .map_err(|e| InferError::Tool(format!("research_infer.py output: {e}")))?;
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

impl std::fmt::Display for BenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let row = |f: &mut std::fmt::Formatter<'_>, name: &str, s: Stat| {
            writeln!(f, "  {name:<26} {:>9.1} {:>9.1}", s.median_ms, s.p95_ms)
        };
        writeln!(
            f,
            "rgs bench: {} frames {}x{} from {}, {} patches/frame, model {}",
            self.frames,
            self.frame_size.0,
            self.frame_size.1,
            self.frames_dir.display(),
            self.batch,
            self.model.display()
        )?;
        writeln!(
            f,
            "provider {}, ORT threads {}, DCT-scaled decode {} (scale 1/{})",
            self.provider,
            if self.threads == 0 {
                "default".to_string()
            } else {
                self.threads.to_string()
            },
            if self.dct_scaling { "on" } else { "off" },
            self.decode_scale
        )?;
        writeln!(f, "  {:<26} {:>9} {:>9}", "stage (ms)", "median", "p95")?;
        row(f, "read", self.stages.read)?;
        row(f, "decode", self.stages.decode)?;
        row(f, "tile+resize+normalize", self.stages.preprocess)?;
        row(f, "inference", self.stages.inference)?;
        row(f, "total", self.stages.total)?;
        row(f, "model alone (session.run)", self.model_only)?;
        writeln!(
            f,
            "frames/s: {:.2} sequential, {:.2} pipelined; end-to-end / model alone: {:.2}x sequential, {:.2}x pipelined",
            self.frames_per_s,
            self.pipelined_frames_per_s,
            self.end_to_end_over_model,
            self.pipelined_over_model
        )?;
        writeln!(
            f,
            "pipeline: {} decode workers, {} frames in flight; pipelined / sequential {:.2}x (target 1.40x); per-frame latency median {:.1} ms, p95 {:.1} ms (sequential {:.1} ms)",
            self.pipeline_workers,
            self.pipeline_depth,
            self.pipelined_over_sequential,
            self.pipelined_latency.median_ms,
            self.pipelined_latency.p95_ms,
            self.stages.total.median_ms
        )?;
        writeln!(
            f,
            "limits: decode (read + decode + preprocess, {} cores) {:.2} frames/s, model alone {:.2} frames/s; pipelined {:.2} frames/s = {:.0}% of the smaller",
            self.cores,
            self.decode_limit_frames_per_s,
            self.model_limit_frames_per_s,
            self.pipelined_frames_per_s,
            self.pipelined_of_limit * 100.0
        )?;
        writeln!(
            f,
            "  (target 85%; decode and model sharing the same {} cores allow at most {:.2} frames/s = {:.0}% of the smaller)",
            self.cores,
            self.shared_cores_limit_frames_per_s,
            self.shared_cores_limit_frames_per_s
                / self
                    .decode_limit_frames_per_s
                    .min(self.model_limit_frames_per_s)
                * 100.0
        )?;
        writeln!(f, "peak RSS: {:.0} MiB", self.peak_rss_mib)?;
        if let Some((on, d, t)) = self.other_decode {
            writeln!(
                f,
                "with DCT-scaled decode {}: decode median {:.1} ms, total median {:.1} ms",
                if on { "on" } else { "off" },
                d.median_ms,
                t.median_ms
            )?;
        }
        if let Some(p) = &self.python {
            writeln!(
                f,
                "Python research path (PIL + onnxruntime), same frames and model, same run:"
            )?;
            row(f, "decode", p.decode)?;
            row(f, "crop+resize+normalize", p.preprocess)?;
            row(f, "inference", p.inference)?;
            row(f, "total", p.total)?;
            writeln!(
                f,
                "  frames/s {:.2}, peak RSS {:.0} MiB",
                p.frames_per_s, p.peak_rss_mib
            )?;
        }
        if let (Some(s), Some(sp)) = (self.speedup_vs_python, self.pipelined_speedup_vs_python) {
            writeln!(
                f,
                "speed-up vs Python: {s:.2}x sequential, {sp:.2}x pipelined"
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::Stat;

    #[test]
    fn median_and_p95() {
        let s = Stat::of(&[5.0, 1.0, 3.0, 2.0, 4.0]);
        assert_eq!(s.median_ms, 3.0);
        assert_eq!(s.p95_ms, 5.0);
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        let s = Stat::of(&v);
        assert_eq!(s.median_ms, 50.5);
        assert_eq!(s.p95_ms, 95.0);
        assert_eq!(Stat::of(&[]), Stat::default());
    }
}
