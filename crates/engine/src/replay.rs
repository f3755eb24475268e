//! `rgs replay LOG --profile P`: re-decides a recorded survey from its logged analyses (no
//! model needed) with another α, policy or plugin, and reports where decisions differ.
//! Replaying with the profile that recorded the log reproduces every decision bit for bit.
//! Re-analysed ([`replay_with`] with `reanalyse`), the profile's model runs again on each
//! record's frames (their logged `source` paths) first: what a new model would have decided.

use crate::decide::{Policies, PolicyLoadError};
use crate::plan::RunPlan;
use rgs_log::{Analysis, DecisionLog, DecisionRecord, LogError, LogReader, PolicyDecision};
use rgs_profile::Side;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One frame set whose decision changed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Difference {
    /// Frame-set index.
    pub seq: u64,
    /// Recorded: deploy, score.
    pub recorded: (bool, f32),
    /// Replayed: deploy, score.
    pub replayed: (bool, f32),
    /// Replayed reason.
    pub reason: String,
    /// The set's frames (their logged sources).
    pub frames: Vec<String>,
    /// Re-analysed: the patches whose class (argmax) the profile's model changed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub patches_changed: Option<u64>,
}

/// What a replay found.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ReplayReport {
    /// Records read.
    pub records: u64,
    /// Records re-decided (those with an analysis).
    pub redecided: u64,
    /// Records without an analysis (their frame could not be analysed): kept as recorded.
    pub without_analysis: u64,
    /// Records whose deploy flag changed.
    pub deploy_changed: u64,
    /// Records whose decision (deploy, score bits, reason or sides) is not identical.
    pub not_identical: u64,
    /// Deploy decisions recorded / replayed.
    pub deploys_recorded: u64,
    /// Deploy decisions replayed.
    pub deploys_replayed: u64,
    /// Records whose analysis the profile's model made again from their frames.
    pub reanalysed: u64,
    /// Patches (of re-analysed records) whose class the profile's model changed.
    pub patches_changed: u64,
    /// Re-decided records logged with another model than the profile's (by sha256): their
    /// logged analyses are the other model's unless re-analysed.
    pub other_model: u64,
    /// The first differences (at most 50).
    pub differences: Vec<Difference>,
    /// Every record whose deploy flag changed (`deploy_changed` of them): what the profile
    /// would have done otherwise.
    pub changed: Vec<Difference>,
}

fn identical(a: &PolicyDecision, b: &PolicyDecision) -> bool {
    a.deploy == b.deploy
        && a.score.to_bits() == b.score.to_bits()
        && a.reason == b.reason
        && a.per_side == b.per_side
        && a.coverage.map(f32::to_bits) == b.coverage.map(f32::to_bits)
        && a.fail_safe == b.fail_safe
}

