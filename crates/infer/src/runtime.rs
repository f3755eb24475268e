//! Locating and loading ONNX Runtime (`ort` with `load-dynamic`), the one process-wide
//! environment, and sessions built over the execution-provider list with fallback.

use crate::config::{InferenceConfig, ProviderFallback, ProviderKind, ProviderSpec};
use crate::engine_cache::{engine_cache_dir, tensorrt_version};
use crate::error::InferError;
use ort::environment::Environment;
use ort::ep::{self, ExecutionProvider};
use ort::session::Session;
use ort::session::builder::{GraphOptimizationLevel, SessionBuilder};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The oldest ONNX Runtime minor version this build works with (`ort` feature `api-17`).
pub const MIN_ORT_MINOR: u32 = ort::MINOR_VERSION;

/// Project-local library path below a workspace root.
pub fn project_local_dylib(root: &Path) -> PathBuf {
    root.join(".tools")
        .join("onnxruntime")
        .join("lib")
        .join("libonnxruntime.so")
}

/// Where the ONNX Runtime library comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DylibSource {
    /// `ORT_DYLIB_PATH`.
    Env,
    /// The profile's / CLI's explicit path.
    Explicit,
    /// `<workspace>/.tools/onnxruntime/lib/libonnxruntime.so`.
    ProjectLocal,
}

/// Resolves the library: `ORT_DYLIB_PATH`, then `explicit`, then the project-local default
/// (walking up from the executable, then from the current directory, to the first directory
/// holding `.tools/onnxruntime`). Does not check that the file loads.
pub fn resolve_dylib(explicit: Option<&Path>) -> Result<(PathBuf, DylibSource), InferError> {
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        return Ok((PathBuf::from(p), DylibSource::Env));
    }
    if let Some(p) = explicit {
        return Ok((p.to_path_buf(), DylibSource::Explicit));
    }
    let mut starts = Vec::new();
    if let Ok(exe) = std::env::current_exe() {
        starts.push(exe);
    }
    if let Ok(cwd) = std::env::current_dir() {
        starts.push(cwd);
    }
    for start in &starts {
        for dir in start.ancestors() {
            if dir.join(".tools").join("onnxruntime").is_dir() {
                return Ok((project_local_dylib(dir), DylibSource::ProjectLocal));
            }
        }
    }
    Err(InferError::RuntimeNotFound {
        searched_from: starts.first().cloned().unwrap_or_default(),
    })
}

struct LoadedEnv {
    env: Environment,
    path: PathBuf,
}

static ENV: OnceLock<Result<LoadedEnv, DylibError>> = OnceLock::new();

/// Why the ONNX Runtime library did not load (the reason of [`InferError::Runtime`]).
#[derive(Debug, thiserror::Error)]
enum DylibError {
    /// There is no file at the path.
    #[error("no such file (from {0:?})")]
    Missing(DylibSource),
    /// The file is not a usable ONNX Runtime library (not loadable, too old).
    #[error("{0}")]
    Load(ort::LoadDynamicError),
    /// The library loaded, but its environment could not be created.
    #[error("creating the environment failed: {0}")]
    Environment(ort::Error),
}

/// The process-wide ONNX Runtime environment (ONNX Runtime allows one per process). The first
/// call loads the library; later calls reuse it (a different path then is logged and ignored).
pub fn environment(
    explicit: Option<&Path>,
) -> Result<(&'static Environment, &'static Path), InferError> {
    let (path, source) = resolve_dylib(explicit)?;
    let loaded = ENV.get_or_init(|| load(&path, source));
    match loaded {
        Ok(l) => {
            if l.path != path {
                tracing::warn!(
                    loaded = %l.path.display(),
                    requested = %path.display(),
                    "ONNX Runtime is already loaded in this process; the requested library is ignored"
                );
            }
            Ok((&l.env, l.path.as_path()))
        }
        Err(reason) => Err(InferError::Runtime {
            path: path.clone(),
            reason: reason.to_string(),
            min_minor: MIN_ORT_MINOR,
        }),
    }
}

fn load(path: &Path, source: DylibSource) -> Result<LoadedEnv, DylibError> {
    if !path.exists() {
        return Err(DylibError::Missing(source));
    }
    let builder = ort::init_from(path).map_err(DylibError::Load)?;
    let env = builder
        .with_name("rgs")
        .with_telemetry(false)
        .build()
        .map_err(DylibError::Environment)?;
    tracing::info!(path = %path.display(), ?source, "ONNX Runtime loaded");
    Ok(LoadedEnv {
        env,
        path: path.to_path_buf(),
    })
}

