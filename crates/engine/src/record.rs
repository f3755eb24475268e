//! A frame set's record: the policies' decisions on its analysis, the deadline, and what the
//! dispensers did with it. `rgs run` and `rgs-batch` (an archive re-decided from analyses made
//! on a Ray cluster) both build every record here, so they decide and actuate alike.

use crate::actuate::{DEPTH_OUTCOME, LATE_OUTCOME, Moment, actuate, dispensers};
use crate::analyse::Analysed;
use crate::decide::Policies;
use crate::plan::RunPlan;
use crate::summary::RunSummary;
use crate::timed::Timing;
use rgs_dispense::dispenser::{Dispenser, TrackPoint};
use rgs_dispense::schedule::{Fired, Hooks, Pending, Scheduler};
use rgs_dispense::sink::Sink;
use rgs_log::TriggerRecord;
use rgs_log::{Analysis, DecisionRecord, FixSource, FrameRef, Gps, GpsFix, LOG_FORMAT};
use rgs_profile::{OnLate, WhenEmpty};
use std::collections::BTreeMap;
use std::time::Instant;

/// What a record says of the frames of its set.
#[derive(Debug, Clone, Default)]
pub struct SetInfo {
    /// Frame-set index.
    pub seq: u64,
    /// The frames, one per camera that delivered one.
    pub frames: Vec<FrameRef>,
    /// The set's time (the earliest frame time).
    pub timestamp_ms: Option<i64>,
    /// The set's position (the boat's fix nearest the set's time, else the first frame's).
    pub gps: Option<Gps>,
    /// Where `gps` came from.
    pub gps_fix: Option<GpsFix>,
    /// Sets dropped under backpressure before this one.
    pub dropped_before: u64,
    /// The water depth at the set's time (metres) and the reading's age (ms), from the echo
    /// sounder.
    pub depth: Option<(f64, u64)>,
    /// The boat's speed and course over ground at the set's time, from the GPS.
    pub motion: Option<rgs_log::Motion>,
    /// This machine's clock minus GPS time (ms), from the newest fix.
    pub gps_clock_offset_ms: Option<f64>,
}

impl SetInfo {
    /// A record's view of a frame set: its time is the earliest frame time.
    pub fn new(seq: u64, frames: Vec<FrameRef>, gps: Option<Gps>, dropped_before: u64) -> SetInfo {
        SetInfo {
            seq,
            timestamp_ms: frames.iter().filter_map(|f| f.timestamp_ms).min(),
            frames,
            gps_fix: gps.map(|_| GpsFix {
                source: FixSource::Exif,
                age_ms: None,
                interpolated: false,
            }),
            gps,
            dropped_before,
            depth: None,
            motion: None,
            gps_clock_offset_ms: None,
        }
    }

    /// Puts each frame's time on this machine's clock by its camera's
    /// `cameras[].clock_offset_ms` (the set's time follows): what GPS placement, the record
    /// and timed drops use.
    pub fn correct_clocks(mut self, plan: &RunPlan) -> SetInfo {
        for f in &mut self.frames {
            let offset = plan
                .profile
                .cameras
                .iter()
                .find(|c| c.id.as_str() == f.camera)
                .map_or(0, |c| i64::from(c.clock_offset_ms));
            if let Some(t) = f.timestamp_ms.as_mut() {
                *t += offset;
            }
        }
        self.timestamp_ms = self.frames.iter().filter_map(|f| f.timestamp_ms).min();
        self
    }

    /// The record's view of a frame set from a frame source.
    pub fn of(seq: u64, set: &rgs_frames::FrameSet, dropped_before: u64) -> SetInfo {
        let frames = set
            .frames
            .iter()
            .map(|f| {
                let mut r = frame_ref(&f.camera, &f.source, f.timestamp_ms);
                r.capture_basis = f.capture_basis.map(|b| match b {
                    rgs_frames::CaptureBasis::Rtcp => rgs_log::CaptureBasis::Rtcp,
                    rgs_frames::CaptureBasis::Arrival => rgs_log::CaptureBasis::Arrival,
                });
                r
            })
            .collect();
        SetInfo::new(seq, frames, set.gps().map(Into::into), dropped_before)
    }
}

