//! The loop: for every frame set, analyse, decide, check the deadline, actuate, record
//! (fsynced before the next set), and at the end the products.

use super::console::{CrewLog, config, live_frames};
use super::outputs::{Retention, disk_full};
use super::products::{write_overlay, write_products};
use super::service::Notifier;
use super::sources::Sets;
use super::{OutputPaths, RunError, RunOptions, Survey};
use rgs_dispense::schedule::{Fired, Hooks};
use rgs_dispense::sink::Sink;
use rgs_engine::actuate::STOPPING_OUTCOME;
use rgs_engine::analyse::{
    AnalysisFault, CameraFrame, SetFrame, analyse_set, analyse_set_with, camera_sides,
};
use rgs_engine::progress::Progress;
use rgs_engine::record::{
    Actuator, CANCEL_ENDED, CANCEL_PAUSED, CANCEL_RESUMED, CANCEL_STOPPING, MAX_FINISH_WAIT,
    SetInfo, decide_set,
};
use rgs_engine::summary::RunSummary;
use rgs_frames::{Frame, FrameSet};
use rgs_infer::{Pipeline, PipelineOptions};
use rgs_log::*;
use rgs_products::report;
use rgs_profile::TriggerSink;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The `STATUS=` line: sets done and drops.
fn service_status(s: &RunSummary, resumed: u64) -> String {
    format!(
        "{} frame sets decided ({} before this run), {} devices dropped, {} fail-safe, {} dropped under backpressure",
        resumed + s.sets,
        resumed,
        s.drops,
        s.fail_safe,
        s.dropped_sets
    )
}

/// Takes the overlays `outputs.retention` removed off the report's list.
fn forget_removed(overlays: &mut Vec<(u64, String)>, removed: Vec<std::path::PathBuf>) {
    if removed.is_empty() {
        return;
    }
    let names: std::collections::BTreeSet<String> = removed
        .iter()
        .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().to_string()))
        .collect();
    overlays.retain(|(_, n)| !names.contains(n));
}

/// The timer thread's hooks: a timed drop due while the crew's pause or a stop signal is in
/// force is held (cancelled, never sent); each one sent, refused or held gets its trigger
/// line in the log at once.
fn timer_hooks(crew: &Arc<CrewLog>, stop: &super::service::Stop) -> Hooks {
    let (c, s) = (crew.clone(), stop.clone());
    let hold = move || {
        if s.requested() {
            return Some(CANCEL_STOPPING.to_string());
        }
        c.lock().paused.as_ref().map(|_| CANCEL_PAUSED.to_string())
    };
    let c = crew.clone();
    let on_fired = move |f: &Fired| {
        let line = rgs_engine::timed::fired_record(f);
        if let Err(e) = c.lock().log.append_trigger(&line) {
            tracing::error!(seq = line.seq, dispenser = %line.dispenser, error = %e, "the trigger line could not be written to the decision log");
        }
    };
    Hooks {
        on_fired: Some(Box::new(on_fired)),
        hold: Some(Box::new(hold)),
    }
}