/// The loaded library's version (from its file name, `libonnxruntime.so.X.Y.Z`, following
/// links) and ONNX Runtime's build string.
pub fn ort_version(path: &Path) -> String {
    let version = ort_release(path).unwrap_or_else(|| "version unknown".to_string());
    format!("{version} ({})", ort::info())
}

/// The library's release (`1.31.1`) from its file name, following links; `None` when the
/// name does not carry one.
pub fn ort_release(path: &Path) -> Option<String> {
    let real = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    let name = real
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    name.split_once(".so.")
        .map(|(_, v)| v.to_string())
        .or_else(|| {
            name.strip_prefix("libonnxruntime.")
                .and_then(|v| v.strip_suffix(".dylib"))
                .map(str::to_string)
        })
}

/// Which execution providers the loaded ONNX Runtime build was compiled with.
pub fn available_providers() -> Vec<ProviderKind> {
    let mut out = Vec::new();
    if ep::TensorRT::is_available().unwrap_or(false) {
        out.push(ProviderKind::TensorRt);
    }
    if ep::CUDA::is_available().unwrap_or(false) {
        out.push(ProviderKind::Cuda);
    }
    out.push(ProviderKind::Cpu);
    out
}

/// One try of the provider list: which provider, and why it failed (None: it is in use).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct ProviderAttempt {
    /// The provider tried.
    pub provider: ProviderKind,
    /// Why it was not used; `None` for the one in use.
    pub failure: Option<String>,
}

/// A session and the provider that runs it.
pub(crate) struct BuiltSession {
    pub session: Session,
    pub provider: ProviderKind,
    pub attempts: Vec<ProviderAttempt>,
}

impl std::fmt::Debug for BuiltSession {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BuiltSession")
            .field("provider", &self.provider)
            .field("attempts", &self.attempts)
            .finish_non_exhaustive()
    }
}

/// The rule text of a refusal: "`classifier.provider_fallback: refuse` at FILE:LINE:COL".
fn refuse_rule(cfg: &InferenceConfig) -> String {
    match &cfg.provider_fallback_at {
        Some(at) => format!("`provider_fallback: refuse` at {at}"),
        None => "`provider_fallback: refuse`".to_string(),
    }
}

/// Builds the session, trying the configured providers in order; every failure is logged
/// with its reason and the next one is tried. With [`ProviderFallback::Refuse`] only the
/// first is tried; with [`ProviderFallback::Warn`] a session on a later provider than the
/// first comes with a warning naming the first and why it did not start.
pub(crate) fn build_session(
    env: &Environment,
    cfg: &InferenceConfig,
    model: &[u8],
    model_sha256: &str,
) -> Result<BuiltSession, InferError> {
    let default_list = [ProviderSpec::new(ProviderKind::Cpu)];
    let list: &[ProviderSpec] = if cfg.providers.is_empty() {
        &default_list
    } else {
        &cfg.providers
    };
    let mut attempts: Vec<ProviderAttempt> = Vec::new();
    for (i, spec) in list.iter().enumerate() {
        match try_provider(env, cfg, spec, model, model_sha256) {
            Ok(session) => {
                attempts.push(ProviderAttempt {
                    provider: spec.kind,
                    failure: None,
                });
                if i > 0 {
                    let failed: Vec<String> = attempts
                        .iter()
                        .filter_map(|a| Some(format!("{}: {}", a.provider, a.failure.as_ref()?)))
                        .collect();
                    tracing::warn!(
                        model = %cfg.model_path.display(),
                        "execution provider fallback: the model runs on `{}`, not on the preferred `{}` ({}); `provider_fallback: warn` allows it (`refuse` would stop instead)",
                        spec.kind,
                        list[0].kind,
                        failed.join("; ")
                    );
                } else {
                    tracing::info!(provider = %spec.kind, model = %cfg.model_path.display(), "execution provider in use");
                }
                return Ok(BuiltSession {
                    session,
                    provider: spec.kind,
                    attempts,
                });
            }
            Err(e) => {
                let reason = e.to_string();
                if cfg.provider_fallback == ProviderFallback::Refuse {
                    return Err(InferError::ProviderRefused {
                        path: cfg.model_path.clone(),
                        provider: spec.kind,
                        reason,
                        rule: refuse_rule(cfg),
                        next: list.get(i + 1).map(|s| s.kind),
                    });
                }
                tracing::info!(provider = %spec.kind, %reason, "execution provider failed; trying the next one");
                attempts.push(ProviderAttempt {
                    provider: spec.kind,
                    failure: Some(reason),
                });
            }
        }
    }
    Err(InferError::NoProvider {
        path: cfg.model_path.clone(),
        attempts: attempts
            .iter()
            .map(|a| format!("{}: {}", a.provider, a.failure.as_deref().unwrap_or("?")))
            .collect(),
    })
}