/// A record's reference to one frame.
pub fn frame_ref(camera: &str, source: &str, timestamp_ms: Option<i64>) -> FrameRef {
    FrameRef {
        camera: camera.to_string(),
        source: source.to_string(),
        timestamp_ms,
        capture_basis: None,
    }
}

/// Now, ms since the Unix epoch.
pub fn now_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as u64)
        .unwrap_or(0)
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Decides an analysed frame set and builds its record (actuation still empty). With
/// `arrived`, the latency budget counts from then and a set over it gets `late_by_ms`; an
/// archive re-decided offline has no deadline (`None`).
pub fn decide_set(
    plan: &RunPlan,
    policies: &mut Policies,
    provider: &str,
    info: SetInfo,
    analysed: Analysed,
    arrived: Option<Instant>,
) -> DecisionRecord {
    let mut lat = analysed.latency;
    let seq = info.seq;
    let td = Instant::now();
    let geometry = crate::geometry::set_geometry(plan, info.depth);
    let context = crate::decide::frame_context(
        plan,
        info.gps.as_ref(),
        info.gps_fix.as_ref(),
        geometry.depth.as_ref(),
        geometry.budget_ms,
    );
    let decided = policies.decide(
        seq,
        info.timestamp_ms,
        &context,
        analysed.analysis.as_ref(),
        &analysed.missing,
        analysed.faults.first().map(String::as_str),
    );
    lat.decide = ms_since(td);
    let mut late_by_ms = None;
    if let Some(at) = arrived {
        // The deadline counts from when the runtime had the frame set to when its decision
        // is ready (a live set's wait in the mailbox included).
        lat.total = ms_since(at);
        late_by_ms = geometry
            .budget_ms
            .filter(|b| lat.total > *b)
            .map(|b| lat.total - b);
    } else {
        lat.total = lat.read + lat.decode + lat.preprocess + lat.inference + lat.decide;
    }
    if let Some(by) = late_by_ms {
        tracing::warn!(
            seq,
            total_ms = lat.total,
            late_by_ms = by,
            on_late = plan.profile.vessel.on_late.as_str(),
            "decision ready after the latency budget: the spot has left the view"
        );
    }
    let mut cause = decided
        .forced
        .clone()
        .or_else(|| analysed.faults.first().cloned());
    if decided.decision.fail_safe && cause.is_none() {
        cause = decided.decision.cause.clone();
    }
    let analysis = analysed.analysis;
    DecisionRecord {
        format: LOG_FORMAT,
        seq,
        written_at_ms: now_ms(),
        timestamp_ms: info.timestamp_ms,
        gps: info.gps,
        gps_fix: info.gps_fix,
        frames: info.frames,
        missing_cameras: analysed.missing,
        dropped_before: info.dropped_before,
        patch_classes: analysis
            .as_ref()
            .map(Analysis::patch_classes)
            .unwrap_or_default(),
        coverage: analysis.as_ref().and_then(Analysis::coral_coverage),
        analysis,
        decision: decided.decision,
        shadow: decided.shadow,
        actuation: Vec::new(),
        fail_safe_cause: cause,
        provider: Some(provider.to_string()),
        hashes: plan.hashes.clone(),
        runtime: None,
        latency_ms: lat,
        late_by_ms,
        depth: geometry.depth,
        budget_ms: geometry.budget_ms,
        motion: info.motion,
        gps_clock_offset_ms: info.gps_clock_offset_ms,
    }
}

