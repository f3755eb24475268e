//! The model contract (DESIGN.md): one float32 NCHW input `[N,3,H,W]`, one output `[N,C]`,
//! `rgs.*` metadata; what the runtime sees of a model, and its check against a config.

use crate::config::{InferenceConfig, OutputKind};
use crate::error::InferError;
use ort::session::Session;
use ort::value::ValueType;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The `rgs.*` metadata keys of the contract.
pub const METADATA_KEYS: [&str; 8] = [
    "rgs.classes",
    "rgs.level",
    "rgs.input",
    "rgs.mean",
    "rgs.std",
    "rgs.output",
    "rgs.backbone",
    "rgs.labeling_scheme",
];

/// One model input or output as ONNX Runtime reports it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TensorInfo {
    /// Name in the graph.
    pub name: String,
    /// Element type (`Float32`, ...), or the value kind when it is not a tensor.
    pub element_type: String,
    /// Dimensions; `-1` is dynamic.
    pub shape: Vec<i64>,
    /// Symbolic names of the dimensions (empty strings for fixed ones).
    pub dim_names: Vec<String>,
}

/// What the runtime sees of a model (`rgs model inspect`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelInfo {
    /// The model file.
    pub path: PathBuf,
    /// SHA-256 of the file (hex); keys the TensorRT engine cache.
    pub sha256: String,
    /// Producer name from the model.
    pub producer: Option<String>,
    /// Inputs.
    pub inputs: Vec<TensorInfo>,
    /// Outputs.
    pub outputs: Vec<TensorInfo>,
    /// All custom metadata (`rgs.*` and any other key).
    pub metadata: BTreeMap<String, String>,
    /// Execution providers compiled into the loaded ONNX Runtime.
    pub providers_available: Vec<String>,
    /// The loaded ONNX Runtime library and its build string.
    pub onnxruntime: String,
    /// The library file.
    pub onnxruntime_path: PathBuf,
}

/// Severity of a contract finding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    /// The model cannot run under this configuration.
    Error,
    /// Worth reporting; the model still runs.
    Warning,
}

/// One result of [`check_contract`]: the field, what the model says and what the config says.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Finding {
    /// Error or warning.
    pub severity: Severity,
    /// What is compared (`input rank`, `rgs.classes`, ...).
    pub field: String,
    /// The model's value.
    pub model: String,
    /// The configuration's value.
    pub config: String,
}

impl std::fmt::Display for Finding {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let sev = match self.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
        };
        write!(
            f,
            "{sev}: {}: model has {}, config has {}",
            self.field, self.model, self.config
        )
    }
}

/// sha256 of `bytes`, lowercase hex.
pub(crate) fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    hex::encode(sha2::Sha256::digest(bytes))
}

/// The model's bytes: the verified ones of the configuration, else the file read now.
pub(crate) fn model_bytes(cfg: &InferenceConfig) -> Result<std::sync::Arc<[u8]>, InferError> {
    if let Some(b) = &cfg.model_bytes {
        return Ok(b.clone());
    }
    read_model(&cfg.model_path).map(Into::into)
}

fn read_model(path: &Path) -> Result<Vec<u8>, InferError> {
    if !path.is_file() {
        return Err(InferError::Model {
            path: path.to_path_buf(),
            reason: "no such file".into(),
        });
    }
    std::fs::read(path).map_err(|e| InferError::Model {
        path: path.to_path_buf(),
        reason: format!("cannot read the file: {e}"),
    })
}

fn tensor_info(name: &str, dtype: &ValueType) -> TensorInfo {
    match dtype {
        ValueType::Tensor {
            ty,
            shape,
            dimension_symbols,
        } => TensorInfo {
            name: name.to_string(),
            element_type: format!("{ty:?}"),
            shape: shape.to_vec(),
            dim_names: dimension_symbols.to_vec(),
        },
        other => TensorInfo {
            name: name.to_string(),
            element_type: format!("{other:?}"),
            shape: Vec::new(),
            dim_names: Vec::new(),
        },
    }
}

