//! `rgs replay LOG --profile P`: re-decides a recorded survey from its logged analyses (no
//! model needed) with another α, policy or plugin, and reports where decisions differ.
//! Replaying with the profile that recorded the log reproduces every decision bit for bit.

use crate::survey::{self, RunError};
use rgs_policy_host::PolicyHost;
use rgs_profile::{OnMissingCamera, Profile};
use rgs_survey::{DecisionLog, LogReader, PolicyDecision};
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

/// Re-decides every record of `log` with `profile`'s actuating policy; with `out`, writes
/// the re-decided records as a new log.
pub fn replay(
    log: &Path,
    profile: &Profile,
    profile_path: &Path,
    out: Option<&Path>,
) -> Result<ReplayReport, RunError> {
    let base = profile_path.parent().unwrap_or(Path::new("."));
    let host = PolicyHost::new(rgs_policy_host::HostOptions::default()).map_err(RunError::Host)?;
    let mut policies = survey::load_policies(&host, profile, base)?;
    let mut writer = match out {
        Some(p) => Some(DecisionLog::open(p, false)?.0),
        None => None,
    };
    let plugin_sha = profile.decision.policy.sha256.to_string();
    let mut rep = ReplayReport::default();
    for rec in LogReader::open(log)? {
        let mut rec = rec?;
        rep.records += 1;
        rep.deploys_recorded += u64::from(rec.decision.deploy);
        let Some(a) = rec.analysis.as_ref() else {
            rep.without_analysis += 1;
            rep.deploys_replayed += u64::from(rec.decision.deploy);
            continue;
        };
        rep.redecided += 1;
        // The runtime (not the policy) took the fail-safe decision for a frame set with a
        // missing camera when the profile says so: replay does the same.
        let forced = (!rec.missing_cameras.is_empty()
            && profile.frame_sync.on_missing_camera == OnMissingCamera::FailSafe)
            .then(|| {
                rec.fail_safe_cause
                    .clone()
                    .unwrap_or_else(|| "missing camera".into())
            });
        let mut decisions = Vec::with_capacity(policies.len());
        for (spec, plugin) in policies.iter_mut() {
            decisions.push(match &forced {
                Some(cause) => survey::fail_safe_decision(&spec.name, cause),
                None => {
                    let fa = survey::wit_analysis(rec.seq, rec.timestamp_ms, a, spec.alpha);
                    survey::decide(plugin, &spec.name, &fa)
                }
            });
        }
        let mut new = decisions.remove(0);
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
            rec.hashes.plugin = plugin_sha.clone();
            w.append(&rec)?;
        }
    }
    Ok(rep)
}
