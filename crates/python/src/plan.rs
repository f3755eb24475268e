//! `rgs.load(path) -> Plan`: a profile loaded, checked and planned as `rgs run` does it, its
//! policies loaded and admitted (`rgs_engine::admit`); the model is loaded on first use and
//! kept for the plan's life.

use crate::analysis::{Analysis, Decision, FrameFacts};
use crate::archive;
use crate::errors::{FrameError, chain, profile_error, rgs_err};
use crate::image::{frame_of, image_arg};
use crate::overrides::{DecisionOverride, OverrideError};
use numpy::PyReadonlyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};
use rgs_engine::analyse::camera_sides;
use rgs_engine::analyse::{AnalysisFault, CameraResult, ReportedFault, analyse_frame, assemble};
use rgs_engine::batch::{ArchivedFrame, decide_survey};
use rgs_engine::decide::{Policies, PolicyLoadError};
use rgs_engine::plan::{PlanError, RunPlan};
use rgs_frames::Payload;
use rgs_log::{Gps, StageLatency};
use rgs_profile::ProfileInput;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

/// A checked profile ready to run: `analyze` frames, `decide` frame sets, re-decide a
/// whole archived survey.
#[pyclass(frozen, module = "rgs")]
pub struct Plan {
    /// What runs: the loaded plan, or the loaded plan with `overrides` applied.
    pub(crate) plan: Arc<RunPlan>,
    /// The plan as `rgs.load` made it (what every override is applied to).
    pub(crate) loaded: Arc<RunPlan>,
    /// What `with_decision` / `rgs.replay(alpha=..., settings=...)` changed of `loaded`.
    pub(crate) overrides: DecisionOverride,
    ort: Option<PathBuf>,
    /// The model, shared by the plans derived from one `rgs.load` (only the decision differs).
    engine: Arc<Mutex<Option<rgs_infer::Engine>>>,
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
    let plan = Arc::new(plan);
    Ok(Plan {
        loaded: plan.clone(),
        plan,
        overrides: DecisionOverride::default(),
        ort: onnxruntime,
        engine: Arc::new(Mutex::new(None)),
        policies: Mutex::new(Some(policies)),
    })
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Plan {
    /// Runs `f` on the loaded model (loading it on first use).
    pub(crate) fn with_engine<R>(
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

    pub(crate) fn analysis(
        &self,
        camera: Option<String>,
        source: String,
        r: CameraResult,
        facts: FrameFacts,
    ) -> Analysis {
        Analysis {
            camera,
            source,
            classes: self.classes(),
            level: self.plan.profile.classifier.level,
            result: r,
            facts,
        }
    }

    /// This plan's model and ONNX Runtime with another decision (`overrides` applied to
    /// the loaded plan), its policies loaded and admitted.
    pub(crate) fn derive(&self, overrides: DecisionOverride) -> Result<Plan, OverrideError> {
        let (plan, policies) = crate::overrides::apply(&self.loaded, &overrides)?;
        Ok(Plan {
            plan: Arc::new(plan),
            loaded: self.loaded.clone(),
            overrides,
            ort: self.ort.clone(),
            engine: self.engine.clone(),
            policies: Mutex::new(Some(policies)),
        })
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
        let frame = frame_of(image, camera.clone(), name, "");
        let source = frame.source.clone();
        let r = py
            .detach(|| {
                self.with_engine(|e| {
                    let mut buf = Vec::new();
                    analyse_frame(e, &frame, &mut buf)
                })
            })
            .map_err(|e| rgs_err(&e))?;
        match r {
            Ok(a) => Ok(self.analysis(
                camera,
                source,
                CameraResult::of(&a.analysis),
                FrameFacts::of(&a.analysis),
            )),
            Err(fault) => Err(FrameError::new_err(fault.to_string())),
        }
    }

    /// Analyses many frames through the runtime's own decode pipeline (decode workers
    /// reading, decoding and tiling frames ahead of the model, as `rgs run` analyses a
    /// folder), each exactly as `analyze` would. Returns a list in input order holding an
    /// `rgs.Analysis` for each frame analysed and an `rgs.FrameError` (returned, not raised:
    /// with `source`, `index` and `refused`) for each one that could not be: one bad frame
    /// never stops the batch. `progress`: True writes a counter line to `sys.stderr`, a
    /// callable is called as `progress(done, total, failed)`. `workers`: decode workers
    /// (default: one per core the model leaves).
    #[pyo3(signature = (images, camera=None, progress=None, workers=None))]
    fn analyze_many(
        &self,
        py: Python<'_>,
        images: &Bound<'_, PyAny>,
        camera: Option<String>,
        progress: Option<Bound<'_, PyAny>>,
        workers: Option<usize>,
    ) -> PyResult<Py<PyList>> {
        many_py::analyze_many(self, py, images, camera, progress.as_ref(), workers)
    }

    /// The pixels of `image` (a path, bytes, or an array, returned as given) as the runtime
    /// decodes them: an H x W x 3 uint8 RGB array, EXIF orientation applied, at full
    /// resolution, or with `reduced` at the DCT scale `analyze` decodes it at.
    #[pyo3(signature = (image, reduced=false))]
    fn decode<'py>(
        &self,
        py: Python<'py>,
        image: &Bound<'py, PyAny>,
        reduced: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        crate::image::decode(&self.plan, py, image, reduced)
    }

    /// This plan with its decision policy's `alpha` and/or `settings` replaced (settings
    /// merged key by key; a key set to None is removed), checked exactly as a profile
    /// holding those values would be. Shares this plan's model.
    #[pyo3(signature = (alpha=None, settings=None))]
    fn with_decision(
        &self,
        py: Python<'_>,
        alpha: Option<Bound<'_, PyAny>>,
        settings: Option<Bound<'_, PyAny>>,
    ) -> PyResult<Plan> {
        let o = crate::overrides::from_py(py, alpha.as_ref(), settings.as_ref())?;
        let merged = self.overrides.then(&o);
        py.detach(|| self.derive(merged.clone()))
            .map_err(|e| crate::errors::override_error(py, &e, &merged))
    }

    /// What `with_decision` changed of the loaded profile (`{"alpha": ..., "settings":
    /// ...}`), or None.
    #[getter(overrides)]
    fn py_overrides(&self, py: Python<'_>) -> PyResult<Option<Py<PyAny>>> {
        if self.overrides.is_empty() {
            return Ok(None);
        }
        to_py(py, &self.overrides.json()).map(Some)
    }

    /// The actuating policy's α, as it runs (None when the profile sets none).
    #[getter]
    fn alpha(&self) -> Option<f64> {
        self.plan.profile.decision.alpha.map(|a| a.get())
    }

    /// The actuating policy's settings, as they run.
    #[getter]
    fn settings(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        to_py(py, &self.plan.profile.decision.settings)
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

/// `Plan.analyze_many` (see its docstring above) on [`crate::many`]'s pipeline run.
mod many_py {
    use super::Plan;
    use crate::errors::{FrameError, rgs_err};
    use crate::image::{frame_of, image_arg};
    use crate::many::{BatchError, Job, Outcome, run};
    use pyo3::prelude::*;
    use pyo3::types::PyList;
    use std::time::{Duration, Instant};

    /// How progress is shown: not at all, a counter line on `sys.stderr`, or a callable.
    enum Show {
        Nothing,
        Stderr,
        Call(Py<PyAny>),
    }

    /// One progress report: `done` of `total` items, `failed` of them without an analysis.
    fn report(
        py: Python<'_>,
        show: &Show,
        (done, total, failed): (usize, usize, usize),
        started: Instant,
        end: bool,
    ) -> PyResult<()> {
        py.check_signals()?;
        match show {
            Show::Nothing => Ok(()),
            Show::Call(f) => f.call1(py, (done, total, failed)).map(|_| ()),
            Show::Stderr => {
                let secs = started.elapsed().as_secs_f64().max(1e-9);
                let rate = done as f64 / secs;
                let eta = if rate > 0.0 && !end {
                    format!(", ETA {:.0} s", (total - done) as f64 / rate)
                } else {
                    String::new()
                };
                let line = format!(
                    "\ranalysed {done}/{total} frames, {failed} failed, {rate:.1} frames/s{eta}{}",
                    if end { "\n" } else { "" }
                );
                let err = py.import("sys")?.getattr("stderr")?;
                err.call_method1("write", (line,))?;
                err.call_method0("flush")?;
                Ok(())
            }
        }
    }

    /// Analyses `images` through the decode pipeline; a list in input order of
    /// `rgs.Analysis` or `rgs.FrameError` (not raised).
    pub fn analyze_many(
        plan: &Plan,
        py: Python<'_>,
        images: &Bound<'_, PyAny>,
        camera: Option<String>,
        progress: Option<&Bound<'_, PyAny>>,
        workers: Option<usize>,
    ) -> PyResult<Py<PyList>> {
        if workers == Some(0) {
            return Err(pyo3::exceptions::PyValueError::new_err(
                "workers must be at least 1 (None: one per core the model leaves)",
            ));
        }
        let show = match progress {
            None => Show::Nothing,
            Some(p) if p.is_callable() => Show::Call(p.clone().unbind()),
            Some(p) if p.is_truthy()? => Show::Stderr,
            Some(_) => Show::Nothing,
        };
        let max_pixels = plan.plan.inference.max_pixels;
        let max_bytes = plan.plan.inference.max_bytes;
        let mut slots: Vec<Option<Py<PyAny>>> = Vec::new();
        let mut jobs = Vec::new();
        for (i, item) in images.try_iter()?.enumerate() {
            let item = item?;
            slots.push(None);
            let name = format!("<item {i}>");
            match image_arg(&item, max_pixels, &name) {
                Ok(image) => {
                    let frame = frame_of(image, camera.clone(), None, &format!(" {i}"));
                    jobs.push(Job::new(i, frame, max_bytes));
                }
                // A frame over the limits is that item's error; a wrong type or shape is
                // the caller's, raised before anything runs.
                Err(e) if e.is_instance_of::<FrameError>(py) => {
                    let v = e.value(py);
                    v.setattr("source", &name)?;
                    v.setattr("index", i)?;
                    v.setattr("refused", true)?;
                    slots[i] = Some(v.clone().into_any().unbind());
                }
                Err(e) => return Err(e),
            }
        }
        let total = slots.len();
        let early = total - jobs.len();
        let started = Instant::now();
        let mut raised: Option<PyErr> = None;
        let ran = py.detach(|| {
            plan.with_engine(|engine| {
                let options = crate::many::options(engine, workers);
                run(
                    engine,
                    jobs,
                    options,
                    Duration::from_millis(200),
                    |done, failed, end| {
                        let counts = (early + done, total, early + failed);
                        match Python::attach(|py| report(py, &show, counts, started, end)) {
                            Ok(()) => true,
                            Err(e) => {
                                raised = Some(e);
                                false
                            }
                        }
                    },
                )
            })
        });
        let results = match ran.map_err(|e| rgs_err(&e))? {
            Ok(r) => r,
            Err(BatchError::Interrupted) => {
                return Err(raised.unwrap_or_else(|| rgs_err(&BatchError::Interrupted)));
            }
            Err(e) => return Err(rgs_err(&e)),
        };
        if total > 0 && results.is_empty() {
            // every item failed before the pipeline: report once, at the end
            report(py, &show, (total, total, early), started, true)?;
        }
        for r in results {
            let i = r.job.index;
            let source = r.job.frame.source.clone();
            slots[i] = Some(match r.outcome {
                Outcome::Analysed(result, facts) => {
                    Py::new(py, plan.analysis(camera.clone(), source, result, facts))?.into_any()
                }
                Outcome::Failed { message, refused } => {
                    let e = FrameError::new_err(message);
                    let v = e.value(py);
                    v.setattr("source", source)?;
                    v.setattr("index", i)?;
                    v.setattr("refused", refused)?;
                    v.clone().into_any().unbind()
                }
            });
        }
        let out = PyList::empty(py);
        for (i, s) in slots.into_iter().enumerate() {
            match s {
                Some(v) => out.append(v)?,
                None => {
                    return Err(crate::errors::RgsError::new_err(format!(
                        "item {i}: the decode pipeline gave no result (internal error)"
                    )));
                }
            }
        }
        Ok(out.unbind())
    }
}