pub(crate) fn model_info_from_session(
    session: &Session,
    path: &Path,
    sha256: String,
    ort_path: &Path,
) -> Result<ModelInfo, InferError> {
    let model_err = |e: ort::Error| InferError::Model {
        path: path.to_path_buf(),
        reason: e.to_string(),
    };
    let meta = session.metadata().map_err(model_err)?;
    let mut metadata = BTreeMap::new();
    for key in meta.custom_keys().map_err(model_err)? {
        if let Some(v) = meta.custom(&key) {
            metadata.insert(key, v);
        }
    }
    Ok(ModelInfo {
        path: path.to_path_buf(),
        sha256,
        producer: meta.producer(),
        inputs: session
            .inputs()
            .iter()
            .map(|o| tensor_info(o.name(), o.dtype()))
            .collect(),
        outputs: session
            .outputs()
            .iter()
            .map(|o| tensor_info(o.name(), o.dtype()))
            .collect(),
        metadata,
        providers_available: crate::runtime::available_providers()
            .iter()
            .map(|p| p.as_str().to_string())
            .collect(),
        onnxruntime: crate::runtime::ort_version(ort_path),
        onnxruntime_path: ort_path.to_path_buf(),
    })
}

/// Describes a model as the runtime sees it (opens it on the CPU provider).
/// `dylib` is the explicit ONNX Runtime library (after `ORT_DYLIB_PATH`).
pub fn describe(model: &Path, dylib: Option<&Path>) -> Result<ModelInfo, InferError> {
    let bytes = read_model(model)?;
    describe_bytes(model, &bytes, dylib)
}

/// Describes a model from its bytes (already read and verified); `model` names it.
pub fn describe_bytes(
    model: &Path,
    bytes: &[u8],
    dylib: Option<&Path>,
) -> Result<ModelInfo, InferError> {
    let (env, ort_path) = crate::runtime::environment(dylib)?;
    let sha = sha256_hex(bytes);
    let session = Session::builder(env)
        .and_then(|b| {
            b.with_no_environment_execution_providers()
                .map_err(Into::into)
        })
        .and_then(|mut b| b.commit_from_memory(bytes))
        .map_err(|e| InferError::Model {
            path: model.to_path_buf(),
            reason: e.to_string(),
        })?;
    model_info_from_session(&session, model, sha, ort_path)
}

fn fmt_dim(d: i64) -> String {
    if d < 0 {
        "dynamic".to_string()
    } else {
        d.to_string()
    }
}

fn fmt_floats(v: &[f32]) -> String {
    v.iter()
        .map(|x| format!("{x}"))
        .collect::<Vec<_>>()
        .join(",")
}

fn parse_floats(s: &str) -> Option<Vec<f32>> {
    s.split(',').map(|x| x.trim().parse::<f32>().ok()).collect()
}

