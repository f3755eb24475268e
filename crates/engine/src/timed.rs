//! Timed drops: when a dispenser set behind the camera (`dispenser.offset_m`) is over the
//! decided spot, and where its device lands.
//!
//! The trigger is due at capture time + `offset_m.along` / speed - `lead_ms`. The capture
//! time is the frame set's own (camera clock corrected by `cameras[].clock_offset_ms`) when
//! it is on this machine's clock, else when the runtime had the set; the speed is the GPS's
//! speed over ground when fresh, else the profile's. The device lands on the decided spot,
//! moved `offset_m.across` outboard when the course is known, and further along the track by
//! as much as its trigger went out after its time (a late drop under `on_late: actuate`).

use crate::plan::RunPlan;
use rgs_dispense::dispenser::TrackPoint;
use rgs_dispense::schedule::Fired;
use rgs_log::{
    DecisionRecord, Gps, LOG_FORMAT, Schedule, SpeedSource, TimeBasis, TriggerEvent, TriggerRecord,
};
use std::time::Instant;

/// A frame time further than this before the runtime had the set (or any time after it by
/// more than [`AHEAD_MS`]) is not on this machine's clock: the schedule counts from arrival.
pub const MAX_CAPTURE_AGE_MS: i64 = 60_000;

/// How far a frame time may be ahead of its arrival and still be taken as a capture time.
pub const AHEAD_MS: i64 = 1_000;

/// Below this speed over ground (m/s) the boat is not making way: the dispenser would never
/// come over the spot, and nothing is dropped (outcome [`STATIONARY_OUTCOME`]).
pub const MIN_SPEED_MPS: f64 = 0.1;

/// The outcome of a timed drop while the boat makes no way over the ground.
pub const STATIONARY_OUTCOME: &str = "stationary";

/// The plan's timed-drop settings, when the profile gives `dispenser.offset_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Aft of the view centre, m.
    pub along_m: f64,
    /// Outboard of the view centre, m.
    pub across_m: f64,
    /// The actuator's delay, ms.
    pub lead_ms: f64,
    /// The profile's speed, m/s.
    pub speed_mps: f64,
}

impl Timing {
    /// The plan's timing, or `None` when its dispensers drop as soon as they decide.
    pub fn of(plan: &RunPlan) -> Option<Timing> {
        let d = &plan.profile.dispenser;
        d.offset_m.map(|o| Timing {
            along_m: o.along.get(),
            across_m: o.across.get(),
            lead_ms: f64::from(d.lead_ms),
            speed_mps: plan.profile.vessel.speed_mps.get(),
        })
    }

    /// The schedule for a record's drops (before lateness): `now_ms` is when its decision is
    /// ready; `arrived`, when the runtime had the set (a live run), else `None` (an archive
    /// re-decided: its own times stand).
    pub fn schedule(
        &self,
        rec: &DecisionRecord,
        now_ms: i64,
        arrived: Option<Instant>,
    ) -> Option<Schedule> {
        let arrival_ms = arrived.map(|a| now_ms - a.elapsed().as_millis() as i64);
        let (capture_ms, basis) = match (rec.timestamp_ms, arrival_ms) {
            (Some(t), Some(a)) if (a - MAX_CAPTURE_AGE_MS..=a + AHEAD_MS).contains(&t) => {
                (t, TimeBasis::Capture)
            }
            (_, Some(a)) => (a, TimeBasis::Arrival),
            (Some(t), None) => (t, TimeBasis::Capture),
            (None, None) => (rec.written_at_ms as i64, TimeBasis::Arrival),
        };
        let (speed_mps, speed_source) = match rec.motion {
            Some(m) => (m.sog_mps, SpeedSource::Gps),
            None => (self.speed_mps, SpeedSource::Profile),
        };
        if speed_mps < MIN_SPEED_MPS {
            return None;
        }
        let due_ms = capture_ms + (self.along_m / speed_mps * 1000.0 - self.lead_ms).round() as i64;
        Some(Schedule {
            due_ms,
            capture_ms,
            basis,
            speed_mps,
            speed_source,
            landing: None,
            late_by_ms: None,
        })
    }

