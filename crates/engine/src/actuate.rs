//! Actuation: each dispenser considers the decision (minimum spacing, inventory), a drop is
//! sent to the trigger sink, and a decision ready after the latency budget does not drop
//! unless the profile says `vessel.on_late: actuate`.

use crate::plan::RunPlan;
use rgs_dispense::dispenser::{Dispenser, Outcome, TrackPoint};
use rgs_dispense::sink::{Sink, Trigger};
use rgs_log::{Actuation, DecisionRecord};
use rgs_profile::{Fusion, OnLate};
use std::collections::BTreeMap;

/// The outcome written for a dispenser that wanted to drop on a late frame set.
pub const LATE_OUTCOME: &str = "late";

/// The outcome written for a dispenser that wanted to drop where the water is outside the
/// profile's `vessel.depth_m` (or its depth is unknown).
pub const DEPTH_OUTCOME: &str = "depth";

/// The outcome written for a dispenser that wanted to drop on the frame set in hand when a
/// stop signal came (no trigger is sent after the signal).
pub const STOPPING_OUTCOME: &str = "stopping";

/// The dispensers of a plan, restored from the records of a resumed log.
pub fn dispensers(plan: &RunPlan, earlier: &[DecisionRecord]) -> BTreeMap<String, Dispenser> {
    let d = &plan.profile.dispenser;
    let names: Vec<String> = match &plan.profile.fusion {
        Fusion::Unified => vec!["boat".to_string()],
        Fusion::PerSide(sides) => sides.iter().map(|s| s.as_str().to_string()).collect(),
    };
    names
        .into_iter()
        .map(|n| {
            let mut disp = Dispenser::new(
                n.clone(),
                d.min_spacing_m.get(),
                plan.profile.vessel.speed_mps.get(),
                d.inventory,
            );
            // Restore what the log says was already dropped.
            let mut dropped = 0;
            let mut last = None;
            for r in earlier {
                if r.actuation.iter().any(|a| a.dispenser == n && a.triggered) {
                    dropped += 1;
                    last = Some(TrackPoint {
                        gps: r.gps,
                        time_ms: r.timestamp_ms.unwrap_or(0),
                    });
                }
            }
            disp.restore(dropped, last);
            (n, disp)
        })
        .collect()
}

/// Whether dispenser `name` is asked to drop by the record's decision.
fn wants(rec: &DecisionRecord, name: &str) -> bool {
    if name == "boat" {
        return rec.decision.deploy;
    }
    match rec.decision.per_side.iter().find(|s| s.side == name) {
        Some(s) => s.deploy,
        // A policy that gave no per-side decision decides for every side only when that
        // side's camera was in the analysis.
        None => {
            rec.decision.deploy
                && rec
                    .analysis
                    .as_ref()
                    .is_some_and(|a| a.cameras.iter().any(|c| c.side.as_str() == name))
        }
    }
}

/// Every dispenser considers the record's decision; drops go to `sink`. With `late`, a
/// dispenser that wants to drop does not (outcome `late`) unless `on_late` is `actuate`.
/// With `held` (the crew held actuation from the console: `paused`; a stop signal came:
/// `stopping`), a dispenser that wants to drop does not (that outcome), and its inventory
/// and spacing are untouched.
pub fn actuate(
    rec: &DecisionRecord,
    at: TrackPoint,
    late: bool,
    on_late: OnLate,
    held: Option<&str>,
    dispensers: &mut BTreeMap<String, Dispenser>,
    sink: &mut Sink,
) -> Vec<Actuation> {
    let mut out = Vec::new();
    for (name, disp) in dispensers.iter_mut() {
        let wants = wants(rec, name);
        if let Some(held) = held.filter(|_| wants) {
            out.push(Actuation {
                dispenser: name.clone(),
                triggered: false,
                outcome: held.to_string(),
                inventory_left: disp.inventory(),
                ack_ms: None,
                ack_missing: false,
            });
            continue;
        }
        if wants && late && on_late == OnLate::Skip {
            out.push(Actuation {
                dispenser: name.clone(),
                triggered: false,
                outcome: LATE_OUTCOME.to_string(),
                inventory_left: disp.inventory(),
                ack_ms: None,
                ack_missing: false,
            });
            continue;
        }
        let before = disp.last_drop();
        let outcome = disp.consider(wants, at);
        let mut triggered = false;
        let mut delivery = rgs_dispense::sink::Delivery::default();
        let mut outcome_name = outcome.as_str().to_string();
        if outcome == Outcome::Deployed {
            let t = Trigger {
                kind: "drop",
                seq: rec.seq,
                dispenser: name.clone(),
                time_ms: at.time_ms,
                lat: at.gps.map(|g| g.lat),
                lon: at.gps.map(|g| g.lon),
                inventory_left: disp.inventory(),
            };
            match sink.send(&t) {
                Ok(d) => {
                    triggered = true;
                    delivery = d;
                }
                Err(e) => {
                    tracing::error!(seq = rec.seq, dispenser = %name, error = %e, "trigger not delivered: the drop is not counted");
                    disp.undo_drop(before);
                    outcome_name = "sink-failed".to_string();
                }
            }
        } else if outcome == Outcome::Empty {
            tracing::warn!(dispenser = %name, "deploy decided but the dispenser is empty");
        }
        out.push(Actuation {
            dispenser: name.clone(),
            triggered,
            outcome: outcome_name,
            inventory_left: disp.inventory(),
            ack_ms: delivery.ack_ms,
            ack_missing: delivery.ack_missing,
        });
    }
    out
}