/// Checks a model against a configuration. Every mismatch names both values. A model without
/// `rgs.*` metadata gets one warning (`metadata absent`): the config declares everything, and
/// the shape checks still apply.
pub fn check_contract(info: &ModelInfo, cfg: &InferenceConfig) -> Vec<Finding> {
    let mut out = Vec::new();
    let mut err = |field: &str, model: String, config: String| {
        out.push(Finding {
            severity: Severity::Error,
            field: field.to_string(),
            model,
            config,
        });
    };
    // Shapes.
    if info.inputs.len() != 1 {
        err("input count", info.inputs.len().to_string(), "1".into());
    }
    if info.outputs.len() != 1 {
        err("output count", info.outputs.len().to_string(), "1".into());
    }
    let batch = cfg.batch() as i64;
    if let Some(input) = info.inputs.first() {
        if input.element_type != "Float32" {
            err(
                "input element type",
                input.element_type.clone(),
                "Float32".into(),
            );
        }
        if input.shape.len() != 4 {
            err(
                "input rank",
                format!("{} ({:?})", input.shape.len(), input.shape),
                "4 (N,3,H,W)".into(),
            );
        } else {
            let s = &input.shape;
            if s[0] >= 0 && s[0] != batch {
                err(
                    "input batch dimension",
                    s[0].to_string(),
                    format!(
                        "dynamic or {batch} ({} level, {}x{} grid)",
                        cfg.level.as_str(),
                        cfg.grid_rows,
                        cfg.grid_cols
                    ),
                );
            }
            if s[1] >= 0 && s[1] != 3 {
                err("input channels", s[1].to_string(), "3 (RGB)".into());
            }
            if s[2] >= 0 && s[2] != i64::from(cfg.input_height) {
                err("input height", fmt_dim(s[2]), cfg.input_height.to_string());
            }
            if s[3] >= 0 && s[3] != i64::from(cfg.input_width) {
                err("input width", fmt_dim(s[3]), cfg.input_width.to_string());
            }
        }
    }
    if let Some(output) = info.outputs.first() {
        if output.element_type != "Float32" {
            err(
                "output element type",
                output.element_type.clone(),
                "Float32".into(),
            );
        }
        if output.shape.len() != 2 {
            err(
                "output rank",
                format!("{} ({:?})", output.shape.len(), output.shape),
                "2 (N,C)".into(),
            );
        } else {
            let s = &output.shape;
            if s[0] >= 0 && s[0] != batch {
                err(
                    "output batch dimension",
                    s[0].to_string(),
                    format!("dynamic or {batch}"),
                );
            }
            if s[1] >= 0 && s[1] != cfg.classes.len() as i64 {
                err(
                    "output class count",
                    s[1].to_string(),
                    format!("{} ({})", cfg.classes.len(), cfg.classes.join(",")),
                );
            }
        }
    }
    // Metadata.
    let md = &info.metadata;
    if !METADATA_KEYS.iter().any(|k| md.contains_key(*k)) {
        out.push(Finding {
            severity: Severity::Warning,
            field: "metadata".into(),
            model: "metadata absent (no rgs.* keys)".into(),
            config: "every field declared; shape checks applied".into(),
        });
        return out;
    }
    let mut err = |field: &str, model: String, config: String| {
        out.push(Finding {
            severity: Severity::Error,
            field: field.to_string(),
            model,
            config,
        });
    };
    if let Some(v) = md.get("rgs.classes") {
        let names: Vec<String> = v.split(',').map(|s| s.trim().to_string()).collect();
        if names != cfg.classes {
            let what = if names.len() != cfg.classes.len() {
                "rgs.classes (count)"
            } else {
                "rgs.classes (names in order)"
            };
            err(
                what,
                format!("{} [{}]", names.len(), names.join(",")),
                format!("{} [{}]", cfg.classes.len(), cfg.classes.join(",")),
            );
        }
    }
    if let Some(v) = md.get("rgs.level")
        && v.trim() != cfg.level.as_str()
    {
        err("rgs.level", v.clone(), cfg.level.as_str().into());
    }
    if let Some(v) = md.get("rgs.input") {
        let parsed = v.trim().split_once(['x', 'X']).and_then(|(w, h)| {
            Some((w.trim().parse::<u32>().ok()?, h.trim().parse::<u32>().ok()?))
        });
        let want = format!("{}x{}", cfg.input_width, cfg.input_height);
        match parsed {
            Some((w, h)) if w == cfg.input_width && h == cfg.input_height => {}
            Some(_) => err("rgs.input (WIDTHxHEIGHT)", v.clone(), want),
            None => err(
                "rgs.input (WIDTHxHEIGHT)",
                format!("unparsable `{v}`"),
                want,
            ),
        }
    }
    for (key, want) in [("rgs.mean", &cfg.mean), ("rgs.std", &cfg.std)] {
        if let Some(v) = md.get(key) {
            match parse_floats(v) {
                Some(got)
                    if got.len() == 3
                        && got
                            .iter()
                            .zip(want.iter())
                            .all(|(a, b)| (a - b).abs() <= 1e-6) => {}
                Some(_) => err(key, v.clone(), fmt_floats(want)),
                None => err(key, format!("unparsable `{v}`"), fmt_floats(want)),
            }
        }
    }
    if let Some(v) = md.get("rgs.output") {
        let ok = match v.trim() {
            "logits" => cfg.output == OutputKind::Logits,
            "probabilities" => cfg.output == OutputKind::Probabilities,
            _ => false,
        };
        if !ok {
            err("rgs.output", v.clone(), cfg.output.as_str().into());
        }
    }
    for key in METADATA_KEYS {
        if !md.contains_key(key) {
            out.push(Finding {
                severity: Severity::Warning,
                field: key.to_string(),
                model: "absent".into(),
                config: "taken from the config".into(),
            });
        }
    }
    out
}

/// Only the errors of a list of findings, as lines.
pub fn errors(findings: &[Finding]) -> Vec<String> {
    findings
        .iter()
        .filter(|f| f.severity == Severity::Error)
        .map(ToString::to_string)
        .collect()
}
