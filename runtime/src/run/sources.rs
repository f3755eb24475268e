//! Frame sets in: every camera's frames listed and matched by time (folders, lists, ROS 2
//! bags), or a live watch thread that hands the newest frame set to the loop.

use super::{RunError, RunOptions};
use rgs_engine::analyse::SetFrame;
use rgs_engine::plan::{RunPlan, folder_options};
use rgs_frames::{self as frames, FrameSet};
use rgs_profile::Source;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// A frame set and the moment the runtime received it (its latency budget counts from
/// then).
#[derive(Debug)]
pub struct Arrived {
    /// The frames.
    pub set: Arc<FrameSet>,
    /// When the runtime had the set.
    pub at: Instant,
    /// Frame sets replaced by newer ones before this one was taken (backpressure).
    pub dropped_before: u64,
}

/// Where frame sets come from.
#[derive(Debug)]
pub enum Sets {
    /// Every camera's frames listed up front and matched into sets.
    Batch(std::vec::IntoIter<Arc<FrameSet>>),
    /// Folders watched as the cameras write them.
    Live {
        /// The single-slot mailbox the watch thread fills.
        mailbox: Arc<Mailbox>,
        /// The watch thread.
        thread: Option<std::thread::JoinHandle<()>>,
        /// Live frame sets to skip (already decided before a resume).
        skip: u64,
        /// The cameras' streams' states (a survey on RTSP streams).
        streams: Vec<rgs_sources::rtsp::StatusHandle>,
    },
}

impl Sets {
    /// Opens the sources of a plan; `skip` sets already in the log are passed over.
    pub fn open(plan: &RunPlan, opts: &RunOptions, skip: u64) -> Result<Sets, RunError> {
        if !opts.live
            && let Some(batch) = batch_sources(plan, opts)?
        {
            let mut it = batch
                .into_iter()
                .map(Arc::new)
                .collect::<Vec<_>>()
                .into_iter();
            for _ in 0..skip {
                if it.next().is_none() {
                    break;
                }
            }
            return Ok(Sets::Batch(it));
        }
        let mailbox = Arc::new(Mailbox::default());
        let overridden = plan
            .profile
            .cameras
            .iter()
            .any(|c| opts.frames_override.contains_key(c.id.as_str()));
        let (thread, streams, skip) = if super::streams::is_stream_survey(plan) && !overridden {
            // A resumed stream survey goes on with the frames the cameras send now: none of
            // them was decided before.
            let (thread, streams) = super::streams::start(plan, mailbox.clone())?;
            (thread, streams, 0)
        } else {
            (start_live(plan, mailbox.clone(), opts)?, Vec::new(), skip)
        };
        Ok(Sets::Live {
            mailbox,
            thread: Some(thread),
            skip,
            streams,
        })
    }

    /// The cameras' streams' states (empty unless the survey is on RTSP streams).
    pub fn streams(&self) -> Vec<rgs_sources::rtsp::StatusHandle> {
        match self {
            Sets::Live { streams, .. } => streams.clone(),
            Sets::Batch(_) => Vec::new(),
        }
    }

    /// Frame sets left to decide, when known up front.
    pub fn remaining(&self) -> Option<u64> {
        match self {
            Sets::Batch(it) => Some(it.len() as u64),
            Sets::Live { .. } => None,
        }
    }

    /// The frames of the sets left, in order, as pipeline jobs: every frame of a folder,
    /// list or bag is known up front, so decode workers can run ahead of the loop. `None`
    /// in live mode (the newest frame set wins; nothing is decoded ahead).
    pub fn pipeline_jobs(&self, max_bytes: u64) -> Option<Vec<SetFrame>> {
        match self {
            Sets::Batch(it) => Some(SetFrame::all(it.as_slice(), max_bytes)),
            Sets::Live { .. } => None,
        }
    }

    /// The next frame set, waiting for it in live mode; `None` at the end of the survey.
    pub fn next_set(&mut self) -> Option<Arrived> {
        match self {
            Sets::Batch(it) => it.next().map(|set| Arrived {
                set,
                at: Instant::now(),
                dropped_before: 0,
            }),
            Sets::Live { mailbox, skip, .. } => loop {
                let a = mailbox.take()?;
                // On resume, live frame sets already decided are skipped by count.
                if *skip > 0 {
                    *skip -= 1;
                    continue;
                }
                return Some(a);
            },
        }
    }

