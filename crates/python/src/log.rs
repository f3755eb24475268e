//! `rgs.read_log(path)` (the decision log's records, one dict per line, exactly as written)
//! and `rgs.replay(log, plan)` (the same re-decision as `rgs replay`).

use crate::errors::rgs_err;
use crate::plan::{Plan, to_py};
use pyo3::prelude::*;
use rgs_log::LogReader;
use std::path::PathBuf;
use std::sync::Mutex;

/// An iterator over a decision log's records (a torn last line, from a run killed mid-write,
/// is left out as `rgs run --resume` leaves it out).
#[pyclass(module = "rgs")]
pub struct LogRecords {
    reader: Mutex<LogReader>,
    path: PathBuf,
}

impl std::fmt::Debug for LogRecords {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogRecords")
            .field("path", &self.path)
            .finish()
    }
}

#[pymethods]
impl LogRecords {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&self, py: Python<'_>) -> PyResult<Option<Py<PyAny>>> {
        let next = py.detach(|| self.reader.lock().unwrap_or_else(|e| e.into_inner()).next());
        match next {
            None => Ok(None),
            Some(Ok(rec)) => Ok(Some(to_py(py, &rec)?)),
            Some(Err(e)) => Err(rgs_err(&e)),
        }
    }
}

/// The records of a decision log.
#[pyfunction]
pub fn read_log(path: PathBuf) -> PyResult<LogRecords> {
    let reader = LogReader::open(&path).map_err(|e| rgs_err(&e))?;
    Ok(LogRecords {
        reader: Mutex::new(reader),
        path,
    })
}

/// Re-decides every record of `log` with the plan's policies (as `rgs replay`); with
/// `out`, writes the re-decided log there. `alpha` / `settings` override the actuating
/// policy's (as `Plan.with_decision`: checked exactly as a profile holding them). Returns
/// the report (`identical`, differences) with the override and the α and settings that ran.
#[pyfunction]
#[pyo3(signature = (log, plan, out=None, alpha=None, settings=None))]
pub fn replay(
    py: Python<'_>,
    log: PathBuf,
    plan: &Plan,
    out: Option<PathBuf>,
    alpha: Option<Bound<'_, PyAny>>,
    settings: Option<Bound<'_, PyAny>>,
) -> PyResult<Py<PyAny>> {
    let o = crate::overrides::from_py(py, alpha.as_ref(), settings.as_ref())?;
    let derived = if o.is_empty() {
        None
    } else {
        let merged = plan.overrides.then(&o);
        Some(
            py.detach(|| plan.derive(merged.clone()))
                .map_err(|e| crate::errors::override_error(py, &e, &merged))?,
        )
    };
    let runs = derived.as_ref().unwrap_or(plan);
    let rep = py
        .detach(|| rgs_engine::replay::replay(&log, &runs.plan, out.as_deref()))
        .map_err(|e| rgs_err(&e))?;
    let v = to_py(py, &rep)?;
    let d = v.bind(py);
    d.set_item("identical", rep.identical())?;
    let overrides = (!runs.overrides.is_empty()).then(|| runs.overrides.json());
    d.set_item("override", to_py(py, &overrides)?)?;
    d.set_item("profile", &runs.plan.source)?;
    d.set_item("alpha", runs.plan.profile.decision.alpha.map(|a| a.get()))?;
    d.set_item("settings", to_py(py, &runs.plan.profile.decision.settings)?)?;
    Ok(v)
}

/// The deployment decisions of `rgs eval decisions --log` over one or more decision logs:
/// each record whose frame source ends with an `image` of the labels CSV (`image,label`)
/// is decided by the plan's policy at its α and along the α sweep. Returns `frames`,
/// `metrics` (confusion, per-class precision / recall / F1), `deploy` and `sweep`, in the
/// shape of `rgs eval decisions --format json`.
#[pyfunction]
pub fn eval_decisions(
    py: Python<'_>,
    plan: &Plan,
    logs: Vec<PathBuf>,
    labels: PathBuf,
) -> PyResult<Py<PyAny>> {
    let r = py.detach(|| -> PyResult<_> {
        let mut frames = Vec::new();
        for log in &logs {
            frames.extend(
                rgs_engine::eval::labelled_from_log(log, &labels).map_err(|e| rgs_err(&e))?,
            );
        }
        let (conf, sweep) =
            rgs_engine::eval::decisions(&plan.plan, &frames).map_err(|e| rgs_err(&e))?;
        let d = conf.class(1);
        Ok(serde_json::json!({
            "kind": "decisions",
            "frames": frames.len(),
            "alpha": plan.plan.profile.decision.alpha.map(|a| a.get()),
            "metrics": conf.json(),
            "deploy": {"precision": d.precision, "recall": d.recall, "f1": d.f1},
            "sweep": sweep,
        }))
    });
    to_py(py, &r?)
}
