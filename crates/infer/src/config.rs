//! The configuration rgs-infer runs from; the profile crate maps the YAML profile onto it.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Classifier level (DESIGN.md): the profile's own type. At patch level a frame is a
/// `grid_rows x grid_cols` grid of patches, all in one batch; at image level the whole frame
/// is resized to the model input. `as_str` spells it as the model metadata does.
pub use rgs_profile::Level;

/// What the model's output holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OutputKind {
    /// Raw scores; the runtime applies softmax.
    Logits,
    /// Already probabilities; used as they are.
    Probabilities,
}

impl OutputKind {
    /// `logits` | `probabilities`, as in the model metadata.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Logits => "logits",
            Self::Probabilities => "probabilities",
        }
    }
}

/// An execution provider kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ProviderKind {
    /// NVIDIA TensorRT.
    TensorRt,
    /// NVIDIA CUDA.
    Cuda,
    /// The default CPU provider (MLAS), memory arena on.
    Cpu,
}

impl ProviderKind {
    /// `tensorrt` | `cuda` | `cpu`, as in the profile.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::TensorRt => "tensorrt",
            Self::Cuda => "cuda",
            Self::Cpu => "cpu",
        }
    }
}

impl std::fmt::Display for ProviderKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Whether a session may run on a later provider of the list than the first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ProviderFallback {
    /// The next provider that starts is used, with a warning naming the first one and why it
    /// did not start.
    #[default]
    Warn,
    /// Only the first provider is tried; when it does not start the engine is not built
    /// ([`crate::InferError::ProviderRefused`]).
    Refuse,
}

/// One entry of the execution-provider list, tried in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProviderSpec {
    /// Which provider.
    pub kind: ProviderKind,
    /// GPU device id (CUDA, TensorRT).
    pub device_id: i32,
    /// TensorRT FP16 kernels.
    pub fp16: bool,
    /// TensorRT engine cache root; the engines go to
    /// `<dir>/<model sha256>/<TensorRT version>/` ([`crate::engine_cache::engine_cache_dir`]).
    pub engine_cache_dir: Option<PathBuf>,
}

impl ProviderSpec {
    /// A provider with default options (device 0, fp32, no engine cache).
    pub fn new(kind: ProviderKind) -> Self {
        Self {
            kind,
            device_id: 0,
            fp16: false,
            engine_cache_dir: None,
        }
    }
}

/// Everything rgs-infer needs to turn frames into per-patch class probabilities.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InferenceConfig {
    /// The ONNX model (named in messages; read from disk only when `model_bytes` is `None`).
    pub model_path: PathBuf,
    /// The model's bytes, already read and verified against the profile's pin: when given,
    /// the session is built from these bytes and the file is not opened again, so what was
    /// hashed is what runs.
    #[serde(skip)]
    pub model_bytes: Option<std::sync::Arc<[u8]>>,
    /// Class names in the model's output order.
    pub classes: Vec<String>,
    /// Patch or image level.
    pub level: Level,
    /// Model input width in pixels.
    pub input_width: u32,
    /// Model input height in pixels.
    pub input_height: u32,
    /// Per-channel (RGB) mean subtracted after scaling to [0,1].
    pub mean: [f32; 3],
    /// Per-channel (RGB) standard deviation divided by.
    pub std: [f32; 3],
    /// Logits (softmax applied here) or probabilities.
    pub output: OutputKind,
    /// Grid rows (patch level).
    pub grid_rows: u32,
    /// Grid columns (patch level).
    pub grid_cols: u32,
    /// Execution providers, tried in order; empty means `[cpu]`.
    pub providers: Vec<ProviderSpec>,
    /// Whether a provider after the first may run the model.
    #[serde(default)]
    pub provider_fallback: ProviderFallback,
    /// Where the fallback rule was set, for messages (`profile.yaml:31:3`
    /// `classifier.provider_fallback`); `None` when it is the default.
    #[serde(default)]
    pub provider_fallback_at: Option<String>,
    /// ONNX Runtime intra-op threads; 0 lets ONNX Runtime choose (one per core).
    pub threads: usize,
    /// Decompression-bomb limit: most pixels a frame may declare.
    pub max_pixels: u64,
    /// Most bytes a frame file may have.
    pub max_bytes: u64,
    /// Explicit ONNX Runtime library (after `ORT_DYLIB_PATH`, before the project-local default).
    pub dylib_path: Option<PathBuf>,
    /// Decode JPEGs at a reduced DCT scale (1/2, 1/4, 1/8) when every patch stays at least
    /// as large as the model input (measured: see the crate README).
    pub dct_scaling: bool,
}

impl InferenceConfig {
    /// The paper's setup: MobileNetV3-small patch classifier, 4 x 7 grid, 256 x 256 input,
    /// ImageNet normalization, logits, classes `no_deploy, coral, deploy`, CPU.
    pub fn paper_default(model_path: impl Into<PathBuf>) -> Self {
        Self {
            model_path: model_path.into(),
            model_bytes: None,
            classes: vec!["no_deploy".into(), "coral".into(), "deploy".into()],
            level: Level::Patch,
            input_width: 256,
            input_height: 256,
            mean: [0.485, 0.456, 0.406],
            std: [0.229, 0.224, 0.225],
            output: OutputKind::Logits,
            grid_rows: 4,
            grid_cols: 7,
            providers: vec![ProviderSpec::new(ProviderKind::Cpu)],
            provider_fallback: ProviderFallback::Warn,
            provider_fallback_at: None,
            threads: 0,
            max_pixels: 64 * 1024 * 1024,
            max_bytes: 256 * 1024 * 1024,
            dylib_path: None,
            dct_scaling: true,
        }
    }

    /// Patches per frame: `rows * cols` at patch level, 1 at image level.
    pub fn batch(&self) -> usize {
        match self.level {
            Level::Patch => self.grid_rows as usize * self.grid_cols as usize,
            Level::Image => 1,
        }
    }

    /// Checks the configuration in itself (not against a model).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let mut problems = Vec::new();
        if self.classes.is_empty() {
            problems.push("classes is empty".to_string());
        }
        if self.input_width == 0 || self.input_height == 0 {
            problems.push(format!(
                "input size {}x{} has a zero side",
                self.input_width, self.input_height
            ));
        }
        if self.level == Level::Patch && (self.grid_rows == 0 || self.grid_cols == 0) {
            problems.push(format!(
                "grid {}x{} has a zero side",
                self.grid_rows, self.grid_cols
            ));
        }
        for (c, s) in self.std.iter().enumerate() {
            if !(s.is_finite() && *s > 0.0) {
                problems.push(format!("std[{c}] = {s} is not a positive number"));
            }
        }
        for (c, m) in self.mean.iter().enumerate() {
            if !m.is_finite() {
                problems.push(format!("mean[{c}] = {m} is not finite"));
            }
        }
        if self.max_pixels == 0 || self.max_bytes == 0 {
            problems.push("max_pixels and max_bytes must be > 0".to_string());
        }
        if problems.is_empty() {
            Ok(())
        } else {
            Err(ConfigError { problems })
        }
    }
}

/// An inference configuration that is inconsistent in itself: every problem found.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("inference config: {}", .problems.join("; "))]
pub struct ConfigError {
    /// What is wrong, one entry per problem.
    pub problems: Vec<String>,
}
