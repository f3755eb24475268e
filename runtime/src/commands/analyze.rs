//! `rgs analyze (--profile P | --model M [grid/input/class flags]) FRAME...`: the frame
//! analysis as JSON lines on stdout, one per frame, in input order:
//! `{"file", "level", "classes", "rows", "cols", "patches": [{"row", "col", "probabilities",
//! "argmax"}], "provider", "width", "height", "decode_scale", "exif", "timings"}`; a frame that
//! fails gives `{"file", "error"}` instead. Exit 0 when every frame was analysed, 1 when one
//! failed, 2 when nothing could run (no model, bad flags, ONNX Runtime missing).

use anyhow::Result;
use rgs_infer::{Engine, InferenceConfig, Level, OutputKind, ProviderKind, ProviderSpec};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// Model, grid and input flags shared by `analyze` and `bench` when no profile is given.
#[derive(Debug, Clone, clap::Args)]
pub struct ModelFlags {
    /// The ONNX model, with the grid, input and class flags (not with --profile, whose
    /// pinned model runs).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Classifier level.
    #[arg(long, value_parser = ["patch", "image"], default_value = "patch")]
    pub level: String,
    /// Grid rows (patch level).
    #[arg(long, default_value_t = 4)]
    pub rows: u32,
    /// Grid columns (patch level).
    #[arg(long, default_value_t = 7)]
    pub cols: u32,
    /// Model input size, WIDTHxHEIGHT.
    #[arg(long, default_value = "256x256")]
    pub input: String,
    /// Class names in output order, comma-separated.
    #[arg(long, default_value = "no_deploy,coral,deploy")]
    pub classes: String,
    /// Normalization mean (R,G,B).
    #[arg(long, default_value = "0.485,0.456,0.406")]
    pub mean: String,
    /// Normalization std (R,G,B).
    #[arg(long, default_value = "0.229,0.224,0.225")]
    pub std: String,
    /// What the model outputs.
    #[arg(long, value_parser = ["logits", "probabilities"], default_value = "logits")]
    pub output: String,
    /// Execution providers in order, comma-separated (tensorrt, cuda, cpu).
    #[arg(long, default_value = "cpu")]
    pub providers: String,
    /// ONNX Runtime intra-op threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// The ONNX Runtime library (after ORT_DYLIB_PATH, before the project-local default).
    #[arg(long)]
    pub onnxruntime: Option<PathBuf>,
    /// Decode JPEGs at full resolution even when a reduced DCT scale would do.
    #[arg(long)]
    pub no_dct_scaling: bool,
}

fn three(name: &str, s: &str) -> Result<[f32; 3]> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|e| anyhow::anyhow!("--{name} `{s}`: {e}"))?;
    <[f32; 3]>::try_from(v)
        .map_err(|v| anyhow::anyhow!("--{name} `{s}`: expected 3 numbers, got {}", v.len()))
}

