//! Actuation: each dispenser considers the decision (minimum spacing, inventory), a drop is
//! sent to the trigger sink (at once, or, for a timed drop, queued for the moment the
//! dispenser is over the spot: [`crate::timed`]), and a decision ready too late does not
//! drop unless the profile says `vessel.on_late: actuate`.

use crate::plan::RunPlan;
use crate::timed::{self, STATIONARY_OUTCOME, Timing};
use rgs_dispense::dispenser::{Dispenser, Outcome, TrackPoint};
use rgs_dispense::schedule::{Pending, Scheduler};
use rgs_dispense::sink::Trigger;
use rgs_log::{Actuation, DecisionRecord, SCHEDULED_OUTCOME, SINK_FAILED_OUTCOME};
use rgs_profile::{Fusion, OnLate};
use std::collections::BTreeMap;
use std::time::Instant;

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
                if let Some(a) = r.actuation.iter().find(|a| a.dispenser == n && a.triggered) {
                    dropped += 1;
                    let at = TrackPoint {
                        gps: r.gps,
                        time_ms: r.timestamp_ms.unwrap_or(0),
                    };
                    // A timed drop is spaced from where it landed.
                    last = Some(match &a.schedule {
                        Some(s) => timed::landing_point(at, s.landing, s.late_by_ms.unwrap_or(0.0)),
                        None => at,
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

/// The moment a record is actuated: where and when the set was, whether it was late for
/// its latency budget, and why drops are held, if they are.
#[derive(Debug, Clone, Copy)]
pub struct Moment<'a> {
    /// The set's position and survey time.
    pub at: TrackPoint,
    /// The decision came after the latency budget.
    pub late: bool,
    /// `on_late` of the profile.
    pub on_late: OnLate,
    /// Why drops are held (`paused`, `stopping`, `depth`), if they are.
    pub held: Option<&'a str>,
    /// Timed drops: the plan's timing, when it has `dispenser.offset_m`.
    pub timing: Option<Timing>,
    /// When the runtime had the set (a live run); `None`: an archive, sent at once.
    pub arrived: Option<Instant>,
}

fn actuation(name: &str, outcome: &str, disp: &Dispenser) -> Actuation {
    Actuation {
        dispenser: name.to_string(),
        outcome: outcome.to_string(),
        inventory_left: disp.inventory(),
        ..Actuation::default()
    }
}

/// Every dispenser considers the record's decision; drops go to the scheduler's sink. A
/// dispenser that wants to drop does not when the drops are held (that outcome; inventory
/// and spacing untouched), nor when late unless `on_late` is `actuate` (outcome `late`).
/// With a timing, lateness is the schedule's (the moment the dispenser is over the spot
/// has passed), and a drop due later is queued (outcome `scheduled`; `scheduled` gets the
/// point it is spaced from, to give it back if it is cancelled).
pub fn actuate(
    rec: &DecisionRecord,
    m: Moment<'_>,
    dispensers: &mut BTreeMap<String, Dispenser>,
    scheduler: &Scheduler,
    scheduled: &mut BTreeMap<(u64, String), TrackPoint>,
) -> Vec<Actuation> {
    let now_ms = rgs_dispense::schedule::now_ms();
    let schedule = m.timing.map(|t| (t, t.schedule(rec, now_ms, m.arrived)));
    let mut out = Vec::new();
    for (name, disp) in dispensers.iter_mut() {
        let wants = wants(rec, name);
        if let Some(held) = m.held.filter(|_| wants) {
            out.push(actuation(name, held, disp));
            continue;
        }
        let mut sched = None;
        let mut late = m.late;
        if let Some((timing, s)) = schedule.clone().filter(|_| wants) {
            let Some(mut s) = s else {
                out.push(actuation(name, STATIONARY_OUTCOME, disp));
                continue;
            };
            let late_ms = (now_ms - s.due_ms) as f64;
            late = m.arrived.is_some() && late_ms > 0.0;
            s.late_by_ms = late.then_some(late_ms);
            s.landing = timing.landing(rec, name, &s, if late { late_ms } else { 0.0 });
            sched = Some(s);
        }
        if wants && late && m.on_late == OnLate::Skip {
            let mut a = actuation(name, LATE_OUTCOME, disp);
            a.schedule = sched;
            out.push(a);
            continue;
        }
        let point = match &sched {
            Some(s) => timed::landing_point(m.at, s.landing, s.late_by_ms.unwrap_or(0.0)),
            None => m.at,
        };
        let before = disp.last_drop();
        let outcome = disp.consider(wants, point);
        let mut a = actuation(name, outcome.as_str(), disp);
        a.schedule = sched.clone();
        if outcome == Outcome::Deployed {
            let landing = sched.as_ref().and_then(|s| s.landing).or(m.at.gps);
            let t = Trigger {
                kind: "drop",
                seq: rec.seq,
                dispenser: name.clone(),
                time_ms: m.at.time_ms,
                lat: landing.map(|g| g.lat),
                lon: landing.map(|g| g.lon),
                inventory_left: disp.inventory(),
                due_ms: sched.as_ref().map(|s| s.due_ms),
            };
            match sched
                .as_ref()
                .filter(|s| m.arrived.is_some() && s.due_ms > now_ms)
            {
                Some(s) => {
                    let wait = std::time::Duration::from_millis((s.due_ms - now_ms) as u64);
                    scheduler.schedule(Pending {
                        trigger: t,
                        due: Instant::now() + wait,
                        due_ms: s.due_ms,
                    });
                    scheduled.insert((rec.seq, name.clone()), point);
                    a.outcome = SCHEDULED_OUTCOME.to_string();
                }
                None => match scheduler.send_now(&t) {
                    Ok(d) => {
                        a.triggered = true;
                        a.sent_ms = Some(rgs_dispense::schedule::now_ms());
                        a.ack_ms = d.ack_ms;
                        a.ack_missing = d.ack_missing;
                    }
                    Err(e) => {
                        tracing::error!(seq = rec.seq, dispenser = %name, error = %e, "trigger not delivered: the drop is not counted");
                        disp.undo_drop(before);
                        a.outcome = SINK_FAILED_OUTCOME.to_string();
                        a.reason = Some(e.to_string());
                        a.inventory_left = disp.inventory();
                    }
                },
            }
        } else if outcome == Outcome::Empty {
            tracing::warn!(dispenser = %name, "deploy decided but the dispenser is empty");
        }
        out.push(a);
    }
    out
}