    /// Where dispenser `side`'s device lands for a drop sent `late_ms` after its time: the
    /// set's position moved outboard by `across` and along the course by speed x lateness,
    /// when the course is known (else the set's position).
    pub fn landing(
        &self,
        rec: &DecisionRecord,
        side: &str,
        s: &Schedule,
        late_ms: f64,
    ) -> Option<Gps> {
        let gps = rec.gps?;
        let Some(cog) = rec.motion.and_then(|m| m.cog_deg) else {
            return Some(gps);
        };
        let outboard = if side == "port" {
            cog - 90.0
        } else {
            cog + 90.0
        };
        let moved = offset(gps, outboard, self.across_m);
        Some(offset(moved, cog, s.speed_mps * late_ms.max(0.0) / 1000.0))
    }
}

/// Metres per degree of latitude (mean Earth radius).
const M_PER_DEG: f64 = 6_371_008.8 * std::f64::consts::PI / 180.0;

/// `p` moved `dist_m` towards `bearing_deg` (true), on the local flat approximation (exact
/// to well under a centimetre over the few metres of a dispenser's offset).
pub fn offset(p: Gps, bearing_deg: f64, dist_m: f64) -> Gps {
    if dist_m == 0.0 {
        return p;
    }
    let b = bearing_deg.to_radians();
    let dlat = dist_m * b.cos() / M_PER_DEG;
    let dlon = dist_m * b.sin() / (M_PER_DEG * p.lat.to_radians().cos().max(1e-6));
    Gps {
        lat: p.lat + dlat,
        lon: p.lon + dlon,
    }
}

/// The point a drop is spaced from: where it lands, and the set's time moved by its
/// lateness (for spacing by time x speed without a position).
pub fn landing_point(at: TrackPoint, landing: Option<Gps>, late_ms: f64) -> TrackPoint {
    TrackPoint {
        gps: landing.or(at.gps),
        time_ms: at.time_ms + late_ms.max(0.0).round() as i64,
    }
}

/// The trigger line for a timed drop the timer thread sent, the sink refused, or a hold
/// kept back at its moment (cancelled).
pub fn fired_record(f: &Fired) -> TriggerRecord {
    let p = f.pending();
    let mut t = TriggerRecord {
        format: LOG_FORMAT,
        trigger: TriggerEvent::Sent,
        seq: p.trigger.seq,
        dispenser: p.trigger.dispenser.clone(),
        due_ms: p.due_ms,
        at_ms: 0,
        ack_ms: None,
        ack_missing: false,
        reason: None,
    };
    match f {
        Fired::Sent {
            at_ms, delivery, ..
        } => {
            t.at_ms = *at_ms;
            t.ack_ms = delivery.ack_ms;
            t.ack_missing = delivery.ack_missing;
        }
        Fired::Failed { at_ms, error, .. } => {
            t.trigger = TriggerEvent::Failed;
            t.at_ms = *at_ms;
            t.reason = Some(error.to_string());
        }
        Fired::Held { at_ms, reason, .. } => {
            t.trigger = TriggerEvent::Cancelled;
            t.at_ms = *at_ms;
            t.reason = Some(reason.clone());
        }
    }
    t
}

