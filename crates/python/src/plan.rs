//! `rgs.load(path) -> Plan`: a profile loaded, checked and planned as `rgs run` does it, its
//! policies loaded and admitted (`rgs_engine::admit`); the model is loaded on first use and
//! kept for the plan's life.

use crate::analysis::{Analysis, Decision};
use crate::archive;
use crate::errors::{FrameError, chain, profile_error, rgs_err};
use numpy::{PyReadonlyArray1, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::pybacked::PyBackedBytes;
use pyo3::types::{PyBytes, PyDict, PyList};
use rgs_engine::analyse::camera_sides;
use rgs_engine::analyse::{AnalysisFault, CameraResult, ReportedFault, analyse_frame, assemble};
use rgs_engine::batch::{ArchivedFrame, decide_survey};
use rgs_engine::decide::{Policies, PolicyLoadError};
use rgs_engine::plan::{PlanError, RunPlan};
use rgs_frames::{Frame, Payload};
use rgs_log::{Gps, StageLatency};
use rgs_profile::ProfileInput;
use std::path::PathBuf;
use std::sync::Mutex;

/// A checked profile ready to run: `analyze` frames, `decide` frame sets, re-decide a
/// whole archived survey.
#[pyclass(frozen, module = "rgs")]
pub struct Plan {
    pub(crate) plan: RunPlan,
    ort: Option<PathBuf>,
    engine: Mutex<Option<rgs_infer::Engine>>,
    policies: Mutex<Option<Policies>>,
}

impl std::fmt::Debug for Plan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Plan")
            .field("source", &self.plan.source)
            .finish_non_exhaustive()
    }
}

/// Loads, checks and plans a profile (the same load/check/plan as `rgs validate` and
/// `rgs run`). `onnxruntime` is the ONNX Runtime library to load (`ORT_DYLIB_PATH` wins).
#[pyfunction]
#[pyo3(signature = (path, onnxruntime=None))]
pub fn load(py: Python<'_>, path: PathBuf, onnxruntime: Option<PathBuf>) -> PyResult<Plan> {
    let input = ProfileInput::from_arg(&path);
    let plan = match py.detach(|| rgs_engine::plan::prepare(&input)) {
        Ok(plan) => plan,
        Err(PlanError::Rejected(report)) => return Err(profile_error(py, &report)),
        Err(e) => return Err(crate::errors::unreadable_profile(py, &chain(&e))),
    };
    // The policies are admitted here, as `rgs run` admits them at start (the one door,
    // rgs_engine::admit): a profile whose plugin cannot run its level or α is refused now
    // with the report `rgs validate` gives, not at its first decision.
    let policies = match py.detach(|| Policies::load(&plan)) {
        Ok(p) => p,
        Err(PolicyLoadError::Refused(report)) => return Err(profile_error(py, &report)),
        Err(e) => return Err(rgs_err(&e)),
    };
    Ok(Plan {
        plan,
        ort: onnxruntime,
        engine: Mutex::new(None),
        policies: Mutex::new(Some(policies)),
    })
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Plan {
    /// Runs `f` on the loaded model (loading it on first use).
    fn with_engine<R>(
        &self,
        f: impl FnOnce(&mut rgs_infer::Engine) -> R,
    ) -> Result<R, rgs_infer::InferError> {
        let mut g = lock(&self.engine);
        if g.is_none() {
            let mut cfg = self.plan.inference.clone();
            cfg.dylib_path = self.ort.clone();
            *g = Some(rgs_infer::Engine::new(cfg)?);
        }
        Ok(f(g.as_mut().expect("loaded above")))
    }

    /// Runs `f` on the loaded policies (loading them on first use).
    fn with_policies<R>(&self, f: impl FnOnce(&mut Policies) -> R) -> Result<R, PolicyLoadError> {
        let mut g = lock(&self.policies);
        if g.is_none() {
            *g = Some(Policies::load(&self.plan)?);
        }
        Ok(f(g.as_mut().expect("loaded above")))
    }

    fn classes(&self) -> Vec<String> {
        self.plan.profile.classifier.classes.names().to_vec()
    }

    fn analysis(&self, camera: Option<String>, source: String, r: CameraResult) -> Analysis {
        Analysis {
            camera,
            source,
            classes: self.classes(),
            level: self.plan.profile.classifier.level,
            result: r,
        }
    }

    fn camera_ids(&self) -> Vec<String> {
        self.plan
            .profile
            .cameras
            .iter()
            .map(|c| c.id.to_string())
            .collect()
    }
}

/// What `analyze` was given.
enum Image {
    Path(PathBuf),
    Bytes(PyBackedBytes),
    Rgb {
        width: u32,
        height: u32,
        rgb: Vec<u8>,
    },
}

/// `image` as `analyze` takes it. An array is checked from its shape alone (H x W x 3, at
/// most `max_pixels` pixels) before any of its bytes is copied, and read in its logical
/// (C) order whatever its memory order or strides: a C-contiguous array is copied as it
/// lies, any other (Fortran order, negative strides, a slice, a broadcast view) element by
/// element through its strides.
fn image_arg(image: &Bound<'_, PyAny>, max_pixels: u64, name: &str) -> PyResult<Image> {
    if let Ok(b) = image.extract::<PyBackedBytes>() {
        return Ok(Image::Bytes(b));
    }
    if let Ok(a) = image.extract::<PyReadonlyArray3<'_, u8>>() {
        let shape = a.shape();
        if shape[2] != 3 {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "an image array must be H x W x 3 uint8 (RGB); this one is {}x{}x{}",
                shape[0], shape[1], shape[2]
            )));
        }
        let (h, w) = (shape[0] as u64, shape[1] as u64);
        let pixels = h.saturating_mul(w);
        if pixels > max_pixels {
            let e = rgs_infer::FrameError::TooManyPixels {
                width: w,
                height: h,
                pixels,
                max: max_pixels,
            };
            return Err(FrameError::new_err(format!("frame {name}: {e}")));
        }
        let dim = |n: u64| {
            u32::try_from(n).map_err(|_| pyo3::exceptions::PyValueError::new_err("image too large"))
        };
        let (width, height) = (dim(w)?, dim(h)?);
        let rgb = if a.is_c_contiguous() {
            a.as_slice()
                .map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))?
                .to_vec()
        } else {
            // ndarray iterates in logical order through the strides (negative ones too).
            a.as_array().iter().copied().collect()
        };
        return Ok(Image::Rgb { width, height, rgb });
    }
    if let Ok(p) = image.extract::<PathBuf>() {
        return Ok(Image::Path(p));
    }
    Err(pyo3::exceptions::PyTypeError::new_err(format!(
        "analyze() takes encoded image bytes, a path, or an H x W x 3 uint8 numpy array, not {}",
        image.get_type().name()?
    )))
}

