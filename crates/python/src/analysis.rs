//! What Python gets back: a frame's `Analysis` (probabilities as a numpy array) and a frame
//! set's `Decision`.

use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rgs_engine::analyse::CameraResult;
use rgs_log::PolicyDecision;

/// One frame as the model saw it.
#[pyclass(frozen, module = "rgs")]
#[derive(Debug, Clone)]
pub struct Analysis {
    /// The camera it came from, when given.
    #[pyo3(get)]
    pub camera: Option<String>,
    /// The frame's path or name.
    #[pyo3(get)]
    pub source: String,
    /// Class names in output order.
    #[pyo3(get)]
    pub classes: Vec<String>,
    pub level: rgs_profile::Level,
    pub result: CameraResult,
    pub facts: FrameFacts,
}

/// What the decoder found of a frame, besides its pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameFacts {
    /// Full-resolution width and height, after EXIF orientation.
    pub width: u32,
    pub height: u32,
    /// The JPEG DCT scale denominator it was decoded at (1: full resolution).
    pub decode_scale: u32,
    /// The EXIF orientation applied (1: none; always 1 for an array).
    pub orientation: u16,
}

impl FrameFacts {
    /// The facts of an engine's analysis.
    pub fn of(a: &rgs_infer::FrameAnalysis) -> FrameFacts {
        FrameFacts {
            width: a.width,
            height: a.height,
            decode_scale: a.decode_scale,
            orientation: a.exif.orientation,
        }
    }
}

#[pymethods]
impl Analysis {
    /// `image` or `patch`.
    #[getter]
    fn level(&self) -> &'static str {
        self.level.as_str()
    }

    /// Grid rows (1 at image level).
    #[getter]
    fn rows(&self) -> u32 {
        self.result.rows
    }

    /// Grid columns (1 at image level).
    #[getter]
    fn cols(&self) -> u32 {
        self.result.cols
    }

    /// Full-resolution width of the frame in pixels, after EXIF orientation.
    #[getter]
    fn width(&self) -> u32 {
        self.facts.width
    }

    /// Full-resolution height of the frame in pixels, after EXIF orientation.
    #[getter]
    fn height(&self) -> u32 {
        self.facts.height
    }

    /// The JPEG DCT scale denominator the frame was decoded at: 1 (full resolution), or 2,
    /// 4, 8 when every grid cell stays at least the model input at that reduction.
    #[getter]
    fn decode_scale(&self) -> u32 {
        self.facts.decode_scale
    }

    /// The EXIF orientation applied before tiling (1: none; always 1 for an array).
    #[getter]
    fn orientation(&self) -> u16 {
        self.facts.orientation
    }

    /// Class probabilities, a float32 array of shape (rows, cols, classes).
    #[getter]
    fn probs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let r = &self.result;
        let k = self.classes.len();
        let a = PyArray1::from_slice(py, &r.probs);
        Ok(a.reshape([r.rows as usize, r.cols as usize, k])?.into_any())
    }

    /// The most probable class of each patch, a (rows, cols) int64 array of class indices.
    #[getter]
    fn argmax<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let r = &self.result;
        let k = self.classes.len().max(1);
        let idx: Vec<i64> = r
            .probs
            .chunks(k)
            .map(|p| {
                let mut best = 0;
                for (i, v) in p.iter().enumerate() {
                    if *v > p[best] {
                        best = i;
                    }
                }
                best as i64
            })
            .collect();
        Ok(PyArray1::from_vec(py, idx)
            .reshape([r.rows as usize, r.cols as usize])?
            .into_any())
    }

    /// Milliseconds spent reading, decoding, preprocessing and in the model.
    #[getter]
    fn timings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let l = &self.result.latency;
        let d = PyDict::new(py);
        d.set_item("read_ms", l.read)?;
        d.set_item("decode_ms", l.decode)?;
        d.set_item("preprocess_ms", l.preprocess)?;
        d.set_item("inference_ms", l.inference)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "<rgs.Analysis {} {}x{} {} level, classes {}>",
            self.source,
            self.result.rows,
            self.result.cols,
            self.level.as_str(),
            self.classes.join("/")
        )
    }
}

/// A policy's decision on a frame set, with the shadows' decisions.
#[pyclass(frozen, get_all, module = "rgs")]
#[derive(Debug, Clone)]
pub struct Decision {
    /// The policy (`primary`, or a shadow's name).
    pub policy: String,
    /// Drop now.
    pub deploy: bool,
    /// The policy's score.
    pub score: f32,
    /// Why, in the policy's words.
    pub reason: String,
    /// The runtime's fail-safe decision (the policy failed, or there was nothing to decide on).
    pub fail_safe: bool,
    /// Why it was fail-safe.
    pub cause: Option<String>,
    /// Coral coverage the policy reported.
    pub coverage: Option<f32>,
    /// Per side: `(side, deploy, score)`.
    pub per_side: Vec<(String, bool, f32)>,
    /// Microseconds the policy took.
    pub latency_us: u64,
    /// The shadow policies' decisions (they never actuate).
    pub shadow: Vec<Decision>,
}

impl Decision {
    pub fn of(d: PolicyDecision, shadow: Vec<PolicyDecision>) -> Decision {
        let mut out = Decision::one(d);
        out.shadow = shadow.into_iter().map(Decision::one).collect();
        out
    }

    fn one(d: PolicyDecision) -> Decision {
        Decision {
            policy: d.policy,
            deploy: d.deploy,
            score: d.score,
            reason: d.reason,
            fail_safe: d.fail_safe,
            cause: d.cause,
            coverage: d.coverage,
            per_side: d
                .per_side
                .into_iter()
                .map(|s| (s.side, s.deploy, s.score))
                .collect(),
            latency_us: d.latency_us,
            shadow: Vec::new(),
        }
    }
}

#[pymethods]
impl Decision {
    fn __bool__(&self) -> bool {
        self.deploy
    }

    fn __repr__(&self) -> String {
        format!(
            "<rgs.Decision {} deploy={} score={} reason={:?}{}>",
            self.policy,
            self.deploy,
            self.score,
            self.reason,
            if self.fail_safe { " fail-safe" } else { "" }
        )
    }
}
