//! Several frames in flight: decode workers read, decode, tile, resize and normalise frames
//! into input tensors while the model runs on earlier ones. Results come out in input order;
//! memory is bounded by the queue depth (the number of input tensors in circulation: a worker
//! takes a frame only once it holds a free tensor).
//!
//! The model runs on the caller's thread ([`Pipeline::next`] takes the [`Engine`]), so one
//! session serves the whole run and the caller keeps its loop: `rgs run` decides, actuates
//! and records each frame set between two calls. [`Engine::analyze_all`] and
//! [`Engine::analyze_pipelined`] drive a pipeline to its end; they are defined here, beside
//! the pipeline they drive, so that the engine itself knows nothing of pipelines.

use crate::analysis::{Analysed, FrameAnalysis};
use crate::config::{InferenceConfig, ProviderKind};
use crate::engine::Engine;
use crate::error::{FrameError, FrameLoadError, InferError};
use crate::frame::DecodedFrame;
use crate::prepare::{FrameInput, Prep, Prepared};
use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, SyncSender, channel, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Instant;

/// A frame the pipeline can load: where its pixels are, and the name errors and results
/// give it.
pub trait FrameJob: Send + 'static {
    /// The frame's pixels. Bytes or pixels not in memory yet are read or converted into
    /// `scratch`; [`FrameInput::File`] lets the decoder read the file at `name` (bounded by
    /// the configuration's `max_bytes`). An error is the frame's fault, and names it.
    fn load<'a>(&'a self, scratch: &'a mut Vec<u8>) -> Result<Loaded<'a>, FrameLoadError>;
}

/// What [`FrameJob::load`] gives the decoder.
#[derive(Debug, Clone, Copy)]
pub struct Loaded<'a> {
    /// The frame's name in errors and in the analysis (`file`).
    pub name: &'a Path,
    /// Its pixels.
    pub input: FrameInput<'a>,
}

/// A file on disk, read by the decoder.
impl FrameJob for PathBuf {
    fn load<'a>(&'a self, _scratch: &'a mut Vec<u8>) -> Result<Loaded<'a>, FrameLoadError> {
        Ok(Loaded {
            name: self,
            input: FrameInput::File,
        })
    }
}

/// Why a frame of the pipeline has no analysis.
#[derive(Debug, thiserror::Error)]
pub enum FrameFault {
    /// Its pixels could not be had ([`FrameJob::load`]'s error).
    #[error(transparent)]
    Load(#[from] FrameLoadError),
    /// Decoding, preprocessing or the model refused it.
    #[error(transparent)]
    Infer(#[from] InferError),
}

impl FrameFault {
    /// As an [`InferError`] (a load fault becomes [`InferError::Load`]).
    pub fn into_infer(self) -> InferError {
        match self {
            FrameFault::Load(e) => InferError::Load(e),
            FrameFault::Infer(e) => e,
        }
    }
}

/// How many frames are in flight, and on how many workers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PipelineOptions {
    /// Decode workers (at least 1).
    pub workers: usize,
    /// Input tensors in circulation: frames decoded ahead plus the one in the model (at
    /// least 1; the memory bound).
    pub depth: usize,
    /// Hand back each decoded frame with its analysis (for overlays); otherwise workers
    /// reuse their frame buffers.
    pub keep_frames: bool,
}

impl PipelineOptions {
    /// For an engine: [`default_workers`] decode workers, and one tensor more than workers
    /// (each worker fills one while the model runs on another).
    pub fn for_engine(engine: &Engine) -> Self {
        let workers = default_workers(engine.provider());
        PipelineOptions {
            workers,
            depth: workers + 1,
            keep_frames: false,
        }
    }

    /// With `keep_frames` set.
    pub fn keeping_frames(mut self, keep: bool) -> Self {
        self.keep_frames = keep;
        self
    }
}

/// Decode workers for a model on `provider`: the cores left after the model's threads.
///
/// A GPU provider keeps one core for feeding the device. On the CPU provider the model's
/// intra-op threads do not spin (see `runtime::build_session`): they hold the cores only
/// while an operator runs, so the decode workers take every core, and whichever of decode
/// and model is the slower sets the pace. Measured on 2 cores with 5306 x 3040 frames, decode
/// 62 ms and the model 18 ms a frame: one worker 10.1 frames/s, two 14.9 (sequential 9.5).
/// At least one, and never more than the cores.
pub fn default_workers(provider: ProviderKind) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    match provider {
        ProviderKind::Cuda | ProviderKind::TensorRt => cores.saturating_sub(1).max(1),
        ProviderKind::Cpu => cores,
    }
}