/// One row of an archived survey, as `decide_survey` takes it.
fn archived_frame(row: &Bound<'_, PyAny>) -> PyResult<ArchivedFrame> {
    let get = |k: &str| -> PyResult<Option<Bound<'_, PyAny>>> {
        match row.get_item(k) {
            Ok(v) if v.is_none() => Ok(None),
            Ok(v) => {
                // pandas / numpy missing values
                if let Ok(f) = v.extract::<f64>()
                    && f.is_nan()
                {
                    return Ok(None);
                }
                Ok(Some(v))
            }
            Err(e) if e.is_instance_of::<pyo3::exceptions::PyKeyError>(row.py()) => Ok(None),
            Err(e) => Err(e),
        }
    };
    let need = |k: &str| -> PyResult<Bound<'_, PyAny>> {
        get(k)?.ok_or_else(|| {
            pyo3::exceptions::PyValueError::new_err(format!("a survey frame needs `{k}`"))
        })
    };
    let camera: String = need("camera")?.extract()?;
    let source: String = need("source")?.extract()?;
    let timestamp_ms = get("timestamp_ms")?
        .map(|v| v.extract::<i64>())
        .transpose()?;
    let lat = get("lat")?.map(|v| v.extract::<f64>()).transpose()?;
    let lon = get("lon")?.map(|v| v.extract::<f64>()).transpose()?;
    let gps = lat.zip(lon).map(|(lat, lon)| Gps { lat, lon });
    let result = if let Some(e) = get("error")? {
        Err(ReportedFault(e.extract::<String>()?))
    } else {
        let probs = need("probs")?;
        let probs: Vec<f32> = if let Ok(a) = probs.extract::<PyReadonlyArray1<'_, f32>>() {
            a.as_array().to_vec()
        } else if let Ok(a) = probs.extract::<PyReadonlyArray1<'_, f64>>() {
            a.as_array().iter().map(|v| *v as f32).collect()
        } else {
            probs.extract()?
        };
        let ms = |k: &str| -> PyResult<f64> {
            Ok(get(k)?.map(|v| v.extract()).transpose()?.unwrap_or(0.0))
        };
        Ok(CameraResult {
            rows: need("rows")?.extract()?,
            cols: need("cols")?.extract()?,
            probs,
            latency: StageLatency {
                read: ms("read_ms")?,
                decode: ms("decode_ms")?,
                preprocess: ms("preprocess_ms")?,
                inference: ms("inference_ms")?,
                ..StageLatency::default()
            },
        })
    };
    let refused = get("refused")?
        .map(|v| v.is_truthy())
        .transpose()?
        .unwrap_or(false);
    Ok(ArchivedFrame {
        camera,
        source,
        timestamp_ms,
        gps,
        result,
        refused,
    })
}