impl ModelFlags {
    /// The config: the profile's (with `--onnxruntime` and `--no-dct-scaling` applied), or
    /// one built from the flags. `--model` with a profile is refused: the profile runs the
    /// model bytes its pin verified, and another file under their name would be neither.
    pub fn config(&self, from_profile: Option<InferenceConfig>) -> Result<InferenceConfig> {
        let mut cfg = match from_profile {
            Some(cfg) => {
                if let Some(m) = &self.model {
                    anyhow::bail!(
                        "--model {} with --profile: the profile runs the model it pins (classifier.model, {}); give --profile alone to run it, or --model alone (with --level, --rows, --cols, --input, --classes) to run another model",
                        m.display(),
                        cfg.model_path.display()
                    );
                }
                cfg
            }
            None => {
                let model = self
                    .model
                    .clone()
                    .ok_or_else(|| anyhow::anyhow!("give --profile or --model"))?;
                let (w, h) = self
                    .input
                    .split_once(['x', 'X'])
                    .and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)))
                    .ok_or_else(|| {
                        anyhow::anyhow!("--input `{}`: expected WIDTHxHEIGHT", self.input)
                    })?;
                let providers = self
                    .providers
                    .split(',')
                    .map(|p| match p.trim() {
                        "tensorrt" => Ok(ProviderSpec::new(ProviderKind::TensorRt)),
                        "cuda" => Ok(ProviderSpec::new(ProviderKind::Cuda)),
                        "cpu" => Ok(ProviderSpec::new(ProviderKind::Cpu)),
                        other => Err(anyhow::anyhow!(
                            "--providers: unknown provider `{other}` (tensorrt, cuda, cpu)"
                        )),
                    })
                    .collect::<Result<Vec<_>>>()?;
                InferenceConfig {
                    model_path: model,
                    model_bytes: None,
                    classes: self
                        .classes
                        .split(',')
                        .map(|c| c.trim().to_string())
                        .collect(),
                    level: if self.level == "image" {
                        Level::Image
                    } else {
                        Level::Patch
                    },
                    input_width: w,
                    input_height: h,
                    mean: three("mean", &self.mean)?,
                    std: three("std", &self.std)?,
                    output: if self.output == "probabilities" {
                        OutputKind::Probabilities
                    } else {
                        OutputKind::Logits
                    },
                    grid_rows: self.rows,
                    grid_cols: self.cols,
                    providers,
                    threads: self.threads,
                    ..InferenceConfig::paper_default(PathBuf::new())
                }
            }
        };
        if self.onnxruntime.is_some() {
            cfg.dylib_path = self.onnxruntime.clone();
        }
        if self.no_dct_scaling {
            cfg.dct_scaling = false;
        }
        Ok(cfg)
    }
}

/// Arguments of `rgs analyze`.
#[derive(Debug, clap::Args)]
pub struct AnalyzeArgs {
    /// Frames (JPEG, PNG, TIFF).
    #[arg(required = true)]
    pub frames: Vec<PathBuf>,
    #[command(flatten)]
    pub model: ModelFlags,
    /// Analyse one frame at a time (no decode/inference overlap).
    #[arg(long)]
    pub sequential: bool,
}

/// Runs `rgs analyze`.
pub fn run(args: &AnalyzeArgs, cfg_from_profile: Option<InferenceConfig>) -> Result<ExitCode> {
    let cfg = match args.model.config(cfg_from_profile) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("rgs analyze: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    let mut engine = match Engine::new(cfg) {
        Ok(e) => e,
        Err(e) => {
            eprintln!("rgs analyze: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    for f in engine.findings() {
        eprintln!("rgs analyze: {f}");
    }
    eprintln!("rgs analyze: execution provider {}", engine.provider());
    let stdout = std::io::stdout();
    let mut failed = 0usize;
    let mut write_err = None;
    let mut emit = |r: Result<rgs_infer::FrameAnalysis, rgs_infer::InferError>| {
        let line = match r {
            Ok(a) => serde_json::to_string(&a)
                .unwrap_or_else(|e| format!("{{\"error\":\"serializing: {e}\"}}")),
            Err(e) => {
                failed += 1;
                eprintln!("rgs analyze: {e}");
                let file = match &e {
                    rgs_infer::InferError::Frame { path, .. }
                    | rgs_infer::InferError::Inference { path, .. }
                    | rgs_infer::InferError::NonFinite { path, .. } => path.display().to_string(),
                    _ => String::new(),
                };
                serde_json::json!({ "file": file, "error": e.to_string() }).to_string()
            }
        };
        let mut out = stdout.lock();
        if let Err(e) = writeln!(out, "{line}") {
            write_err.get_or_insert(e);
        }
    };
    if args.sequential {
        for f in &args.frames {
            let r = engine.analyze(f);
            emit(r);
        }
    } else {
        engine.analyze_pipelined(args.frames.clone(), &mut emit);
    }
    if let Some(e) = write_err {
        return Err(e.into());
    }
    Ok(if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
