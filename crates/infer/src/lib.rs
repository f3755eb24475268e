//! rgs-infer: camera frames to per-patch class probabilities on ONNX Runtime.
//!
//! - [`InferenceConfig`]: what to run (model, classes, level, grid, input, normalization,
//!   execution providers, limits); the profile maps onto it.
//! - [`Engine`]: loads ONNX Runtime (`ORT_DYLIB_PATH`, explicit path, project-local default),
//!   builds the session over the provider list with fallback, checks the model contract, and
//!   turns frames into [`FrameAnalysis`] values (one `run` per frame).
//! - [`describe`] / [`check_contract`]: what the runtime sees of a model, and its check.
//! - [`bench`]: the per-stage benchmark against the Python research path.

pub mod bench;
pub mod config;
pub mod contract;
pub mod engine;
pub mod error;
pub mod frame;
pub mod pipeline;
pub mod preprocess;
pub mod providers;
pub mod python;
pub mod runtime;

pub use config::{
    InferenceConfig, Level, OutputKind, ProviderFallback, ProviderKind, ProviderSpec,
};
pub use contract::{
    Finding, ModelInfo, Severity, TensorInfo, check_contract, describe, describe_bytes,
};
pub use engine::{Analyzed, Engine, FrameAnalysis, FrameInput, PatchResult, StageTimings};
pub use error::{FrameError, InferError};
pub use pipeline::{FrameFault, FrameJob, Loaded, Pipeline, PipelineOptions};
pub use runtime::{ProviderAttempt, resolve_dylib};
