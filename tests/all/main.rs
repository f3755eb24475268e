//! The `rgs` binary's integration tests, one test binary for all of them (each module is one
//! topic), so that wasmtime and ONNX Runtime are linked into one executable, not one per file.
//! `tests/golden.rs` stays apart: it lists its cases itself (`harness = false`).

#[path = "../common/mod.rs"]
mod common;

mod aarch64;
mod after_survey;
mod ci_hooks;
mod cli;
mod console;
mod eval;
mod frames;
mod gps;
mod layout;
mod model_pin;
mod one_door;
mod plugin_build;
mod plugin_limits;
mod python_plugins;
mod registry;
mod review;
mod rtsp;
mod sandbox;
mod schema;
mod serial_trigger;
mod service;
mod shipped_profiles;
mod survey;
mod sync;
mod timed_drops;