/// The keyed engine cache directory of a model below `root`, for the loaded library
/// ([`engine_cache_dir`]); a TensorRT version that is not known is logged with its note
/// once per session.
pub fn engine_cache_for(root: &Path, model_sha256: &str) -> PathBuf {
    let release = ENV
        .get()
        .and_then(|l| l.as_ref().ok())
        .and_then(|l| ort_release(&l.path))
        .unwrap_or_else(|| "unknown".to_string());
    let version = tensorrt_version(&release);
    if let Some(note) = version.note() {
        tracing::warn!("{note}");
    }
    engine_cache_dir(root, model_sha256, &version)
}

/// Why one execution provider of the list did not give a session.
#[derive(Debug, thiserror::Error)]
enum ProviderError {
    /// The loaded ONNX Runtime was built without it.
    #[error("this ONNX Runtime build has no {0} execution provider")]
    NotBuiltIn(&'static str),
    /// The keyed TensorRT engine cache directory could not be made.
    #[error("creating the engine cache {}: {error}", .path.display())]
    EngineCache {
        path: PathBuf,
        error: std::io::Error,
    },
    /// ONNX Runtime refused the provider or the model on it (its message).
    #[error("{0}")]
    Ort(ort::Error),
}

impl From<ort::Error> for ProviderError {
    fn from(e: ort::Error) -> Self {
        ProviderError::Ort(e)
    }
}

/// A session builder's error (which carries the builder back) is ONNX Runtime's error.
impl From<ort::Error<SessionBuilder>> for ProviderError {
    fn from(e: ort::Error<SessionBuilder>) -> Self {
        ProviderError::Ort(e.into())
    }
}

fn try_provider(
    env: &Environment,
    cfg: &InferenceConfig,
    spec: &ProviderSpec,
    model: &[u8],
    model_sha256: &str,
) -> Result<Session, ProviderError> {
    let dispatch = match spec.kind {
        ProviderKind::Cpu => ep::CPU::default().with_arena_allocator(true).build(),
        ProviderKind::Cuda => {
            if !ep::CUDA::is_available()? {
                return Err(ProviderError::NotBuiltIn("CUDA"));
            }
            ep::CUDA::default().with_device_id(spec.device_id).build()
        }
        ProviderKind::TensorRt => {
            if !ep::TensorRT::is_available()? {
                return Err(ProviderError::NotBuiltIn("TensorRT"));
            }
            let mut trt = ep::TensorRT::default()
                .with_device_id(spec.device_id)
                .with_fp16(spec.fp16);
            if let Some(dir) = &spec.engine_cache_dir {
                let keyed = engine_cache_for(dir, model_sha256);
                std::fs::create_dir_all(&keyed).map_err(|error| ProviderError::EngineCache {
                    path: keyed.clone(),
                    error,
                })?;
                trt = trt
                    .with_engine_cache(true)
                    .with_engine_cache_path(keyed.to_string_lossy());
            }
            trt.build()
        }
    }
    .error_on_failure();
    let mut builder = Session::builder(env)?
        .with_no_environment_execution_providers()?
        .with_optimization_level(GraphOptimizationLevel::All)?;
    // The model's threads sleep between operators instead of spinning: decode workers,
    // the policy host and the camera watch share the cores with them (measured on 2 cores:
    // spinning threads starved the decode worker, pipelined 7.6 against 10.2 frames/s).
    builder = builder.with_intra_op_spinning(false)?;
    if cfg.threads > 0 {
        builder = builder.with_intra_threads(cfg.threads)?;
    }
    // The CPU provider's arena is switched on explicitly (ep::CPU::default() turns it off: 3x slower).
    let mut builder = builder.with_execution_providers([dispatch])?;
    Ok(builder.commit_from_memory(model)?)
}