/// Writes trigger lines (cancelled timed drops) to the log.
fn append_triggers(crew: &CrewLog, lines: &[TriggerRecord]) -> Result<(), RunError> {
    let mut g = crew.lock();
    for t in lines {
        g.log.append_trigger(t)?;
    }
    Ok(())
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl Survey {
    /// Runs the survey to its end (or `max_sets`, or a stop signal), writing the outputs.
    pub fn run(&mut self, out: &OutputPaths, opts: &RunOptions) -> Result<RunSummary, RunError> {
        let stop = &opts.stop;
        let mut notify = Notifier::from_env();
        let taken = super::outputs::take(out, opts.resume)?;
        let out = &taken.out;
        let (log, resumed) = DecisionLog::open(&out.decision_log, taken.resume)?;
        let earlier = if resumed.is_some() {
            read_log(&out.decision_log)?.records
        } else {
            Vec::new()
        };
        if let Some(r) = resumed
            .as_ref()
            .filter(|r| r.records > 0 || r.dropped_torn_bytes > 0)
        {
            tracing::info!(
                log = %out.decision_log.display(),
                records = r.records,
                torn_bytes = r.dropped_torn_bytes,
                "resuming the decision log"
            );
            if let Some(p) = &r.paused {
                tracing::warn!(
                    from_seq = p.from_seq,
                    client = %p.client,
                    "the crew's pause is still in force: drops stay held until the crew resumes"
                );
            }
        }
        let paused = resumed.as_ref().and_then(|r| r.paused.clone());
        let crew = Arc::new(CrewLog::new(log, paused.clone()));
        let console = match &opts.serve {
            Some(serve) => {
                let c = rgs_console::Console::start(config(&self.plan, serve), crew.clone())?;
                c.seed(&earlier, paused);
                eprintln!("{}", serve.banner(c.local_addr()));
                Some(c)
            }
            None => None,
        };
        let sink = match &self.plan.profile.dispenser.trigger {
            TriggerSink::Stdout => Sink::Stdout,
            TriggerSink::File(p) => Sink::file(&p.resolve(&self.plan.base))?,
            TriggerSink::Udp(a) => Sink::udp(a.as_str())?,
            TriggerSink::Tcp(a) => Sink::tcp(a.as_str())?,
            TriggerSink::Serial(s) => Sink::Serial(rgs_dispense::serial::SerialSink::open(
                s.device.as_path(),
                s.baud.get(),
                s.ack_timeout_ms
                    .map(|t| Duration::from_millis(u64::from(t.get()))),
            )?),
        };
        let mut position = self
            .plan
            .profile
            .gps
            .as_ref()
            .map(super::position::Position::start)
            .transpose()?;
        let mut actuator = Actuator::new(&self.plan, &earlier, sink, timer_hooks(&crew, stop))
            .map_err(RunError::Timer)?;
        if let Some(r) = &resumed {
            // A trigger scheduled before the cut and never sent stays unsent.
            let cancelled: Vec<TriggerRecord> = r
                .unsent
                .iter()
                .map(|(seq, d, due)| {
                    tracing::warn!(seq, dispenser = %d, "a timed drop of the cut run was never sent: cancelled, not sent now");
                    rgs_engine::timed::cancelled_record(*seq, d, *due, CANCEL_RESUMED)
                })
                .collect();
            append_triggers(&crew, &cancelled)?;
        }
        let mut summary = RunSummary {
            resumed: earlier.len() as u64,
            provider: self.provider(),
            outputs: Some(out.clone()),
            ..RunSummary::default()
        };
        let skip = crew.lock().log.next_seq();
        let mut sets = Sets::open(&self.plan, opts, skip)?;
        let total_sets = sets.remaining().map(|r| r + skip);
        let keep_frames = out.overlays.is_some() || console.is_some();
        let streams = sets.streams();
        let copies = out
            .frames
            .clone()
            .zip(self.plan.profile.outputs.frames.clone());
        let max_bytes = self.engine.config().max_bytes;
        let jobs = sets
            .pipeline_jobs(max_bytes)
            .filter(|_| opts.decode_workers != Some(0));
        let mut pipeline = match jobs {
            Some(jobs) => {
                let mut options =
                    PipelineOptions::for_engine(&self.engine).keeping_frames(keep_frames);
                if let Some(w) = opts.decode_workers {
                    options.workers = w;
                    options.depth = w + 1;
                }
                tracing::info!(
                    workers = options.workers,
                    depth = options.depth,
                    "decode workers ahead of the model"
                );
                summary.decode_workers = options.workers;
                Some(Pipeline::start(&self.engine, jobs, options)?)
            }
            None => None,
        };
        summary.console = console.as_ref().map(rgs_console::Console::local_addr);
        let mut retention = Retention::new(out, self.plan.profile.outputs.retention);
        notify.ready(&format!(
            "surveying: {} frame sets in the log, decision log {}",
            skip,
            out.decision_log.display()
        ));
        let progress = Progress::new(opts.progress, total_sets, "frame sets");
        progress.set_position(skip);
        let (mut t_ad, mut t_loop, mut t_record) = (Vec::new(), Vec::new(), Vec::new());
        let mut last_record_ms = 0.0;
        let mut overlays = Vec::new();
        let mut seq = skip;
        let mut ended = None;
        loop {
            if stop.requested() {
                break;
            }
            if opts.max_sets.is_some_and(|m| seq >= m) {
                ended = Some(format!("--max-sets {} reached", seq));
                break;
            }
            let status = |s: &RunSummary| service_status(s, skip);
            let arrived = sets.next_set_waiting(&mut |healthy| {
                if healthy {
                    notify.alive(|| format!("{}; waiting for frames", status(&summary)));
                }
                if let Some(c) = &console {
                    super::console::publish_streams(c, &streams);
                }
                !stop.requested()
            });
            let Some(arrived) = arrived else {
                if !stop.requested() {
                    ended = Some("the frames ran out".to_string());
                }
                break;
            };
            if arrived.dropped_before > 0 {
                tracing::warn!(
                    seq,
                    dropped = arrived.dropped_before,
                    "backpressure: newer frame sets replaced older ones that were never analysed"
                );
            }
            summary.dropped_sets += arrived.dropped_before;
            let t0 = Instant::now();
            let at_arrival = arrived.at;
            let overlays_before = overlays.len();
            let (mut rec, frames) = self.frame_set(
                seq,
                &arrived,
                out,
                Inputs {
                    pipeline: pipeline.as_mut(),
                    position: position.as_mut(),
                },
                console.is_some(),
            );
            let analysis_decision_ms = ms_since(t0);
            rec.runtime = Some(self.runtime.clone());
            {
                // One lock for the pause, the trigger and the record: a crew control lands
                // between frame sets, never inside one. After a stop signal, the set in hand
                // is recorded with its drops held.
                let mut crew = crew.lock();
                let held = if stop.requested() {
                    Some(STOPPING_OUTCOME)
                } else {
                    crew.paused.as_ref().map(|_| PAUSED_OUTCOME)
                };
                actuator.settle(&mut summary);
                if held == Some(PAUSED_OUTCOME) && actuator.waiting() > 0 {
                    for t in actuator.cancel(CANCEL_PAUSED, &mut summary) {
                        crew.log.append_trigger(&t)?;
                    }
                }
                actuator.apply_held(&mut rec, &mut summary, held, Some(at_arrival));
                rec.latency_ms.record = last_record_ms;
                rec.written_at_ms = rgs_engine::record::now_ms();
                let tr = Instant::now();
                match crew.log.append(&rec) {
                    Ok(()) => {}
                    Err(LogError::Io { path, source }) if disk_full(&source) => {
                        let sent = rec.actuation.iter().any(|a| a.triggered);
                        summary.disk_full = Some(format!(
                            "the disk is full: frame set {seq}'s record could not be written to {} ({source}){}",
                            path.display(),
                            if sent { "; its drop had been sent" } else { "" }
                        ));
                        break;
                    }
                    Err(e) => return Err(e.into()),
                }
                last_record_ms = ms_since(tr);
            }
            // The overlays after the drop and its record: their bands say what the
            // dispensers did (a timed drop's final word is drawn at the end of the run), and
            // drawing them never delays a trigger.
            if let Some(dir) = &out.overlays {
                let classes = self.plan.profile.classifier.classes.names();
                for cam in &frames {
                    match write_overlay(dir, out.overlay_ext, cam, &rec, classes) {
                        Ok(name) => overlays.push((seq, name)),
                        Err(e) => {
                            tracing::warn!(seq, camera = %cam.camera, error = %e, "overlay not written")
                        }
                    }
                }
            }
            let mut copied = Vec::new();
            if let Some((dir, c)) = &copies
                && seq.is_multiple_of(u64::from(c.every_n.get()))
            {
                copied = super::copies::write_copies(dir, &arrived.set, seq, c.quality.get());
            }
            let frames = if console.is_some() {
                frames
            } else {
                Vec::new()
            };
            if let Some(c) = &console {
                super::console::publish_streams(c, &streams);
                c.publish(
                    &rec,
                    rgs_console::Published {
                        frames: live_frames(frames, &rec),
                        inventories: actuator.inventories(),
                        gps: position.as_ref().map(super::position::Position::view),
                    },
                );
            }
            t_record.push(last_record_ms);
            t_ad.push(analysis_decision_ms);
            t_loop.push(ms_since(t0));
            summary.count(&rec);
            progress.inc(1);
            seq += 1;
            if let Some(r) = retention.as_mut()
                && (out.overlays.is_some() || copies.is_some())
            {
                if let Some(dir) = &out.overlays {
                    for (_, name) in &overlays[overlays_before..] {
                        r.wrote(dir.join(name));
                    }
                }
                for p in copied {
                    r.wrote(p);
                }
                forget_removed(&mut overlays, r.enforce());
            }
            notify.alive(|| service_status(&summary, skip));
            if let Some(why) = actuator.stop_reason() {
                tracing::warn!("{why}: ending the survey");
                summary.stopped_early = Some(why.to_string());
                ended = Some(why.to_string());
                break;
            }
            if let Some(t) = opts.throttle {
                stop.sleep(t);
            }
        }
        if stop.requested() {
            summary.stopped_by = Some(stop.cause().to_string());
        }
        // Timed drops still queued: sent at their moment when the frames ran out, cancelled
        // (and never sent) when a signal, the crew's pause or a full disk ended the run.
        let cancelled = if summary.disk_full.is_some() {
            actuator.cancel(CANCEL_ENDED, &mut summary)
        } else if stop.requested() {
            actuator.cancel(CANCEL_STOPPING, &mut summary)
        } else {
            actuator.finish(MAX_FINISH_WAIT, CANCEL_ENDED, &mut summary)
        };
        if summary.disk_full.is_none() {
            append_triggers(&crew, &cancelled)?;
        }
        let status = match (&summary.stopped_by, &summary.disk_full) {
            (_, Some(why)) => why.clone(),
            (Some(sig), None) => format!("{sig}: stopping; {}", service_status(&summary, skip)),
            (None, None) => format!("ending; {}", service_status(&summary, skip)),
        };
        notify.stopping(&status);
        drop(pipeline);
        sets.close();
        progress.finish();
        if let Some(c) = &console {
            let why = summary
                .disk_full
                .clone()
                .or_else(|| summary.stopped_early.clone())
                .or_else(|| {
                    summary
                        .stopped_by
                        .as_ref()
                        .map(|s| format!("stopped by {s}"))
                })
                .unwrap_or_else(|| format!("{} frame sets decided", summary.sets));
            c.publish_end(&why);
        }
        drop(console);
        summary.alarm = self.policies.alarm_raised();
        summary.median_analysis_decision_ms = median(t_ad);
        summary.median_loop_ms = median(t_loop);
        summary.median_record_ms = median(t_record);
        if summary.disk_full.is_some() {
            // Nothing more is written: the log holds every whole record, and resumes.
            return Ok(summary);
        }
        let products = write_products(
            out,
            report::ReportInfo {
                profile_name: self.plan.profile.name.to_string(),
                description: self.plan.profile.description.clone(),
                overlays,
                dropped_sets: summary.dropped_sets,
            },
        );
        match products {
            Err(RunError::DiskFull {
                what,
                path,
                message,
            }) => {
                summary.disk_full = Some(format!(
                    "the disk is full: the {what} {path} could not be written ({message})"
                ));
                return Ok(summary);
            }
            r => r?,
        }
        if let Some(r) = retention.as_mut() {
            r.enforce();
            summary.overlays_removed = r.removed();
        }
        if let Some(reason) = ended.filter(|_| summary.stopped_by.is_none()) {
            RunEnd {
                records: skip + summary.sets,
                ended_at_ms: rgs_engine::record::now_ms(),
                reason,
            }
            .write(&out.decision_log)?;
        }
        drop(taken);
        Ok(summary)
    }

    /// Analyses and decides one frame set (never fails: faults become fail-safe decisions).
    /// With a pipeline, the set's frames come from its decode workers (in order), and the
    /// set's latency counts from when the first of them began to be read. Returns the record
    /// and, with overlays on or `keep` (the console), the decoded frames.
    fn frame_set(
        &mut self,
        seq: u64,
        arrived: &super::sources::Arrived,
        out: &OutputPaths,
        inputs: Inputs<'_>,
        keep: bool,
    ) -> (DecisionRecord, Vec<CameraFrame>) {
        let Inputs { pipeline, position } = inputs;
        let set = &arrived.set;
        let p = &self.plan.profile;
        let classes = p.classifier.classes.names().to_vec();
        let sides = camera_sides(&self.plan);
        let keep_frames = out.overlays.is_some() || keep;
        let level = p.classifier.level;
        let mut at = arrived.at;
        let mut analysed = match pipeline {
            None => analyse_set(
                &mut self.engine,
                set,
                &sides,
                level,
                &classes,
                keep_frames,
                seq,
            ),
            Some(pipeline) => {
                let engine = &mut self.engine;
                let mut index = 0;
                analyse_set_with(set, &sides, level, &classes, keep_frames, seq, |f| {
                    let r = pipeline_frame(pipeline, engine, set, index, f);
                    index += 1;
                    if let Ok(a) = &r {
                        let began = Duration::from_secs_f64(a.analysis.timings.total_ms / 1e3);
                        at = at.min(Instant::now().checked_sub(began).unwrap_or(at));
                    }
                    r
                })
            }
        };
        if !set.missing.is_empty() {
            tracing::warn!(seq, missing = ?set.missing, "frame set without a frame from every camera");
        }
        let frames = std::mem::take(&mut analysed.frames);
        let provider = self.provider();
        let mut info = SetInfo::of(seq, set, arrived.dropped_before).correct_clocks(&self.plan);
        if let Some(p) = position {
            info.motion = p.motion(info.timestamp_ms);
            info.gps_clock_offset_ms = p.clock_offset(seq);
            if let Some((gps, fix)) = p.locate(info.seq, info.timestamp_ms, info.gps.is_some()) {
                info.gps = Some(gps);
                info.gps_fix = Some(fix);
            }
            info.depth = p.depth(info.seq, info.timestamp_ms);
        }
        let rec = decide_set(
            &self.plan,
            &mut self.policies,
            &provider,
            info,
            analysed,
            Some(at),
        );
        (rec, if keep_frames { frames } else { Vec::new() })
    }
}

/// Where a frame set's frames and position come from besides its source: the decode
/// workers (folder, list and bag sources) and the boat's GPS (the profile's `gps`).
struct Inputs<'a> {
    pipeline: Option<&'a mut Pipeline<SetFrame>>,
    position: Option<&'a mut super::position::Position>,
}

/// The pipeline's next result, which is frame `index` of `set` (the jobs are the sets'
/// frames in order, and the loop takes the sets in that order).
fn pipeline_frame(
    pipeline: &mut Pipeline<SetFrame>,
    engine: &mut rgs_infer::Engine,
    set: &Arc<FrameSet>,
    index: usize,
    f: &Frame,
) -> Result<rgs_infer::Analysed, AnalysisFault> {
    match pipeline.next(engine) {
        Some((job, r)) if Arc::ptr_eq(&job.set, set) && job.index == index => {
            r.map_err(AnalysisFault::Pipeline)
        }
        _ => Err(AnalysisFault::LostPlace {
            frame: f.source.clone(),
        }),
    }
}
