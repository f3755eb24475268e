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
/// `out`, writes the re-decided log there. Returns the report (`identical`, differences).
#[pyfunction]
#[pyo3(signature = (log, plan, out=None))]
pub fn replay(
    py: Python<'_>,
    log: PathBuf,
    plan: &Plan,
    out: Option<PathBuf>,
) -> PyResult<Py<PyAny>> {
    let rep = py
        .detach(|| rgs_engine::replay::replay(&log, &plan.plan, out.as_deref()))
        .map_err(|e| rgs_err(&e))?;
    let v = to_py(py, &rep)?;
    v.bind(py).set_item("identical", rep.identical())?;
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
