//! `plan.analyze_many(images)`: many frames through the runtime's own decode pipeline
//! ([`rgs_infer::Pipeline`]: decode workers read, decode, tile and normalise frames ahead of
//! the model, results in input order), as `rgs run` analyses a folder. Each frame is loaded
//! by the frame reader `rgs run` uses ([`rgs_engine::analyse::load_frame`]); a frame that
//! cannot be read or analysed is that item's error, and the batch goes on.

use crate::analysis::FrameFacts;
use rgs_engine::analyse::{AnalysisFault, CameraResult, load_frame};
use rgs_frames::Frame;
use rgs_infer::{Engine, FrameJob, FrameLoadError, Loaded, Pipeline, PipelineOptions};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// One item of a batch, as a pipeline job.
#[derive(Debug)]
pub struct Job {
    /// Its position in the batch.
    pub index: usize,
    /// The frame (a listed file, encoded bytes, raw RGB).
    pub frame: Frame,
    /// The profile's `frame_limits.max_bytes`.
    pub max_bytes: u64,
    /// Set when the frame reader refused the entry before reading it.
    refused: AtomicBool,
}

impl Job {
    /// Item `index` of a batch.
    pub fn new(index: usize, frame: Frame, max_bytes: u64) -> Job {
        Job {
            index,
            frame,
            max_bytes,
            refused: AtomicBool::new(false),
        }
    }
}

impl FrameJob for Job {
    fn load<'a>(&'a self, scratch: &'a mut Vec<u8>) -> Result<Loaded<'a>, FrameLoadError> {
        load_frame(&self.frame, self.max_bytes, scratch).map_err(|e| {
            if let AnalysisFault::Refused { reason, .. } = &e {
                let before_reading = !matches!(reason, rgs_frames::Refusal::Unreadable { .. });
                self.refused.store(before_reading, Ordering::Relaxed);
            }
            FrameLoadError::new(e)
        })
    }
}

/// What became of one item.
#[derive(Debug)]
pub enum Outcome {
    /// Its analysis.
    Analysed(CameraResult, FrameFacts),
    /// Why it has none, in the words `rgs run` logs (`frame SOURCE: why`), and whether it
    /// was refused before it was read.
    Failed { message: String, refused: bool },
}

/// One item's result, in input order.
#[derive(Debug)]
pub struct ItemResult {
    /// The item.
    pub job: Job,
    /// Its outcome.
    pub outcome: Outcome,
}

/// Why a batch stopped before its end (what was analysed until then is lost with it: the
/// caller raises).
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// The pipeline could not start (no decode worker thread).
    #[error(transparent)]
    Start(#[from] rgs_infer::InferError),
    /// `tick` asked to stop (a signal such as Ctrl-C, or the progress callback raised).
    #[error("the batch was interrupted")]
    Interrupted,
}

/// Pipeline options for `workers` decode workers (the engine's default when `None`): one
/// input tensor more than workers, as `rgs run --decode-workers N` sets them.
pub fn options(engine: &Engine, workers: Option<usize>) -> PipelineOptions {
    let mut o = PipelineOptions::for_engine(engine);
    if let Some(w) = workers {
        o.workers = w.max(1);
        o.depth = w.max(1) + 1;
    }
    o
}

/// Runs `jobs` through the pipeline on `engine`. `tick(done, failed)` is called after each
/// item at most every `every` (and after the last one); it returns false to stop the batch.
pub fn run(
    engine: &mut Engine,
    jobs: Vec<Job>,
    options: PipelineOptions,
    every: Duration,
    mut tick: impl FnMut(usize, usize, bool) -> bool,
) -> Result<Vec<ItemResult>, BatchError> {
    let total = jobs.len();
    let mut out = Vec::with_capacity(total);
    let mut pipeline = Pipeline::start(engine, jobs, options)?;
    let mut failed = 0;
    let mut last = Instant::now();
    while let Some((job, r)) = pipeline.next(engine) {
        let outcome = match r {
            Ok(a) => Outcome::Analysed(CameraResult::of(&a.analysis), FrameFacts::of(&a.analysis)),
            Err(fault) => {
                failed += 1;
                Outcome::Failed {
                    message: fault.to_string(),
                    refused: job.refused.load(Ordering::Relaxed),
                }
            }
        };
        out.push(ItemResult { job, outcome });
        let end = out.len() == total;
        if end || last.elapsed() >= every {
            if !tick(out.len(), failed, end) {
                return Err(BatchError::Interrupted);
            }
            last = Instant::now();
        }
    }
    Ok(out)
}