    /// As [`Sets::next_set`], but a live wait wakes every [`WAIT_TICK`] to call `tick` with
    /// whether the watch thread still runs (a healthy wait); `tick` returning false ends
    /// the wait with `None` (a stop was asked for).
    pub fn next_set_waiting(&mut self, tick: &mut dyn FnMut(bool) -> bool) -> Option<Arrived> {
        match self {
            Sets::Batch(_) => self.next_set(),
            Sets::Live {
                mailbox,
                skip,
                thread,
                ..
            } => loop {
                let a = match mailbox.take_within(WAIT_TICK) {
                    Taken::Set(a) => a,
                    Taken::Closed => return None,
                    Taken::Waiting => {
                        let healthy = thread.as_ref().is_some_and(|t| !t.is_finished());
                        if !tick(healthy) {
                            return None;
                        }
                        continue;
                    }
                };
                if *skip > 0 {
                    *skip -= 1;
                    continue;
                }
                return Some(a);
            },
        }
    }

    /// Stops the live thread (if any) and waits for it.
    pub fn close(&mut self) {
        if let Sets::Live {
            mailbox, thread, ..
        } = self
        {
            mailbox.close_slot();
            if let Some(t) = thread.take() {
                let _ = t.join();
            }
        }
    }
}

impl Drop for Sets {
    fn drop(&mut self) {
        self.close();
    }
}

/// Every camera's frames, matched into sets; `None` when a camera is a live `watch` source.
fn batch_sources(plan: &RunPlan, opts: &RunOptions) -> Result<Option<Vec<FrameSet>>, RunError> {
    let mut per_camera = Vec::new();
    let mut ids = Vec::new();
    for cam in &plan.profile.cameras {
        let id = cam.id.to_string();
        let err = |source| RunError::Frames {
            camera: id.clone(),
            source,
        };
        let fopts = folder_options(plan, cam);
        let frames = if let Some(dir) = opts.frames_override.get(&id) {
            frames::folder(&id, dir, &fopts).map_err(err)?
        } else {
            match &cam.source {
                Source::Folder(d) => {
                    frames::folder(&id, &d.resolve(&plan.base), &fopts).map_err(err)?
                }
                Source::List(f) => {
                    frames::list(&id, &f.resolve(&plan.base), &fopts).map_err(err)?
                }
                Source::Mcap(m) => {
                    let limits = &plan.profile.classifier.frame_limits;
                    let limits = rgs_sources::FrameLimits {
                        max_bytes: limits.max_bytes.get(),
                        max_pixels: limits.max_pixels.get(),
                    };
                    let bag = m.path.resolve(&plan.base);
                    rgs_sources::mcap(&id, &bag, m.topic.as_str(), &limits).map_err(err)?
                }
                Source::Watch(_) | Source::Rtsp(_) => return Ok(None),
            }
        };
        per_camera.push(frames);
        ids.push(id);
    }
    Ok(Some(frames::match_frame_sets(
        &ids,
        per_camera,
        plan.profile.frame_sync.tolerance_ms.get(),
    )))
}

/// How often a live wait wakes to tell the loop it is still waiting.
pub const WAIT_TICK: Duration = Duration::from_millis(100);

/// What a bounded wait on the mailbox found.
enum Taken {
    Set(Arrived),
    Closed,
    Waiting,
}

/// A single-slot mailbox: the newest frame set wins, replaced ones are counted.
#[derive(Debug, Default)]
pub struct Mailbox {
    slot: Mutex<MailboxSlot>,
    cv: Condvar,
}

#[derive(Debug, Default)]
struct MailboxSlot {
    set: Option<(FrameSet, Instant)>,
    replaced: u64,
    closed: bool,
}

impl Mailbox {
    fn put_set(&self, set: FrameSet) {
        let mut g = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        if g.set.replace((set, Instant::now())).is_some() {
            g.replaced += 1;
        }
        self.cv.notify_one();
    }

