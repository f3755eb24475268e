//! What a run did ([`RunSummary`], counted from the records it wrote) and where its
//! outputs go ([`OutputPaths`]).

use crate::plan::RunPlan;
use rgs_log::DecisionRecord;
use std::path::{Path, PathBuf};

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
    /// Decode workers that read frames ahead of the model (0: on the loop's thread).
    pub decode_workers: usize,
    /// Frame sets decided while the crew held actuation from the console.
    pub paused_sets: u64,
    /// Where the live console listened (`--serve`).
    pub console: Option<std::net::SocketAddr>,
    /// Where the run wrote (with `--resume auto`, the run folder it chose).
    pub outputs: Option<OutputPaths>,
    /// The signal that stopped the run (`SIGTERM`, `SIGINT`), if one did.
    pub stopped_by: Option<String>,
    /// Why the run stopped for lack of disk space, if it did.
    pub disk_full: Option<String>,
    /// Overlays removed to keep the outputs under `outputs.retention`.
    pub overlays_removed: u64,
}

impl RunSummary {
    /// Counts a written record.
    pub fn count(&mut self, rec: &DecisionRecord) {
        self.sets += 1;
        self.deploy_decisions += u64::from(rec.decision.deploy);
        self.drops += rec.actuation.iter().filter(|a| a.triggered).count() as u64;
        self.fail_safe += u64::from(rec.decision.fail_safe || rec.fail_safe_cause.is_some());
    }
}

/// Where the outputs of a run go.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputPaths {
    /// The decision log.
    pub decision_log: PathBuf,
    /// Overlay directory, when overlays are on.
    pub overlays: Option<PathBuf>,
    /// Overlay file extension.
    pub overlay_ext: &'static str,
    /// GeoJSON track.
    pub geojson: Option<PathBuf>,
    /// KML track (only when the profile asks for one).
    pub kml: Option<PathBuf>,
    /// HTML report.
    pub report: Option<PathBuf>,
    /// The copies of the cameras' frames (`outputs.frames`).
    pub frames: Option<PathBuf>,
}

impl OutputPaths {
    /// The plan's outputs, or all under `out_dir` when given.
    pub fn from_plan(plan: &RunPlan, out_dir: Option<&Path>) -> OutputPaths {
        let o = &plan.profile.outputs;
        let base = &plan.base;
        let overlay_ext = match o.overlays.format {
            rgs_profile::OverlayFormat::Jpeg => "jpg",
            rgs_profile::OverlayFormat::Png => "png",
        };
        match out_dir {
            Some(d) => OutputPaths {
                decision_log: d.join("decisions.jsonl"),
                overlays: o.overlays.enabled.then(|| d.join("overlays")),
                overlay_ext,
                geojson: Some(d.join("track.geojson")),
                kml: o.kml.as_ref().map(|_| d.join("track.kml")),
                report: Some(d.join("report.html")),
                frames: o.frames.as_ref().map(|_| d.join("frames")),
            },
            None => OutputPaths {
                decision_log: o.decision_log.resolve(base),
                overlays: o
                    .overlays
                    .dir
                    .as_ref()
                    .filter(|_| o.overlays.enabled)
                    .map(|d| d.resolve(base)),
                overlay_ext,
                geojson: o.geojson.as_ref().map(|g| g.resolve(base)),
                kml: o.kml.as_ref().map(|k| k.resolve(base)),
                report: o.report.as_ref().map(|r| r.resolve(base)),
                frames: o.frames.as_ref().map(|f| f.dir.resolve(base)),
            },
        }
    }

    /// The same outputs laid out in folder `d` as `--out d` lays them out (the next folder
    /// of a `--resume auto` chain).
    pub fn in_folder(&self, d: &Path) -> OutputPaths {
        OutputPaths {
            decision_log: d.join("decisions.jsonl"),
            overlays: self.overlays.as_ref().map(|_| d.join("overlays")),
            overlay_ext: self.overlay_ext,
            geojson: Some(d.join("track.geojson")),
            kml: self.kml.as_ref().map(|_| d.join("track.kml")),
            report: Some(d.join("report.html")),
            frames: self.frames.as_ref().map(|_| d.join("frames")),
        }
    }
}
