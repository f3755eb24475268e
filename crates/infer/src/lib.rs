//! rgs-infer: camera frames to per-patch class probabilities on ONNX Runtime.
//!
//! - [`InferenceConfig`]: what to run (model, classes, level, grid, input, normalization,
//!   execution providers, limits); the profile maps onto it.
//! - [`Engine`]: loads ONNX Runtime (`ORT_DYLIB_PATH`, explicit path, project-local default),
//!   builds the session over the provider list with fallback, checks the model contract, and
//!   turns frames into [`FrameAnalysis`] values (one `run` per frame).
//! - [`Pipeline`]: decode workers ahead of the engine, results in input order.
//! - [`describe`] / [`check_contract`]: what the runtime sees of a model, and its check.

pub mod analysis;
pub mod config;
pub mod contract;
pub mod engine;
pub mod engine_cache;
pub mod error;
pub mod frame;
pub mod pipeline;
mod prepare;
pub mod preprocess;
pub mod providers;
pub mod python;
pub mod runtime;

pub use analysis::{Analysed, FrameAnalysis, PatchResult, StageTimings};
pub use config::{
    ConfigError, InferenceConfig, Level, OutputKind, ProviderFallback, ProviderKind, ProviderSpec,
};
pub use contract::{
    Finding, ModelInfo, Severity, TensorInfo, check_contract, describe, describe_bytes,
};
pub use engine::Engine;
pub use error::{FrameError, FrameLoadError, InferError};
pub use pipeline::{FrameFault, FrameJob, Loaded, Pipeline, PipelineOptions};
pub use prepare::FrameInput;
pub use runtime::{ProviderAttempt, resolve_dylib};
