//! The engine: one session, reused buffers, frames in, [`FrameAnalysis`] out. Several
//! frames in flight are [`crate::pipeline`]'s (which gives the engine `analyze_all` and
//! `analyze_pipelined`).

use crate::analysis::{Analysed, FrameAnalysis, PatchResult};
use crate::config::{InferenceConfig, Level, OutputKind, ProviderKind};
use crate::contract::{self, Finding, ModelInfo};
use crate::error::InferError;
use crate::prepare::{FrameInput, Prep, Prepared, ms};
use crate::preprocess::grid_cells;
use crate::runtime::{self, ProviderAttempt};
use ort::session::Session;
use ort::value::TensorRef;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A loaded model on its execution provider, with reused buffers.
pub struct Engine {
    cfg: InferenceConfig,
    session: Session,
    input_name: String,
    provider: ProviderKind,
    attempts: Vec<ProviderAttempt>,
    info: ModelInfo,
    findings: Vec<Finding>,
    prep: Prep,
    input: Vec<f32>,
}

impl std::fmt::Debug for Engine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Engine")
            .field("model", &self.cfg.model_path)
            .field("provider", &self.provider)
            .finish_non_exhaustive()
    }
}

impl Engine {
    /// Loads ONNX Runtime and the model, tries the providers in order, checks the contract
    /// (errors refuse the model; warnings are kept in [`Engine::findings`]).
    pub fn new(cfg: InferenceConfig) -> Result<Self, InferError> {
        cfg.validate()?;
        let (env, ort_path) = runtime::environment(cfg.dylib_path.as_deref())?;
        let bytes = contract::model_bytes(&cfg)?;
        let sha = contract::sha256_hex(&bytes);
        let built = runtime::build_session(env, &cfg, &bytes, &sha)?;
        let info =
            contract::model_info_from_session(&built.session, &cfg.model_path, sha, ort_path)?;
        let findings = contract::check_contract(&info, &cfg);
        for f in &findings {
            tracing::info!(model = %cfg.model_path.display(), "{f}");
        }
        let problems = contract::errors(&findings);
        if !problems.is_empty() {
            return Err(InferError::Contract {
                path: cfg.model_path.clone(),
                problems,
            });
        }
        let input_name = info.inputs[0].name.clone();
        let prep = Prep::new(&cfg);
        let input = vec![0.0f32; prep.item_len() * cfg.batch()];
        Ok(Self {
            session: built.session,
            provider: built.provider,
            attempts: built.attempts,
            input_name,
            info,
            findings,
            prep,
            input,
            cfg,
        })
    }

    /// The provider actually running the model.
    pub fn provider(&self) -> ProviderKind {
        self.provider
    }

    /// Every provider tried, with the failure reasons.
    pub fn provider_attempts(&self) -> &[ProviderAttempt] {
        &self.attempts
    }

    /// What the runtime sees of the model.
    pub fn model_info(&self) -> &ModelInfo {
        &self.info
    }

    /// Contract findings (warnings only; errors refused the model).
    pub fn findings(&self) -> &[Finding] {
        &self.findings
    }

    /// The configuration.
    pub fn config(&self) -> &InferenceConfig {
        &self.cfg
    }

    /// Analyses one frame.
    pub fn analyze(&mut self, path: &Path) -> Result<FrameAnalysis, InferError> {
        let mut input = std::mem::take(&mut self.input);
        let result = self
            .prep
            .prepare(path, &self.cfg, &mut input)
            .and_then(|p| self.infer(p, &input));
        self.input = input;
        result
    }

    /// Analyses an encoded frame already in memory (JPEG/PNG/TIFF bytes); `name` names it
    /// in errors and in the result.
    pub fn analyze_bytes(
        &mut self,
        name: &Path,
        bytes: &[u8],
    ) -> Result<FrameAnalysis, InferError> {
        self.analyze_input(name, FrameInput::Bytes(bytes))
    }

    /// Analyses raw interleaved RGB8 pixels (`width * height * 3` bytes).
    pub fn analyze_rgb(
        &mut self,
        name: &Path,
        width: u32,
        height: u32,
        rgb: &[u8],
    ) -> Result<FrameAnalysis, InferError> {
        self.analyze_input(name, FrameInput::Rgb { width, height, rgb })
    }

    fn analyze_input(
        &mut self,
        name: &Path,
        src: FrameInput<'_>,
    ) -> Result<FrameAnalysis, InferError> {
        let mut input = std::mem::take(&mut self.input);
        let result = self
            .prep
            .prepare_input(name, src, &self.cfg, &mut input)
            .and_then(|p| self.infer(p, &input));
        self.input = input;
        result
    }

    /// Analyses one frame and hands back the decoded frame with its analysis (for overlays).
    /// `name` names the frame in errors and in the result (for [`FrameInput::File`], it is
    /// the file read).
    pub fn analyze_with_frame(
        &mut self,
        name: &Path,
        src: FrameInput<'_>,
    ) -> Result<Analysed, InferError> {
        let analysis = self.analyze_input(name, src)?;
        Ok(Analysed {
            analysis,
            frame: std::mem::take(&mut self.prep.frame),
        })
    }

    /// Floats in one frame's input tensor.
    pub(crate) fn input_len(&self) -> usize {
        self.prep.item_len() * self.cfg.batch()
    }

    /// Runs the model on a tensor a pipeline worker prepared.
    pub(crate) fn infer_prepared(
        &mut self,
        p: Prepared,
        input: &[f32],
    ) -> Result<FrameAnalysis, InferError> {
        self.infer(p, input)
    }