/// The dispensers of a run and where their triggers go.
#[derive(Debug)]
pub struct Actuator {
    dispensers: BTreeMap<String, Dispenser>,
    scheduler: Scheduler,
    /// Timed drops queued and not yet sent, refused or cancelled: the point each is spaced
    /// from, to give it back.
    scheduled: BTreeMap<(u64, String), TrackPoint>,
    timing: Option<Timing>,
    on_late: OnLate,
    when_empty: WhenEmpty,
    depth_range: Option<rgs_profile::DepthRange>,
    started: Instant,
}

/// Why timed drops still queued are cancelled when a stop signal came.
pub const CANCEL_STOPPING: &str = "the run was stopped before its time";
/// Why timed drops still queued are cancelled when the crew paused actuation.
pub const CANCEL_PAUSED: &str = "the crew paused actuation before its time";
/// How long the end of a run waits for timed drops still queued to go out.
pub const MAX_FINISH_WAIT: std::time::Duration = std::time::Duration::from_secs(30);

/// Why timed drops still queued are cancelled when the run ends (its frames ran out, every
/// dispenser is empty) and they are still not due after [`MAX_FINISH_WAIT`], or the disk is
/// full. Drops counted before a dispenser ran out are real devices: the end waits for them.
pub const CANCEL_ENDED: &str = "the run ended before its time";
/// Why a resumed run cancels the timed drops its log says were never sent.
pub const CANCEL_RESUMED: &str =
    "the run was cut before its time; a resumed run never sends an old trigger";

impl Actuator {
    /// The plan's dispensers, restored from the records already in a resumed log, sending
    /// to `sink`; on the timer thread `hooks.hold` may hold a timed drop at its moment and
    /// `hooks.on_fired` runs after each (the run writes its trigger line there). Fails only
    /// when the timer thread cannot start.
    pub fn new(
        plan: &RunPlan,
        earlier: &[DecisionRecord],
        sink: Sink,
        hooks: Hooks,
    ) -> std::io::Result<Actuator> {
        Ok(Actuator {
            dispensers: dispensers(plan, earlier),
            scheduler: Scheduler::start(sink, hooks)?,
            scheduled: BTreeMap::new(),
            timing: Timing::of(plan),
            on_late: plan.profile.vessel.on_late,
            when_empty: plan.profile.dispenser.when_empty,
            depth_range: plan.profile.vessel.depth_m,
            started: Instant::now(),
        })
    }

    /// Every dispenser considers the record's decision (at the record's position and time;
    /// time since the start when the frames had none); fills `actuation` and its latency,
    /// and counts late sets in `summary`. With `paused` (the crew's pause from the console),
    /// no trigger is sent. An archive re-decided: timed drops are sent at once.
    pub fn apply(&mut self, rec: &mut DecisionRecord, summary: &mut RunSummary, paused: bool) {
        self.apply_held(
            rec,
            summary,
            paused.then_some(rgs_log::PAUSED_OUTCOME),
            None,
        );
    }

    /// As [`Actuator::apply`], with the drops held for the reason `held` names (its outcome:
    /// `paused` by the crew, `stopping` after a stop signal), and `arrived`, when the runtime
    /// had the set in a live run (timed drops are queued for their moment). Otherwise a set
    /// whose depth is outside the profile's `vessel.depth_m`, or unknown with a range set,
    /// drops nothing (outcome `depth`).
    pub fn apply_held(
        &mut self,
        rec: &mut DecisionRecord,
        summary: &mut RunSummary,
        held: Option<&'static str>,
        arrived: Option<Instant>,
    ) {
        let ta = Instant::now();
        let at = TrackPoint {
            gps: rec.gps,
            time_ms: rec
                .timestamp_ms
                .unwrap_or_else(|| self.started.elapsed().as_millis() as i64),
        };
        let late = rec.late_by_ms.is_some();
        let held = held.or_else(|| {
            self.depth_range
                .is_some_and(|r| !rec.depth.is_some_and(|d| r.contains(d.depth_m)))
                .then_some(DEPTH_OUTCOME)
        });
        rec.actuation = actuate(
            rec,
            Moment {
                at,
                late,
                on_late: self.on_late,
                held,
                timing: self.timing,
                arrived,
            },
            &mut self.dispensers,
            &self.scheduler,
            &mut self.scheduled,
        );
        rec.latency_ms.actuate = ms_since(ta);
        if late {
            summary.late += 1;
        }
        let skipped = rec.actuation.iter().any(|a| a.outcome == LATE_OUTCOME);
        summary.late_not_actuated += u64::from(skipped);
        if held == Some(rgs_log::PAUSED_OUTCOME) {
            summary.paused_sets += 1;
        }
    }

