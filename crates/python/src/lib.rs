//! `import rgs`: the RGS runtime for Python (PyO3, built by maturin). Every call goes
//! through the same library code as the `rgs` binary: [`rgs_engine::plan::prepare`] loads, checks
//! and plans a profile as `rgs validate` and `rgs run` do, frames are analysed by the same
//! engine and frame reader, decisions by the same [`rgs_engine::decide::Policies`], and an archived
//! survey is re-decided by [`rgs_engine::batch::decide_survey`], which builds its records as
//! `rgs run` does. `Plan.analyze_many` runs frames through the runtime's decode pipeline
//! ([`rgs_infer::Pipeline`]), and an α / settings override (`with_decision`, `rgs.replay(...,
//! alpha=...)`) goes through the profile's own load / check / admit door (`overrides`). The
//! GIL is released while a model or a policy runs.
//!
//! The Python side (`python/rgs/`) adds what is Python's own: finding the ONNX Runtime of
//! the `onnxruntime` package, the decision log as Arrow / pandas / xarray tables, and
//! `rgs-batch` on Ray Data.

mod analysis;
mod archive;
mod errors;
mod image;
mod log;
mod many;
mod overrides;
mod plan;

use pyo3::prelude::*;

/// The extension module `rgs._rgs`.
#[pymodule]
fn _rgs(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::register(m)?;
    m.add_class::<plan::Plan>()?;
    m.add_class::<analysis::Analysis>()?;
    m.add_class::<analysis::Decision>()?;
    m.add_class::<errors::Diagnostic>()?;
    m.add_class::<log::LogRecords>()?;
    m.add_function(wrap_pyfunction!(plan::load, m)?)?;
    m.add_function(wrap_pyfunction!(log::read_log, m)?)?;
    m.add_function(wrap_pyfunction!(log::replay, m)?)?;
    m.add_function(wrap_pyfunction!(log::eval_decisions, m)?)?;
    m.add_function(wrap_pyfunction!(archive::survey_folder, m)?)?;
    m.add_function(wrap_pyfunction!(archive::frame_exif, m)?)?;
    Ok(())
}
