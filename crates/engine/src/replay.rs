//! `rgs replay LOG --profile P`: re-decides a recorded survey from its logged analyses (no
//! model needed) with another α, policy or plugin, and reports where decisions differ.
//! Replaying with the profile that recorded the log reproduces every decision bit for bit.

use crate::decide::{Policies, PolicyLoadError};
use crate::plan::RunPlan;
use rgs_log::{DecisionLog, LogError, LogReader, PolicyDecision};
use serde::Serialize;
use std::path::Path;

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
    /// The first differences (at most 50).
    pub differences: Vec<Difference>,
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
    replay_with(log, plan, out, &crate::progress::Progress::hidden())
}

/// [`replay`], counting each record on `progress`.
pub fn replay_with(
    log: &Path,
    plan: &RunPlan,
    out: Option<&Path>,
    progress: &crate::progress::Progress,
) -> Result<ReplayReport, ReplayError> {
    let mut policies = Policies::load(plan)?;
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
        let Some(a) = rec.analysis.as_ref() else {
            rep.without_analysis += 1;
            rep.deploys_replayed += u64::from(rec.decision.deploy);
            continue;
        };
        rep.redecided += 1;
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
        if new.deploy != rec.decision.deploy {
            rep.deploy_changed += 1;
        }
        if !identical(&new, &rec.decision) {
            rep.not_identical += 1;
            if rep.differences.len() < 50 {
                rep.differences.push(Difference {
                    seq: rec.seq,
                    recorded: (rec.decision.deploy, rec.decision.score),
                    replayed: (new.deploy, new.score),
                    reason: new.reason.clone(),
                });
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
