//! The loop: for every frame set, analyse, decide, check the deadline, actuate, record
//! (fsynced before the next set), and at the end the products.

use super::actuate::{actuate, dispensers};
use super::analyse::analyse_set;
use super::products::{write_overlay, write_products};
use super::sources::Sets;
use super::{OutputPaths, RunError, RunOptions, Survey};
use rgs_profile::{Side, TriggerSink, WhenEmpty};
use rgs_survey::dispenser::{Dispenser, TrackPoint};
use rgs_survey::sink::Sink;
use rgs_survey::*;
use std::collections::BTreeMap;
use std::time::Instant;

/// What a run did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunSummary {
    /// Frame sets decided in this run.
    pub sets: u64,
    /// Frame sets already in the log when resuming.
    pub resumed: u64,
    /// Deploy decisions.
    pub deploy_decisions: u64,
    /// Devices dropped.
    pub drops: u64,
    /// Fail-safe decisions.
    pub fail_safe: u64,
    /// Frame sets dropped under backpressure.
    pub dropped_sets: u64,
    /// Frame sets whose decision was ready after the latency budget.
    pub late: u64,
    /// Late frame sets whose drop was not actuated (`vessel.on_late: skip`).
    pub late_not_actuated: u64,
    /// A policy plugin failed `max_consecutive_failures` frame sets in a row at least once.
    pub alarm: bool,
    /// Why the run ended before its frames did (`stop-run` with every dispenser empty).
    pub stopped_early: Option<String>,
    /// The execution provider in use.
    pub provider: String,
    /// Median ms of analysis + decision per frame set.
    pub median_analysis_decision_ms: f64,
    /// Median ms of the whole loop iteration (incl. actuation, record, fsync).
    pub median_loop_ms: f64,
    /// Median ms of the record write + fsync.
    pub median_record_ms: f64,
}

