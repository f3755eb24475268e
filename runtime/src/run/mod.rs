//! `rgs run`: the survey loop. For every frame set: decode, analyse, decide, actuate,
//! record. A fault in one frame or one plugin never stops the run: the profile's fail-safe
//! decision is taken, logged and counted, and the next frame set goes on.
//!
//! The modules follow the data flow: [`sources`] (frame sets from folders, lists, bags, or a
//! live watch thread), [`rgs_engine::analyse`] (a frame set through the model),
//! [`rgs_engine::decide`] (the policies), [`rgs_engine::actuate`] (dispensers and triggers,
//! the latency deadline), [`position`] (the boat's GPS), [`products`] (overlays, GeoJSON,
//! report) and [`survey_loop`] (the loop that ties them together and writes the decision
//! log).

pub mod console;
pub mod copies;
pub mod outputs;
pub mod position;
pub mod products;
pub mod service;
pub mod sources;
pub mod streams;
pub mod survey_loop;
pub mod version;

use rgs_dispense::sink;
use rgs_engine::decide::{Policies, PolicyLoadError};
use rgs_engine::plan::RunPlan;
use rgs_log::LogError;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

pub use rgs_engine::analyse::raw_to_rgb;
pub use rgs_engine::summary::{OutputPaths, RunSummary};

/// Errors that stop a run before it starts, or stop it early (a run that has started never
/// stops on a frame's or a plugin's fault; it stops on an output it cannot write).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The model could not be loaded.
    #[error("classifier.model: {0}")]
    Model(#[from] rgs_infer::InferError),
    /// A policy could not be loaded.
    #[error(transparent)]
    Policies(#[from] PolicyLoadError),
    /// A frame source could not be read.
    #[error("camera `{camera}`: {source}")]
    Frames {
        /// The camera.
        camera: String,
        /// Why.
        #[source]
        source: rgs_frames::SourceError,
    },
    /// The decision log could not be opened or written.
    #[error(transparent)]
    Log(#[from] LogError),
    /// The profile's GPS position source could not start.
    #[error("gps: {0}")]
    Gps(#[from] rgs_gps::GpsError),
    /// The live console could not start.
    #[error(transparent)]
    Console(#[from] rgs_console::ConsoleError),
    /// The trigger sink could not be opened.
    #[error("dispenser.trigger: {0}")]
    Sink(#[from] sink::SinkError),
    /// The thread that sends timed drops at their moment could not start.
    #[error("dispenser: the trigger timer could not start: {0}")]
    Timer(#[source] std::io::Error),
    /// The disk (or the quota) is full: writing `path` failed for lack of space.
    #[error("the disk is full: {what} {path}: {message}")]
    DiskFull {
        /// Which output.
        what: &'static str,
        /// Where.
        path: String,
        /// The error.
        message: String,
    },
    /// An output could not be written.
    #[error("{what} {path}: {message}")]
    Output {
        /// Which output.
        what: &'static str,
        /// Where.
        path: String,
        /// Why.
        message: String,
    },
}

/// How a run is asked to go.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Continue an existing decision log after its last complete record (with
    /// [`outputs::Resume::Always`]), or when its run did not end ([`outputs::Resume::Auto`]).
    pub resume: outputs::Resume,
    /// SIGTERM / SIGINT (or a caller) asking the run to stop after the frame set in hand.
    pub stop: service::Stop,
    /// Watch the cameras' folders for new frames (live mode, newest frame set wins).
    pub live: bool,
    /// Per camera, a folder of frames replacing the profile's source.
    pub frames_override: BTreeMap<String, PathBuf>,
    /// Stop after this many frame sets (from the start of the survey).
    pub max_sets: Option<u64>,
    /// Progress on stderr.
    pub progress: rgs_engine::progress::Mode,
    /// Sleep this long after each frame set (lets tests kill a run mid-way).
    pub throttle: Option<Duration>,
    /// Decode workers ahead of the model for folder, list and bag sources (`None`:
    /// [`rgs_infer::pipeline::default_workers`]; `Some(0)`: none, frames decoded on the
    /// loop's thread).
    pub decode_workers: Option<usize>,
    /// Serve the live console (`--serve`).
    pub serve: Option<console::ServeOptions>,
}

/// Everything a run holds: the plan, the model on its provider, the policies on their host.
#[derive(Debug)]
pub struct Survey {
    plan: RunPlan,
    engine: rgs_infer::Engine,
    policies: Policies,
    runtime: rgs_log::RuntimeInfo,
}

impl Survey {
    /// Loads the model and the plugins of a plan (from the plan's verified bytes).
    /// `ort_dylib` is the explicit ONNX Runtime library.
    pub fn load(plan: RunPlan, ort_dylib: Option<PathBuf>) -> Result<Survey, RunError> {
        let mut cfg = plan.inference.clone();
        cfg.dylib_path = ort_dylib;
        let engine = rgs_infer::Engine::new(cfg)?;
        let policies = Policies::load(&plan)?;
        let runtime = version::runtime_info(&engine.model_info().onnxruntime);
        Ok(Survey {
            plan,
            engine,
            policies,
            runtime,
        })
    }

    /// The execution provider running the model.
    pub fn provider(&self) -> String {
        self.engine.provider().as_str().to_string()
    }

    /// The plan this survey runs.
    pub fn plan(&self) -> &RunPlan {
        &self.plan
    }
}