    fn close_slot(&self) {
        let mut g = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        g.closed = true;
        self.cv.notify_one();
    }

    /// The next set and how many were dropped before it; `None` when closed and empty.
    fn take(&self) -> Option<Arrived> {
        let mut g = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        loop {
            if let Some((set, at)) = g.set.take() {
                let dropped_before = std::mem::take(&mut g.replaced);
                return Some(Arrived {
                    set: Arc::new(set),
                    at,
                    dropped_before,
                });
            }
            if g.closed {
                return None;
            }
            g = self.cv.wait(g).unwrap_or_else(|e| e.into_inner());
        }
    }

    /// As [`Mailbox::take`], waiting at most `d`.
    fn take_within(&self, d: Duration) -> Taken {
        let end = Instant::now() + d;
        let mut g = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        loop {
            if let Some((set, at)) = g.set.take() {
                let dropped_before = std::mem::take(&mut g.replaced);
                return Taken::Set(Arrived {
                    set: Arc::new(set),
                    at,
                    dropped_before,
                });
            }
            if g.closed {
                return Taken::Closed;
            }
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Taken::Waiting;
            }
            g = self
                .cv
                .wait_timeout(g, left)
                .map(|(g, _)| g)
                .unwrap_or_else(|e| e.into_inner().0);
        }
    }

    fn closed(&self) -> bool {
        self.slot.lock().map(|g| g.closed).unwrap_or(true)
    }
}

impl super::streams::SetSink for Mailbox {
    fn put(&self, set: FrameSet) {
        self.put_set(set);
    }
    fn close(&self) {
        self.close_slot();
    }
    fn is_closed(&self) -> bool {
        self.closed()
    }
}

/// Starts the thread that watches every camera's folder and fills the mailbox.
fn start_live(
    plan: &RunPlan,
    mailbox: Arc<Mailbox>,
    opts: &RunOptions,
) -> Result<std::thread::JoinHandle<()>, RunError> {
    let mut watches = Vec::new();
    let mut ids = Vec::new();
    for cam in &plan.profile.cameras {
        let id = cam.id.to_string();
        let idle_of = |s: Option<rgs_profile::Positive>, default: f64| {
            Duration::from_secs_f64(s.map(|s| s.get()).unwrap_or(default))
        };
        let (dir, idle) = match (&cam.source, opts.frames_override.get(&id)) {
            (Source::Watch(w), Some(d)) => (d.clone(), idle_of(w.stop_after_idle_s, 10.0)),
            (_, Some(d)) => (d.clone(), Duration::from_secs(10)),
            (Source::Watch(w), None) => (
                w.dir.resolve(&plan.base),
                idle_of(w.stop_after_idle_s, 30.0),
            ),
            (_, None) => {
                return Err(RunError::Frames {
                    camera: id,
                    source: frames::SourceError::Io {
                        path: plan.base.clone(),
                        source: std::io::Error::other(
                            "live mode needs every camera to be a `watch` source or a --frames folder",
                        ),
                    },
                });
            }
        };
        watches.push(rgs_sources::Watch::new(
            &id,
            &dir,
            idle,
            folder_options(plan, cam),
        ));
        ids.push(id);
    }
    let thread = std::thread::Builder::new()
        .name("rgs-live-frames".into())
        .spawn(move || {
            while !mailbox.closed() {
                let mut set = FrameSet {
                    frames: Vec::new(),
                    missing: Vec::new(),
                };
                let mut ended = 0;
                for (i, w) in watches.iter_mut().enumerate() {
                    match w.next_frame() {
                        Ok(Some(f)) => set.frames.push(f),
                        Ok(None) => {
                            ended += 1;
                            set.missing.push(ids[i].clone());
                        }
                        Err(e) => {
                            tracing::error!(camera = %ids[i], error = %e, "camera watch failed");
                            ended += 1;
                            set.missing.push(ids[i].clone());
                        }
                    }
                }
                if ended == watches.len() {
                    break;
                }
                mailbox.put_set(set);
            }
            mailbox.close_slot();
        })
        .map_err(|e| RunError::Output {
            what: "live frame thread",
            path: String::new(),
            message: e.to_string(),
        })?;
    Ok(thread)
}