fn now_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as u64)
        .unwrap_or(0)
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
    /// Runs the survey to its end (or `max_sets`), writing the outputs.
    pub fn run(&mut self, out: &OutputPaths, opts: &RunOptions) -> Result<RunSummary, RunError> {
        let (mut log, resumed) = DecisionLog::open(&out.decision_log, opts.resume)?;
        let earlier = if resumed.is_some() {
            read_log(&out.decision_log)?.records
        } else {
            Vec::new()
        };
        if let Some(r) = &resumed {
            tracing::info!(
                records = r.records,
                torn_bytes = r.dropped_torn_bytes,
                "resuming the decision log"
            );
        }
        let mut dispensers = dispensers(&self.plan, &earlier);
        let mut sink = match &self.plan.profile.dispenser.trigger {
            TriggerSink::Stdout => Sink::Stdout,
            TriggerSink::File(p) => Sink::file(&p.resolve(&self.plan.base))?,
            TriggerSink::Udp(a) => Sink::udp(a.as_str())?,
            TriggerSink::Tcp(a) => Sink::tcp(a.as_str())?,
        };
        let mut summary = RunSummary {
            resumed: earlier.len() as u64,
            provider: self.provider(),
            ..RunSummary::default()
        };
        let skip = log.next_seq();
        let mut sets = Sets::open(&self.plan, opts, skip)?;
        let total_sets = sets.remaining().map(|r| r + skip);
        let started = Instant::now();
        let (mut t_ad, mut t_loop, mut t_record) = (Vec::new(), Vec::new(), Vec::new());
        let mut last_record_ms = 0.0;
        let mut overlays = Vec::new();
        let mut seq = skip;
        while opts.max_sets.is_none_or(|m| seq < m) {
            let Some(arrived) = sets.next_set() else {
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
            let mut rec = self.frame_set(seq, &arrived, out, &mut overlays);
            let analysis_decision_ms = ms_since(t0);
            let ta = Instant::now();
            let at = TrackPoint {
                gps: rec.gps,
                time_ms: rec
                    .timestamp_ms
                    .unwrap_or_else(|| started.elapsed().as_millis() as i64),
            };
            let late = rec.late_by_ms.is_some();
            rec.actuation = actuate(
                &rec,
                at,
                late,
                self.plan.profile.vessel.on_late,
                &mut dispensers,
                &mut sink,
            );
            rec.latency_ms.actuate = ms_since(ta);
            rec.latency_ms.record = last_record_ms;
            if late {
                summary.late += 1;
                let skipped = rec
                    .actuation
                    .iter()
                    .any(|a| a.outcome == super::actuate::LATE_OUTCOME);
                summary.late_not_actuated += u64::from(skipped);
            }
            let tr = Instant::now();
            log.append(&rec)?;
            last_record_ms = ms_since(tr);
            t_record.push(last_record_ms);
            t_ad.push(analysis_decision_ms);
            t_loop.push(ms_since(t0));
            summary.sets += 1;
            summary.deploy_decisions += u64::from(rec.decision.deploy);
            summary.drops += rec.actuation.iter().filter(|a| a.triggered).count() as u64;
            summary.fail_safe += u64::from(rec.decision.fail_safe || rec.fail_safe_cause.is_some());
            if opts.progress {
                progress(seq + 1, total_sets, started, summary.sets);
            }
            seq += 1;
            if self.plan.profile.dispenser.when_empty == WhenEmpty::StopRun
                && dispensers.values().all(Dispenser::is_empty)
            {
                let why = "every dispenser is empty and the profile says `dispenser.when_empty: stop-run`";
                tracing::warn!("{why}: ending the survey");
                summary.stopped_early = Some(why.to_string());
                break;
            }
            if let Some(t) = opts.throttle {
                std::thread::sleep(t);
            }
        }
        sets.close();
        if opts.progress {
            eprintln!();
        }
        summary.alarm = self.policies.alarm_raised();
        summary.median_analysis_decision_ms = median(t_ad);
        summary.median_loop_ms = median(t_loop);
        summary.median_record_ms = median(t_record);
        write_products(
            out,
            report::ReportInfo {
                profile_name: self.plan.profile.name.to_string(),
                description: self.plan.profile.description.clone(),
                overlays,
                dropped_sets: summary.dropped_sets,
            },
        )?;
        Ok(summary)
    }

    /// Analyses and decides one frame set (never fails: faults become fail-safe decisions),
    /// and writes its overlays.
    fn frame_set(
        &mut self,
        seq: u64,
        arrived: &super::sources::Arrived,
        out: &OutputPaths,
        overlays: &mut Vec<(u64, String)>,
    ) -> DecisionRecord {
        let set = &arrived.set;
        let p = &self.plan.profile;
        let classes = p.classifier.classes.names().to_vec();
        let sides: BTreeMap<String, Side> = p
            .cameras
            .iter()
            .map(|c| (c.id.to_string(), c.side))
            .collect();
        let analysed = analyse_set(
            &mut self.engine,
            set,
            &sides,
            p.classifier.level,
            &classes,
            out.overlays.is_some(),
            seq,
        );
        let mut lat = analysed.latency;
        if !set.missing.is_empty() {
            tracing::warn!(seq, missing = ?set.missing, "frame set without a frame from every camera");
        }
        let timestamp_ms = set.timestamp_ms();
        let td = Instant::now();
        let decided = self.policies.decide(
            seq,
            timestamp_ms,
            analysed.analysis.as_ref(),
            &analysed.missing,
            analysed.faults.first().map(String::as_str),
        );
        lat.decide = ms_since(td);
        // The deadline counts from when the runtime had the frame set to when its decision
        // is ready (a live set's wait in the mailbox included).
        lat.total = ms_since(arrived.at);
        let late_by_ms = self
            .plan
            .budget_ms()
            .filter(|b| lat.total > *b)
            .map(|b| lat.total - b);
        if let Some(by) = late_by_ms {
            tracing::warn!(
                seq,
                total_ms = lat.total,
                late_by_ms = by,
                on_late = self.plan.profile.vessel.on_late.as_str(),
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
        let rec = DecisionRecord {
            format: LOG_FORMAT,
            seq,
            written_at_ms: now_ms(),
            timestamp_ms,
            gps: set.gps(),
            frames: set
                .frames
                .iter()
                .map(|f| FrameRef {
                    camera: f.camera.clone(),
                    source: f.source.clone(),
                    timestamp_ms: f.timestamp_ms,
                })
                .collect(),
            missing_cameras: analysed.missing,
            dropped_before: arrived.dropped_before,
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
            provider: Some(self.provider()),
            hashes: self.plan.hashes.clone(),
            latency_ms: lat,
            late_by_ms,
        };
        if let Some(dir) = &out.overlays {
            for cam in &analysed.frames {
                match write_overlay(dir, out.overlay_ext, cam, &rec, &classes) {
                    Ok(name) => overlays.push((seq, name)),
                    Err(e) => {
                        tracing::warn!(seq, camera = %cam.camera, error = %e, "overlay not written")
                    }
                }
            }
        }
        rec
    }
}

fn progress(done: u64, total: Option<u64>, started: Instant, sets: u64) {
    let el = started.elapsed().as_secs_f64();
    let fps = if el > 0.0 { sets as f64 / el } else { 0.0 };
    let eta = match total {
        Some(t) if fps > 0.0 && t >= done => format!(" ETA {:.0} s", (t - done) as f64 / fps),
        _ => String::new(),
    };
    let of = total.map(|t| format!("/{t}")).unwrap_or_default();
    let bar = match total {
        Some(t) if t > 0 => {
            let n = (done * 30 / t) as usize;
            format!("[{}{}] ", "#".repeat(n.min(30)), ".".repeat(30 - n.min(30)))
        }
        _ => String::new(),
    };
    eprint!("\r{bar}{done}{of} frame sets, {fps:.1} frames/s{eta}   ");
}