#[pymethods]
impl Plan {
    /// The profile as named (its path as given).
    #[getter]
    fn source(&self) -> String {
        self.plan.source.clone()
    }

    /// The profile's `name`.
    #[getter]
    fn name(&self) -> String {
        self.plan.profile.name.to_string()
    }

    /// Class names in the model's output order.
    #[getter(classes)]
    fn py_classes(&self) -> Vec<String> {
        self.classes()
    }

    /// `image` or `patch`.
    #[getter]
    fn level(&self) -> &'static str {
        self.plan.profile.classifier.level.as_str()
    }

    /// The profile's camera ids, in profile order.
    #[getter]
    fn cameras(&self) -> Vec<String> {
        self.camera_ids()
    }

    /// Frames larger than this many bytes are refused before they are read.
    #[getter]
    fn max_frame_bytes(&self) -> u64 {
        self.plan.profile.classifier.frame_limits.max_bytes.get()
    }

    /// Whether the profile's execution providers ask for a GPU (CUDA or TensorRT).
    #[getter]
    fn wants_gpu(&self) -> bool {
        self.plan
            .profile
            .classifier
            .execution_providers
            .iter()
            .any(|p| !matches!(p, rgs_profile::ExecutionProvider::Cpu(_)))
    }

    /// SHA-256 of the profile text, the model and the actuating plugin that run.
    #[getter]
    fn hashes(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        to_py(py, &self.plan.hashes)
    }

    /// The execution provider running the model (loads the model).
    #[getter]
    fn provider(&self, py: Python<'_>) -> PyResult<String> {
        py.detach(|| self.with_engine(|e| e.provider().as_str().to_string()))
            .map_err(|e| rgs_err(&e))
    }

    /// The ONNX Runtime library this process loaded (loads the model).
    #[getter]
    fn onnxruntime(&self, py: Python<'_>) -> PyResult<String> {
        py.detach(|| {
            self.with_engine(|_| ())?;
            rgs_infer::runtime::environment(self.ort.as_deref())
                .map(|(_, path)| path.display().to_string())
        })
        .map_err(|e| rgs_err(&e))
    }

    /// Analyses one frame: encoded bytes (JPEG, PNG, TIFF), a path, or an H x W x 3 uint8
    /// RGB numpy array. `camera` names the camera it came from; `name` is how errors name
    /// bytes or an array. Raises `rgs.FrameError` when the frame cannot be analysed.
    #[pyo3(signature = (image, camera=None, name=None))]
    fn analyze(
        &self,
        py: Python<'_>,
        image: &Bound<'_, PyAny>,
        camera: Option<String>,
        name: Option<String>,
    ) -> PyResult<Analysis> {
        let max_pixels = self.plan.inference.max_pixels;
        let array_name = name.clone().unwrap_or_else(|| "<array>".to_string());
        let image = image_arg(image, max_pixels, &array_name)?;
        let cam = camera.clone().unwrap_or_default();
        let (source, payload) = match image {
            Image::Path(p) => {
                let source = name.unwrap_or_else(|| p.display().to_string());
                (source, Payload::File(p))
            }
            Image::Bytes(b) => (
                name.unwrap_or_else(|| "<bytes>".to_string()),
                Payload::Encoded {
                    format: String::new(),
                    bytes: b.to_vec(),
                },
            ),
            Image::Rgb { width, height, rgb } => (
                array_name,
                Payload::Raw {
                    width,
                    height,
                    encoding: "rgb8".to_string(),
                    step: width * 3,
                    data: rgb,
                },
            ),
        };
        let frame = Frame {
            camera: cam,
            source: source.clone(),
            timestamp_ms: None,
            gps: None,
            payload,
        };
        let r = py
            .detach(|| {
                self.with_engine(|e| {
                    let mut buf = Vec::new();
                    analyse_frame(e, &frame, &mut buf)
                })
            })
            .map_err(|e| rgs_err(&e))?;
        match r {
            Ok(a) => Ok(self.analysis(camera, source, CameraResult::of(&a.analysis))),
            Err(fault) => Err(FrameError::new_err(fault.to_string())),
        }
    }

    /// Decides one frame set: an `Analysis`, or a list of them (one per camera; an
    /// analysis without a camera takes the profile's camera at its position). `missing`
    /// names cameras without a frame in the set. The same decide path as `rgs run`: the
    /// fail-safe rule, then the actuating policy and the shadows, each in a fresh sandbox.
    #[pyo3(signature = (analyses, seq=0, timestamp_ms=None, missing=None))]
    fn decide(
        &self,
        py: Python<'_>,
        analyses: &Bound<'_, PyAny>,
        seq: u64,
        timestamp_ms: Option<i64>,
        missing: Option<Vec<String>>,
    ) -> PyResult<Decision> {
        let list: Vec<PyRef<'_, Analysis>> =
            if let Ok(a) = analyses.extract::<PyRef<'_, Analysis>>() {
                vec![a]
            } else {
                analyses.extract()?
            };
        let ids = self.camera_ids();
        let results: Vec<(String, Result<CameraResult, AnalysisFault>)> = list
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let cam = a
                    .camera
                    .clone()
                    .or_else(|| ids.get(i).cloned())
                    .unwrap_or_default();
                (cam, Ok(a.result.clone()))
            })
            .collect();
        let missing = missing.unwrap_or_default();
        let p = &self.plan.profile;
        let analysed = assemble(
            &missing,
            results,
            &camera_sides(&self.plan),
            p.classifier.level,
            &self.classes(),
            seq,
        );
        let decided = py
            .detach(|| {
                self.with_policies(|pol| {
                    pol.decide(
                        seq,
                        timestamp_ms,
                        &rgs_engine::decide::frame_context(
                            &self.plan,
                            None,
                            None,
                            None,
                            self.plan.budget_ms(),
                        ),
                        analysed.analysis.as_ref(),
                        &analysed.missing,
                        analysed.faults.first().map(String::as_str),
                    )
                })
            })
            .map_err(|e| rgs_err(&e))?;
        Ok(Decision::of(decided.decision, decided.shadow))
    }

    /// Re-decides an archived survey from its frames' analyses and writes its decision log
    /// at `log` (`rgs-batch` calls this once per survey). `frames` is a list of mappings with
    /// `camera`, `source`, `timestamp_ms`, `lat`, `lon`, optionally `refused` (an entry the
    /// frame source refused, as `scan` says), and either `probs` (flat, row-major
    /// patch by patch, class by class), `rows`, `cols` (and optionally `read_ms`,
    /// `decode_ms`, `preprocess_ms`, `inference_ms`), or `error`. Frames are sorted and
    /// matched into frame sets as `rgs run` does with a folder, and every set is decided,
    /// actuated on dispensers whose triggers go nowhere, and recorded by `rgs run`'s own
    /// code. The policies are loaded fresh for each survey. Returns the survey's figures.
    #[pyo3(signature = (frames, log, provider=None))]
    fn decide_survey(
        &self,
        py: Python<'_>,
        frames: &Bound<'_, PyAny>,
        log: PathBuf,
        provider: Option<String>,
    ) -> PyResult<Py<PyAny>> {
        let mut rows = Vec::new();
        for row in frames.try_iter()? {
            rows.push(archived_frame(&row?)?);
        }
        let provider = provider.unwrap_or_else(|| "cpu".to_string());
        let summary = py.detach(|| -> PyResult<_> {
            let mut policies = Policies::load(&self.plan).map_err(|e| rgs_err(&e))?;
            decide_survey(&self.plan, &mut policies, &provider, rows, &log).map_err(|e| rgs_err(&e))
        })?;
        let d = PyDict::new(py);
        d.set_item("frame_sets", summary.sets)?;
        d.set_item("deploy_decisions", summary.deploy_decisions)?;
        d.set_item("drops", summary.drops)?;
        d.set_item("fail_safe", summary.fail_safe)?;
        d.set_item("alarm", summary.alarm)?;
        d.set_item("stopped_early", summary.stopped_early)?;
        Ok(d.into_any().unbind())
    }

    /// The frames of a survey folder, listed as `rgs run` lists a camera's folder (EXIF
    /// time and position, refused entries with their reason as `error`): one sub-folder per
    /// camera id, or the frames themselves when the profile has one camera and the folder
    /// has no such sub-folder. Each row: `camera`, `source`, `path` (what to read),
    /// `timestamp_ms`, `lat`, `lon`, `refused` (an entry refused before reading) and `error`.
    ///
    /// With `root` (the archive the folder is an entry of), the survey folder and its
    /// camera sub-folders are judged as entries too: a symbolic link among them is one
    /// refused row per camera (`rgs run`'s refusal of a link) unless the cameras'
    /// `symlinks: within-folder` allows it and it stays inside `root`.
    #[pyo3(signature = (folder, root=None))]
    fn scan(&self, py: Python<'_>, folder: PathBuf, root: Option<PathBuf>) -> PyResult<Py<PyAny>> {
        let listed = py
            .detach(|| archive::scan_survey(&self.plan, &folder, root.as_deref()))
            .map_err(|e| rgs_err(&e))?;
        let out = PyList::empty(py);
        for f in listed {
            let d = PyDict::new(py);
            d.set_item("camera", &f.camera)?;
            d.set_item("source", &f.source)?;
            let (path, error) = match &f.payload {
                Payload::File(p) => (Some(p.display().to_string()), None),
                Payload::Refused { reason } => {
                    (None, Some(format!("frame {}: {reason}", f.source)))
                }
                _ => (None, None),
            };
            d.set_item("path", path)?;
            d.set_item("timestamp_ms", f.timestamp_ms)?;
            let gps = f.gps.map(Gps::from);
            d.set_item("lat", gps.map(|g| g.lat))?;
            d.set_item("lon", gps.map(|g| g.lon))?;
            d.set_item("refused", f.is_refused())?;
            d.set_item("error", error)?;
            out.append(d)?;
        }
        Ok(out.into_any().unbind())
    }

    /// A frame file's bytes, read by the runtime's frame reader as `rgs run` reads them:
    /// with `root` (a manifest's folder), `path` is judged as an entry of that folder
    /// (`lstat` first; a symbolic link refused unless the `camera`'s `symlinks:
    /// within-folder` allows it and its target stays inside `root`; a regular file of at
    /// most `max_frame_bytes`, refused on its size before a byte is read); without, `path`
    /// is one a listing (`scan`) accepted, opened without following a link and checked
    /// again. Raises `rgs.FrameError` with the message `rgs run` writes in the frame's
    /// error record (`frame SOURCE: why`, `source` defaulting to the path) and `refused`
    /// (true when the entry was refused before it was read).
    #[pyo3(signature = (path, root=None, camera=None, source=None))]
    fn read_frame<'py>(
        &self,
        py: Python<'py>,
        path: PathBuf,
        root: Option<PathBuf>,
        camera: Option<String>,
        source: Option<String>,
    ) -> PyResult<Bound<'py, PyBytes>> {
        let opts = archive::options(&self.plan, camera.as_deref())?;
        let mut buf = Vec::new();
        let read = py.detach(|| archive::read_frame(&path, root.as_deref(), &opts, &mut buf));
        match read {
            Ok(()) => Ok(PyBytes::new(py, &buf)),
            Err(why) => {
                let source = source.unwrap_or_else(|| path.display().to_string());
                Err(archive::frame_error(py, &source, &why))
            }
        }
    }

    /// Checks an object-store entry from its metadata, before any byte is read, by the
    /// rules (and in the words) of a file entry: `kind` is pyarrow's `FileType` name
    /// (`File`, `Directory`, `NotFound`, ...), `size` its size. Raises `rgs.FrameError`
    /// (`refused` true) as `read_frame` does.
    #[pyo3(signature = (source, kind, size))]
    fn check_object(
        &self,
        py: Python<'_>,
        source: &str,
        kind: &str,
        size: Option<u64>,
    ) -> PyResult<()> {
        match archive::check_object(kind, size, self.max_frame_bytes()) {
            None => Ok(()),
            Some(why) => Err(archive::frame_error(py, source, &why)),
        }
    }

    fn __repr__(&self) -> String {
        format!(
            "<rgs.Plan {} ({}, {} level, cameras {})>",
            self.plan.source,
            self.plan.profile.name,
            self.level(),
            self.camera_ids().join(", ")
        )
    }
}

/// A serde value as a Python object (through JSON, exactly as the log writes it).
pub fn to_py<T: serde::Serialize>(py: Python<'_>, v: &T) -> PyResult<Py<PyAny>> {
    let text =
        serde_json::to_string(v).map_err(|e| crate::errors::RgsError::new_err(e.to_string()))?;
    Ok(py.import("json")?.call_method1("loads", (text,))?.unbind())
}