    /// The decode limit: frames/s of reading, decoding and preprocessing alone (no model),
    /// `threads` frames at a time, each thread with its own decoder and buffer, over
    /// `passes` passes of `frames`. What the frame path could feed a model that took no time.
    pub fn preparation_frames_per_s(
        &self,
        frames: &[PathBuf],
        threads: usize,
        passes: usize,
    ) -> Result<f64, InferError> {
        let threads = threads.max(1);
        let cfg = &self.cfg;
        let item = self.prep.item_len() * cfg.batch();
        let work: Vec<&PathBuf> = (0..passes.max(1)).flat_map(|_| frames.iter()).collect();
        let t = Instant::now();
        let results: Vec<Result<(), InferError>> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..threads)
                .map(|k| {
                    let work = &work;
                    scope.spawn(move || {
                        let mut prep = Prep::new(cfg);
                        let mut buf = vec![0.0f32; item];
                        for f in work.iter().skip(k).step_by(threads) {
                            prep.prepare(f, cfg, &mut buf)?;
                        }
                        Ok(())
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap_or(Ok(())))
                .collect()
        });
        let secs = t.elapsed().as_secs_f64();
        for r in results {
            r?;
        }
        Ok(work.len() as f64 / secs.max(1e-9))
    }

    /// Runs the model alone on the current input buffer `iterations` times (no decode, no
    /// preprocessing, no softmax); returns the milliseconds of each run. For benchmarks.
    pub fn time_model_only(&mut self, iterations: usize) -> Result<Vec<f64>, InferError> {
        let batch = self.cfg.batch();
        let shape = [
            batch,
            3,
            self.cfg.input_height as usize,
            self.cfg.input_width as usize,
        ];
        let path = self.cfg.model_path.clone();
        let run_err = |e: ort::Error| InferError::Inference {
            path: path.clone(),
            reason: e.to_string(),
        };
        let mut out = Vec::with_capacity(iterations);
        for _ in 0..iterations {
            let t = Instant::now();
            let tensor =
                TensorRef::from_array_view((shape, self.input.as_slice())).map_err(run_err)?;
            let outputs = self
                .session
                .run(ort::inputs![self.input_name.as_str() => tensor])
                .map_err(run_err)?;
            drop(outputs);
            out.push(ms(t));
        }
        Ok(out)
    }

    fn infer(&mut self, p: Prepared, input: &[f32]) -> Result<FrameAnalysis, InferError> {
        let t = Instant::now();
        let batch = self.cfg.batch();
        let shape = [
            batch,
            3,
            self.cfg.input_height as usize,
            self.cfg.input_width as usize,
        ];
        let run_err = |e: ort::Error| InferError::Inference {
            path: p.path.clone(),
            reason: e.to_string(),
        };
        let tensor = TensorRef::from_array_view((shape, input)).map_err(run_err)?;
        let outputs = self
            .session
            .run(ort::inputs![self.input_name.as_str() => tensor])
            .map_err(run_err)?;
        let (oshape, data) = outputs[0].try_extract_tensor::<f32>().map_err(run_err)?;
        let classes = self.cfg.classes.len();
        if oshape.len() != 2 || oshape[0] != batch as i64 || oshape[1] != classes as i64 {
            return Err(InferError::Inference {
                path: p.path.clone(),
                reason: format!(
                    "output shape {:?}, expected [{batch}, {classes}]",
                    &oshape[..]
                ),
            });
        }
        let (rows, cols) = match self.cfg.level {
            Level::Patch => (self.cfg.grid_rows, self.cfg.grid_cols),
            Level::Image => (1, 1),
        };
        let cells = grid_cells(p.width.max(cols), p.height.max(rows), rows, cols);
        let mut patches = Vec::with_capacity(batch);
        for (n, row) in data.chunks_exact(classes).enumerate() {
            if let Some((class, &value)) = row.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(InferError::NonFinite {
                    path: p.path.clone(),
                    patch: n,
                    class,
                    value,
                });
            }
            let probabilities = match self.cfg.output {
                OutputKind::Logits => softmax(row),
                OutputKind::Probabilities => row.to_vec(),
            };
            let argmax = argmax(&probabilities);
            let (r, c, ..) = cells[n];
            patches.push(PatchResult {
                row: r,
                col: c,
                probabilities,
                argmax,
            });
        }
        drop(outputs);
        let mut timings = p.timings;
        timings.inference_ms = ms(t);
        timings.total_ms = ms(p.started);
        Ok(FrameAnalysis {
            file: p.path,
            level: self.cfg.level,
            classes: self.cfg.classes.clone(),
            rows,
            cols,
            width: p.width,
            height: p.height,
            decode_scale: p.scale,
            provider: self.provider,
            exif: p.exif,
            patches,
            timings,
        })
    }
}

fn softmax(row: &[f32]) -> Vec<f32> {
    let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let exps: Vec<f64> = row.iter().map(|&v| f64::from(v - max).exp()).collect();
    let sum: f64 = exps.iter().sum();
    exps.iter().map(|e| (e / sum) as f32).collect()
}

fn argmax(p: &[f32]) -> usize {
    let mut best = 0;
    for (i, v) in p.iter().enumerate() {
        if *v > p[best] {
            best = i;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn softmax_sums_to_one_and_keeps_order() {
        let p = softmax(&[1.0, 3.0, 2.0]);
        assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert_eq!(argmax(&p), 1);
        assert!(p[1] > p[2] && p[2] > p[0]);
        // large logits do not overflow
        let q = softmax(&[1000.0, 0.0, -1000.0]);
        assert!((q[0] - 1.0).abs() < 1e-6);
    }
}
