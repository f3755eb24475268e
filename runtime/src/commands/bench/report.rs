//! What `rgs bench` prints: per-stage median and p95, frames/s sequential and pipelined, the
//! limits of decode and model, peak RSS, and the Python research path beside them.

use rgs_infer::StageTimings;
use serde::Serialize;
use std::path::PathBuf;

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
    /// From per-frame timings.
    pub fn of(t: &[StageTimings]) -> Self {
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
