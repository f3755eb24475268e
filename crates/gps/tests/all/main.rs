//! gps's integration tests in one test binary (one module per topic): the crate and
//! its dependencies are linked once, not once per file.

#[path = "../common/mod.rs"]
mod common;

mod hostile;
mod parse;
mod replay;
mod serial;
mod track;