impl Engine {
    /// Analyses frames through a [`Pipeline`] (decode workers ahead of the model, as
    /// `options` say); `sink` gets every result in input order, and ends the run early by
    /// returning [`ControlFlow::Break`].
    pub fn analyze_all<J, I, F>(
        &mut self,
        jobs: I,
        options: PipelineOptions,
        mut sink: F,
    ) -> Result<(), InferError>
    where
        J: FrameJob,
        I: IntoIterator<Item = J>,
        I::IntoIter: Send + 'static,
        F: FnMut(J, Result<Analysed, FrameFault>) -> ControlFlow<()>,
    {
        let mut pipeline = Pipeline::start(self, jobs, options)?;
        while let Some((job, r)) = pipeline.next(self) {
            if sink(job, r).is_break() {
                break;
            }
        }
        Ok(())
    }

    /// Analyses files in order through a [`Pipeline`] with the default options for this
    /// engine; `sink` gets every result in input order.
    pub fn analyze_pipelined<F>(&mut self, paths: Vec<PathBuf>, mut sink: F)
    where
        F: FnMut(Result<FrameAnalysis, InferError>),
    {
        let options = PipelineOptions::for_engine(self);
        let started = self.analyze_all(paths, options, |_, r| {
            sink(r.map(|a| a.analysis).map_err(FrameFault::into_infer));
            ControlFlow::Continue(())
        });
        if let Err(e) = started {
            sink(Err(e));
        }
    }
}

/// One frame prepared by a worker: its filled input tensor, waiting for the model.
struct Ready<J> {
    job: J,
    result: Result<(Prepared, Option<DecodedFrame>), FrameFault>,
    input: Vec<f32>,
}

/// What the workers share: the jobs and the free tensors, taken together under one lock so
/// that a frame's number is given only once a tensor is held for it.
struct Feed<I> {
    free: Receiver<Vec<f32>>,
    jobs: I,
    next_seq: u64,
}

/// Frames in, analyses out in input order. Dropping it stops the workers (frames already
/// taken are finished and discarded).
pub struct Pipeline<J> {
    results: Option<Receiver<(u64, Ready<J>)>>,
    free: Option<SyncSender<Vec<f32>>>,
    pending: BTreeMap<u64, Ready<J>>,
    next: u64,
    stop: Arc<AtomicBool>,
    workers: Vec<JoinHandle<()>>,
    options: PipelineOptions,
}

impl<J> std::fmt::Debug for Pipeline<J> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pipeline")
            .field("options", &self.options)
            .field("next", &self.next)
            .field("pending", &self.pending.len())
            .finish_non_exhaustive()
    }
}

impl<J: FrameJob> Pipeline<J> {
    /// Starts the workers on `jobs` (taken lazily, in order) for `engine`'s configuration.
    pub fn start<I>(engine: &Engine, jobs: I, options: PipelineOptions) -> Result<Self, InferError>
    where
        I: IntoIterator<Item = J>,
        I::IntoIter: Send + 'static,
    {
        let options = PipelineOptions {
            workers: options.workers.max(1),
            depth: options.depth.max(1),
            keep_frames: options.keep_frames,
        };
        let cfg = Arc::new(engine.config().clone());
        let item = engine.input_len();
        let (free_tx, free_rx) = sync_channel::<Vec<f32>>(options.depth);
        for _ in 0..options.depth {
            // capacity `depth`: never blocks
            let _ = free_tx.send(vec![0.0f32; item]);
        }
        let feed = Arc::new(Mutex::new(Feed {
            free: free_rx,
            jobs: jobs.into_iter(),
            next_seq: 0,
        }));
        let (done_tx, done_rx) = channel();
        let stop = Arc::new(AtomicBool::new(false));
        let mut workers = Vec::with_capacity(options.workers);
        let mut last_failure = None;
        for k in 0..options.workers {
            let (feed, done, stop, cfg) =
                (feed.clone(), done_tx.clone(), stop.clone(), cfg.clone());
            match std::thread::Builder::new()
                .name(format!("rgs-decode-{k}"))
                .spawn(move || worker(&cfg, &feed, &done, &stop, options.keep_frames))
            {
                Ok(w) => workers.push(w),
                Err(e) => {
                    tracing::error!(error = %e, "decode worker not started");
                    last_failure = Some(e);
                }
            }
        }
        drop(done_tx);
        if workers.is_empty()
            && let Some(e) = last_failure
        {
            return Err(InferError::NoWorkers(e));
        }
        Ok(Pipeline {
            results: Some(done_rx),
            free: Some(free_tx),
            pending: BTreeMap::new(),
            next: 0,
            stop,
            workers,
            options,
        })
    }

