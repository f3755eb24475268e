//! Typed errors of rgs-infer. Every error names the thing it is about (library, model, frame)
//! and, where there is one, the fix.

use crate::config::{ConfigError, ProviderKind};
use std::path::PathBuf;

/// What went wrong decoding one frame (wrapped in [`InferError::Frame`] with the file's path).
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The file could not be read.
    #[error("cannot read the file: {0}")]
    Read(#[from] std::io::Error),
    /// The file is empty.
    #[error("the file is empty (0 bytes)")]
    Empty,
    /// The file is larger than the configured `max_bytes`.
    #[error("the file has {bytes} bytes, more than the limit of {max} bytes (max_bytes)")]
    TooManyBytes { bytes: u64, max: u64 },
    /// The header declares more pixels than the configured `max_pixels` (checked before decoding).
    #[error(
        "the image is {width} x {height} = {pixels} pixels, more than the limit of {max} pixels (max_pixels); refused before decoding"
    )]
    TooManyPixels {
        width: u64,
        height: u64,
        pixels: u64,
        max: u64,
    },
    /// Neither JPEG, PNG nor TIFF.
    #[error("not a JPEG, PNG or TIFF image ({bytes} bytes without any of their signatures)")]
    UnknownFormat { bytes: u64 },
    /// A format this runtime refuses on purpose (16-bit, CMYK, 12-bit JPEG, ...).
    #[error("unsupported image: {0}")]
    Unsupported(String),
    /// The decoder failed (truncated or corrupt data).
    #[error("corrupt or truncated {format} data: {reason}")]
    Decode {
        format: &'static str,
        reason: String,
    },
}

/// Why a [`crate::FrameJob`] could not give its pixels: the job's own error (which names
/// the frame), shown as it is: its message and its sources are the job's error's.
#[derive(Debug, thiserror::Error)]
#[error(transparent)]
pub struct FrameLoadError(Box<dyn std::error::Error + Send + Sync>);

impl FrameLoadError {
    /// Wraps a job's error (any error type, or a message).
    pub fn new(error: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> Self {
        FrameLoadError(error.into())
    }
}

/// Errors of the inference runtime.
#[derive(Debug, thiserror::Error)]
pub enum InferError {
    /// The ONNX Runtime shared library is missing, not loadable or too old.
    #[error(
        "ONNX Runtime library {path}: {reason}. Fix: run `cargo xtask setup` (installs the project-local copy), or point ORT_DYLIB_PATH / the profile's onnxruntime path at libonnxruntime.so >= 1.{min_minor}"
    )]
    Runtime {
        path: PathBuf,
        reason: String,
        min_minor: u32,
    },
    /// No ONNX Runtime library could be located at all.
    #[error(
        "ONNX Runtime library not found: ORT_DYLIB_PATH is unset, no explicit path was given and no `.tools/onnxruntime/lib/libonnxruntime.so` exists above {searched_from}. Fix: run `cargo xtask setup`, or set ORT_DYLIB_PATH"
    )]
    RuntimeNotFound { searched_from: PathBuf },
    /// The ONNX Runtime environment could not be created.
    #[error("ONNX Runtime environment: {0}")]
    Environment(String),
    /// The configuration is inconsistent in itself.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The model file could not be read or opened by ONNX Runtime.
    #[error("model {path}: {reason}")]
    Model { path: PathBuf, reason: String },
    /// The model does not satisfy the contract with the configuration.
    #[error("model {path} does not match the configuration: {}", .problems.join("; "))]
    Contract {
        path: PathBuf,
        problems: Vec<String>,
    },
    /// No execution provider of the list could create a session.
    #[error("model {path}: no execution provider of the list worked: {}", .attempts.join("; "))]
    NoProvider {
        path: PathBuf,
        attempts: Vec<String>,
    },
    /// The first execution provider did not start and the configuration forbids a fallback
    /// (`classifier.provider_fallback: refuse`).
    #[error(
        "model {path}: execution provider `{provider}` did not start ({reason}), and {rule} forbids running on another provider{}",
        .next.as_ref().map(|n| format!(" (the next in the list is `{n}`)")).unwrap_or_default()
    )]
    ProviderRefused {
        path: PathBuf,
        /// The first provider of the list.
        provider: ProviderKind,
        /// Why it did not start.
        reason: String,
        /// The rule and where it was set: "`classifier.provider_fallback: refuse` at FILE:LINE:COL".
        rule: String,
        /// The provider a fallback would have tried next.
        next: Option<ProviderKind>,
    },
    /// A frame could not be turned into a tensor.
    #[error("frame {path}: {source}")]
    Frame {
        path: PathBuf,
        #[source]
        source: FrameError,
    },
    /// ONNX Runtime failed while running the model on a frame.
    #[error("frame {path}: inference failed: {reason}")]
    Inference { path: PathBuf, reason: String },
    /// The model returned NaN or infinity for a frame.
    #[error("frame {path}: the model output is not finite (patch {patch}, class {class}: {value})")]
    NonFinite {
        path: PathBuf,
        patch: usize,
        class: usize,
        value: f32,
    },
    /// A frame job could not give its pixels ([`crate::FrameJob::load`]).
    #[error(transparent)]
    Load(#[from] FrameLoadError),
    /// No decode worker thread of a pipeline could be started (the last failure).
    #[error("no decode worker thread could be started: {0}")]
    NoWorkers(std::io::Error),
    /// The project's Python is needed (`RGS_PYTHON`, or the workspace's virtual environment)
    /// and there is none.
    #[error(
        "no project Python: RGS_PYTHON is unset and {} does not exist; run `cargo xtask setup`",
        .venv.display()
    )]
    NoPython {
        /// The virtual environment's interpreter that was looked for.
        venv: PathBuf,
    },
}

impl InferError {
    pub(crate) fn frame(path: impl Into<PathBuf>, source: FrameError) -> Self {
        Self::Frame {
            path: path.into(),
            source,
        }
    }

    /// The frame-level error kind, when this is a frame error.
    pub fn frame_error(&self) -> Option<&FrameError> {
        match self {
            Self::Frame { source, .. } => Some(source),
            _ => None,
        }
    }
}