/// The trigger line for a timed drop cancelled before its time, for `reason`.
pub fn cancelled_record(seq: u64, dispenser: &str, due_ms: i64, reason: &str) -> TriggerRecord {
    TriggerRecord {
        format: LOG_FORMAT,
        trigger: TriggerEvent::Cancelled,
        seq,
        dispenser: dispenser.to_string(),
        due_ms,
        at_ms: rgs_dispense::schedule::now_ms(),
        ack_ms: None,
        ack_missing: false,
        reason: Some(reason.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: i64 = 1_796_115_600_000;

    fn rec(motion: Option<rgs_log::Motion>) -> DecisionRecord {
        let mut r: DecisionRecord = serde_json::from_value(serde_json::json!({
            "format": 1, "seq": 3, "written_at_ms": 0, "timestamp_ms": T,
            "gps": { "lat": -17.48, "lon": -149.83 },
            "frames": [],
            "decision": { "policy": "primary", "deploy": true, "score": 0.5, "reason": "" },
            "hashes": { "profile": "", "model": "", "plugin": "" },
            "latency_ms": { "read": 0.0, "decode": 0.0, "preprocess": 0.0, "inference": 0.0,
                            "decide": 0.0, "actuate": 0.0, "record": 0.0, "total": 0.0 },
        }))
        .expect("record");
        r.motion = motion;
        r
    }

    const TIMING: Timing = Timing {
        along_m: 2.0,
        across_m: 0.5,
        lead_ms: 100.0,
        speed_mps: 1.0,
    };

    #[test]
    fn the_gps_speed_sets_the_moment_and_the_profile_speed_stands_in_without_it() {
        let north = rgs_log::Motion {
            sog_mps: 2.0,
            cog_deg: Some(0.0),
            age_ms: 40,
        };
        let s = TIMING.schedule(&rec(Some(north)), T, None).expect("moving");
        assert_eq!(s.due_ms, T + 1000 - 100);
        assert_eq!(s.speed_source, SpeedSource::Gps);
        assert_eq!(s.basis, TimeBasis::Capture);
        let s = TIMING.schedule(&rec(None), T, None).expect("moving");
        assert_eq!(s.due_ms, T + 2000 - 100);
        assert_eq!(s.speed_source, SpeedSource::Profile);
        let drifting = rgs_log::Motion {
            sog_mps: 0.05,
            ..north
        };
        assert!(TIMING.schedule(&rec(Some(drifting)), T, None).is_none());
    }

    #[test]
    fn frame_times_off_this_clock_count_from_arrival() {
        let arrived = Instant::now();
        let now = T + 120_000;
        let s = TIMING
            .schedule(&rec(None), now, Some(arrived))
            .expect("moving");
        assert_eq!(s.basis, TimeBasis::Arrival);
        assert!((s.capture_ms - now).abs() < 50, "{s:?}");
        let s = TIMING
            .schedule(&rec(None), T + 300, Some(arrived))
            .expect("moving");
        assert_eq!((s.basis, s.capture_ms), (TimeBasis::Capture, T));
    }

    #[test]
    fn the_device_lands_outboard_of_the_spot_and_further_on_when_late() {
        let north = rgs_log::Motion {
            sog_mps: 2.0,
            cog_deg: Some(0.0),
            age_ms: 0,
        };
        let r = rec(Some(north));
        let spot = r.gps.expect("gps");
        let s = TIMING.schedule(&r, T, None).expect("moving");
        let d = rgs_dispense::dispenser::distance_m;
        let port = TIMING.landing(&r, "port", &s, 0.0).expect("landing");
        let starboard = TIMING.landing(&r, "starboard", &s, 0.0).expect("landing");
        assert!(port.lon < spot.lon && starboard.lon > spot.lon);
        assert!((d(spot, port) - 0.5).abs() < 1e-3);
        assert!((d(port, starboard) - 1.0).abs() < 1e-3);
        // 500 ms late at 2 m/s: 1 m further north.
        let late = TIMING.landing(&r, "port", &s, 500.0).expect("landing");
        assert!(((late.lat - port.lat) * M_PER_DEG - 1.0).abs() < 1e-3);
        // Without a course the spot stands.
        let r = rec(None);
        assert_eq!(TIMING.landing(&r, "port", &s, 0.0), r.gps);
    }

    #[test]
    fn one_metre_north_and_east() {
        let p = Gps {
            lat: -17.48,
            lon: -149.83,
        };
        let n = offset(p, 0.0, 1.0);
        let e = offset(p, 90.0, 1.0);
        let d = |a: Gps, b: Gps| rgs_dispense::dispenser::distance_m(a, b);
        assert!((d(p, n) - 1.0).abs() < 1e-3, "{}", d(p, n));
        assert!((d(p, e) - 1.0).abs() < 1e-3, "{}", d(p, e));
        assert!(n.lat > p.lat && (n.lon - p.lon).abs() < 1e-12);
        assert!(e.lon > p.lon && (e.lat - p.lat).abs() < 1e-12);
    }
}