    /// The options it runs with.
    pub fn options(&self) -> PipelineOptions {
        self.options
    }

    /// The next frame in input order through the model; `None` when every frame is done.
    pub fn next(&mut self, engine: &mut Engine) -> Option<(J, Result<Analysed, FrameFault>)> {
        let ready = self.next_prepared()?;
        let Ready { job, result, input } = ready;
        let result = result.and_then(|(prepared, frame)| {
            engine
                .infer_prepared(prepared, &input)
                .map(|analysis| Analysed {
                    analysis,
                    frame: frame.unwrap_or_default(),
                })
                .map_err(FrameFault::from)
        });
        if let Some(free) = &self.free {
            // capacity `depth`, and this tensor was one of them: never blocks
            let _ = free.send(input);
        }
        Some((job, result))
    }

    fn next_prepared(&mut self) -> Option<Ready<J>> {
        loop {
            if let Some(r) = self.pending.remove(&self.next) {
                self.next += 1;
                return Some(r);
            }
            match self.results.as_ref()?.recv() {
                Ok((seq, r)) => {
                    self.pending.insert(seq, r);
                }
                // Every worker has ended: what is left is in order from the first pending.
                Err(_) => {
                    self.next = *self.pending.keys().next()?;
                }
            }
        }
    }
}

impl<J> Drop for Pipeline<J> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // No free tensor comes back: a worker waiting for one ends.
        self.free.take();
        self.results.take();
        self.pending.clear();
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

fn worker<J: FrameJob, I: Iterator<Item = J>>(
    cfg: &InferenceConfig,
    feed: &Mutex<Feed<I>>,
    done: &Sender<(u64, Ready<J>)>,
    stop: &AtomicBool,
    keep_frames: bool,
) {
    let mut prep = Prep::new(cfg);
    let mut scratch = Vec::new();
    loop {
        if stop.load(Ordering::Relaxed) {
            return;
        }
        let (seq, job, mut input) = {
            let mut f = feed.lock().unwrap_or_else(|e| e.into_inner());
            // The job first: with none left the worker ends at once, rather than wait
            // for a tensor that only a frame still to come would free.
            let Some(job) = f.jobs.next() else { return };
            let Ok(input) = f.free.recv() else { return };
            let seq = f.next_seq;
            f.next_seq += 1;
            (seq, job, input)
        };
        let result = prepare(&mut prep, cfg, &job, &mut scratch, &mut input, keep_frames);
        if done.send((seq, Ready { job, result, input })).is_err() {
            return;
        }
    }
}

fn prepare<J: FrameJob>(
    prep: &mut Prep,
    cfg: &InferenceConfig,
    job: &J,
    scratch: &mut Vec<u8>,
    input: &mut [f32],
    keep_frames: bool,
) -> Result<(Prepared, Option<DecodedFrame>), FrameFault> {
    let t = Instant::now();
    let loaded = job.load(scratch)?;
    let load_ms = t.elapsed().as_secs_f64() * 1e3;
    let name = loaded.name;
    let prepared = catch_unwind(AssertUnwindSafe(|| {
        prep.prepare_input(name, loaded.input, cfg, input)
    }));
    let mut p = match prepared {
        Ok(r) => r?,
        Err(panic) => {
            // A decoder bug on a hostile frame: that frame's fault, and fresh state after.
            *prep = Prep::new(cfg);
            let why = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "no message".into());
            return Err(InferError::frame(
                name,
                FrameError::Unsupported(format!("the decoder failed on it ({why})")),
            )
            .into());
        }
    };
    p.timings.read_ms += load_ms;
    p.started = t;
    let frame = keep_frames.then(|| std::mem::take(&mut prep.frame));
    Ok((p, frame))
}