/// Why a replay could not run or went wrong.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The plan's policies could not be loaded.
    #[error(transparent)]
    Policies(#[from] PolicyLoadError),
    /// The log could not be read, or the new log written.
    #[error(transparent)]
    Log(#[from] LogError),
    /// The profile's model could not be loaded to re-analyse.
    #[error("classifier.model: {0}")]
    Model(rgs_infer::InferError),
    /// A record's frame could not be analysed again.
    #[error("seq {seq}: cannot re-analyse: {message}")]
    Reanalyse {
        /// The record.
        seq: u64,
        /// Why.
        message: String,
    },
}

impl ReplayReport {
    /// True when every re-decided record is bit-identical to the recorded one.
    pub fn identical(&self) -> bool {
        self.not_identical == 0
    }
}

/// Re-decides every record of `log` with the plan's policies (the same decide path as
/// `rgs run`); with `out`, writes the re-decided records as a new log.
pub fn replay(log: &Path, plan: &RunPlan, out: Option<&Path>) -> Result<ReplayReport, ReplayError> {
    replay_with(log, plan, out, false, &crate::progress::Progress::hidden())
}

/// The analysis of a logged frame set made again by `engine` from the frames it names
/// (each camera the logged analysis has, from its frame's `source`, a path read as `rgs run`
/// reads a file); a frame that cannot be read or analysed is an error, not a missing camera.
fn reanalyse(
    engine: &mut rgs_infer::Engine,
    plan: &RunPlan,
    rec: &DecisionRecord,
    logged: &Analysis,
    sides: &BTreeMap<String, Side>,
) -> Result<Analysis, ReplayError> {
    let err = |message: String| ReplayError::Reanalyse {
        seq: rec.seq,
        message,
    };
    let mut frames = Vec::with_capacity(logged.cameras.len());
    for cam in &logged.cameras {
        let f = rec
            .frames
            .iter()
            .find(|f| f.camera == cam.id)
            .ok_or_else(|| err(format!("camera {} has an analysis but no frame", cam.id)))?;
        frames.push(rgs_frames::Frame {
            camera: f.camera.clone(),
            source: f.source.clone(),
            timestamp_ms: f.timestamp_ms,
            gps: None,
            capture_basis: None,
            payload: rgs_frames::Payload::File(PathBuf::from(&f.source)),
        });
    }
    let set = rgs_frames::FrameSet {
        frames,
        missing: Vec::new(),
    };
    let p = &plan.profile.classifier;
    let analysed = crate::analyse::analyse_set(
        engine,
        &set,
        sides,
        p.level,
        p.classes.names(),
        false,
        rec.seq,
    );
    if let Some(fault) = analysed.faults.first() {
        return Err(err(fault.clone()));
    }
    analysed
        .analysis
        .ok_or_else(|| err("no frame to analyse".into()))
}

/// Patches whose class (argmax digit) differs between two records' `patch_classes`.
fn changed_patches(a: &BTreeMap<String, String>, b: &BTreeMap<String, String>) -> u64 {
    let mut n = 0;
    for (cam, x) in a {
        let y = b.get(cam).map(String::as_str).unwrap_or("");
        n += x.chars().zip(y.chars()).filter(|(p, q)| p != q).count() as u64;
        n += x.chars().count().abs_diff(y.chars().count()) as u64;
    }
    n
}

/// [`replay`], counting each record on `progress`; with `reanalyse`, the plan's model first
/// analyses each record's frames again and the policies decide on that analysis.
pub fn replay_with(
    log: &Path,
    plan: &RunPlan,
    out: Option<&Path>,
    reanalyse_frames: bool,
    progress: &crate::progress::Progress,
) -> Result<ReplayReport, ReplayError> {
    let mut policies = Policies::load(plan)?;
    let mut engine = if reanalyse_frames {
        Some(rgs_infer::Engine::new(plan.inference.clone()).map_err(ReplayError::Model)?)
    } else {
        None
    };
    let sides = crate::analyse::camera_sides(plan);
    let mut writer = match out {
        Some(p) => Some(DecisionLog::open(p, false)?.0),
        None => None,
    };
    let mut rep = ReplayReport::default();
    for rec in LogReader::open(log)? {
        let mut rec = rec?;
        rep.records += 1;
        progress.inc(1);
        rep.deploys_recorded += u64::from(rec.decision.deploy);
        let Some(logged) = rec.analysis.as_ref() else {
            rep.without_analysis += 1;
            rep.deploys_replayed += u64::from(rec.decision.deploy);
            continue;
        };
        rep.redecided += 1;
        rep.other_model += u64::from(rec.hashes.model != plan.hashes.model);
        let mut patches_changed = None;
        if let Some(engine) = engine.as_mut() {
            let fresh = reanalyse(engine, plan, &rec, logged, &sides)?;
            let classes = fresh.patch_classes();
            let n = changed_patches(&rec.patch_classes, &classes);
            rep.reanalysed += 1;
            rep.patches_changed += n;
            patches_changed = Some(n);
            rec.patch_classes = classes;
            rec.coverage = fresh.coral_coverage();
            rec.analysis = Some(fresh);
            rec.hashes.model = plan.hashes.model.clone();
        }
        let Some(a) = rec.analysis.as_ref() else {
            continue;
        };
        // The runtime's fail-safe rule (a missing camera when the profile says so), as in
        // `rgs run`; the recorded cause stands for the fault that caused it.
        // The context the run gave (the recorded depth and budget), so a replay decides alike.
        let context = crate::decide::frame_context(
            plan,
            rec.gps.as_ref(),
            rec.gps_fix.as_ref(),
            rec.depth.as_ref(),
            rec.budget_ms.or_else(|| plan.budget_ms()),
        );
        let decided = policies.decide(
            rec.seq,
            rec.timestamp_ms,
            &context,
            Some(a),
            &rec.missing_cameras,
            rec.fail_safe_cause.as_deref(),
        );
        let (mut new, decisions) = (decided.decision, decided.shadow);
        // Latency is a measurement, not part of the decision.
        new.latency_us = rec.decision.latency_us;
        rep.deploys_replayed += u64::from(new.deploy);
        let difference = || Difference {
            seq: rec.seq,
            recorded: (rec.decision.deploy, rec.decision.score),
            replayed: (new.deploy, new.score),
            reason: new.reason.clone(),
            frames: rec.frames.iter().map(|f| f.source.clone()).collect(),
            patches_changed,
        };
        if new.deploy != rec.decision.deploy {
            rep.deploy_changed += 1;
            rep.changed.push(difference());
        }
        if !identical(&new, &rec.decision) {
            rep.not_identical += 1;
            if rep.differences.len() < 50 {
                rep.differences.push(difference());
            }
        }
        if let Some(w) = writer.as_mut() {
            rec.decision = new;
            rec.shadow = decisions;
            rec.hashes.plugin = plan.hashes.plugin.clone();
            w.append(&rec)?;
        }
    }
    Ok(rep)
}