    /// Takes in what the timer thread did with timed drops since the last call: a sent one
    /// counts as a drop in `summary`, a refused one gives its device back. Returns them.
    pub fn settle(&mut self, summary: &mut RunSummary) -> Vec<Fired> {
        let fired = self.scheduler.drain();
        for f in &fired {
            let p = f.pending();
            let key = (p.trigger.seq, p.trigger.dispenser.clone());
            let point = self.scheduled.remove(&key);
            match f {
                Fired::Sent { .. } => summary.drops += 1,
                Fired::Failed { .. } | Fired::Held { .. } => {
                    match f {
                        Fired::Failed { error, .. } => {
                            tracing::error!(seq = key.0, dispenser = %key.1, error = %error, "timed trigger not delivered: the drop is not counted")
                        }
                        _ => {
                            tracing::warn!(seq = key.0, dispenser = %key.1, "timed drop held at its moment: not sent")
                        }
                    }
                    if let (Some(d), Some(point)) = (self.dispensers.get_mut(&key.1), point) {
                        d.give_back(point);
                    }
                }
            }
        }
        fired
    }

    /// Cancels every timed drop not yet sent, for `reason`: none of them is sent, each gives
    /// its device back, and the trigger lines to log are returned (after what the timer
    /// thread did until now, which `summary` counts).
    pub fn cancel(&mut self, reason: &str, summary: &mut RunSummary) -> Vec<TriggerRecord> {
        let cancelled = self.scheduler.cancel_all();
        self.settle(summary);
        self.give_back(cancelled, reason)
    }

    /// At the end of the frames: waits (at most `limit`) for the timed drops still queued to
    /// go out, then cancels what is left, as [`Actuator::cancel`].
    pub fn finish(
        &mut self,
        limit: std::time::Duration,
        reason: &str,
        summary: &mut RunSummary,
    ) -> Vec<TriggerRecord> {
        let left = self.scheduler.finish(limit);
        self.settle(summary);
        self.give_back(left, reason)
    }

    fn give_back(&mut self, pending: Vec<Pending>, reason: &str) -> Vec<TriggerRecord> {
        pending
            .into_iter()
            .map(|p| {
                let (seq, name) = (p.trigger.seq, p.trigger.dispenser.clone());
                if let (Some(d), Some(point)) = (
                    self.dispensers.get_mut(&name),
                    self.scheduled.remove(&(seq, name.clone())),
                ) {
                    d.give_back(point);
                }
                tracing::warn!(seq, dispenser = %name, due_ms = p.due_ms, "timed drop cancelled: {reason}");
                crate::timed::cancelled_record(seq, &name, p.due_ms, reason)
            })
            .collect()
    }

    /// Timed drops queued and not yet sent.
    pub fn waiting(&self) -> usize {
        self.scheduled.len()
    }

    /// Each dispenser's name and the devices it has left.
    pub fn inventories(&self) -> Vec<(String, u32)> {
        self.dispensers
            .iter()
            .map(|(n, d)| (n.clone(), d.inventory()))
            .collect()
    }

    /// Why the survey ends here: every dispenser is empty and the profile says
    /// `dispenser.when_empty: stop-run`.
    pub fn stop_reason(&self) -> Option<&'static str> {
        (self.when_empty == WhenEmpty::StopRun && self.dispensers.values().all(Dispenser::is_empty))
            .then_some(
                "every dispenser is empty and the profile says `dispenser.when_empty: stop-run`",
            )
    }
}
