//! infer's integration tests in one test binary (one module per topic): the crate and
//! its dependencies are linked once, not once per file.

#[path = "../common/mod.rs"]
mod common;

mod bad_images;
mod engine;
mod parity;
mod pipeline;
mod tiling;
