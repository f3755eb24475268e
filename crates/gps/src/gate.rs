//! Which fixes go on the track. Anyone who can send a datagram to the GPS port can send a
//! valid sentence, so a checksum is no evidence of a true position: a fix is taken only
//! when it is dated in order, not ahead of this machine's clock, and within reach of the
//! fixes already on the track at the profile's `gps.max_speed_mps`.
//!
//! The rules, as a marine engineer needs them:
//!
//! - **The first fix** (an empty track) is taken as it is: there is nothing to judge it by.
//! - **From the future**: a fix dated more than [`FUTURE_TOLERANCE_MS`] after it arrived
//!   (by this machine's clock) is refused ([`Refusal::Future`]). Keep this machine's clock
//!   set (chrony or NTP, ideally from the GPS itself): a clock that runs minutes behind makes
//!   every fix look like one from the future, and the run says so.
//! - **Out of order**: a fix older than the newest on the track is refused
//!   ([`Refusal::OutOfOrder`]); a fix at the newest's time (the `GGA` and `RMC` of one epoch)
//!   replaces it when it is within reach.
//! - **Implausible**: a fix further from any fix on the track than `max_speed_mps` x the time
//!   between them, plus [`POSITION_SCATTER_M`] for the receiver's own scatter, is refused
//!   ([`Refusal::Implausible`]). Every fix on the track is checked, not only the newest, so
//!   a spoofer cannot walk the position away a scatter at a time: two fixes on one track are
//!   never further apart than the speed allows plus one scatter. After a dropout of any
//!   length the boat can have gone `max_speed_mps` x the dropout, so a real fix after a long
//!   outage is within reach.
//! - **Starting again**: when the track itself is wrong (the first fix was spoofed or
//!   corrupted, the receiver's clock was reset, the boat was carried on a trailer), the
//!   refused fixes are kept as a candidate track while they agree with each other (in time
//!   order, within reach of each other). Once they have agreed for [`REACQUIRE_MS`] of this
//!   machine's clock, with at least [`REACQUIRE_FIXES`] fixes and no fix taken meanwhile,
//!   the track starts again from them (a fix that disagrees with a candidate heard in the
//!   last 2 s is dropped rather than start another). A fix taken onto the track drops the candidate, so
//!   while the receiver is heard nothing else can take over.

use crate::track::{Fix, FixTrack};
use std::fmt;

/// How far a fix may be dated ahead of this machine's clock when it arrives, ms.
pub const FUTURE_TOLERANCE_MS: i64 = 2_000;
/// The receiver's own scatter allowed on top of the speed limit, metres (a consumer
/// receiver wanders a few metres; a satellite change or multipath can jump 10 to 20).
pub const POSITION_SCATTER_M: f64 = 25.0;
/// How long refused fixes must agree with each other, with no fix taken, before the track
/// starts again from them, ms of this machine's clock.
pub const REACQUIRE_MS: i64 = 10_000;
/// The fewest agreeing fixes the track starts again from.
pub const REACQUIRE_FIXES: usize = 5;
/// How long a candidate must go unheard before a fix that disagrees with it starts another,
/// ms of this machine's clock.
const CANDIDATE_QUIET_MS: i64 = 2_000;
/// The most fixes a candidate track holds (the oldest go first).
const CANDIDATE_MAX: usize = 1024;

/// Mean Earth radius, metres.
const EARTH_RADIUS_M: f64 = 6_371_008.8;

/// The great-circle distance between two positions (degrees), metres.
pub fn distance_m(lat_a: f64, lon_a: f64, lat_b: f64, lon_b: f64) -> f64 {
    let (pa, pb) = (lat_a.to_radians(), lat_b.to_radians());
    let dp = pb - pa;
    let dl = (lon_b - lon_a).to_radians();
    let h = (dp / 2.0).sin().powi(2) + pa.cos() * pb.cos() * (dl / 2.0).sin().powi(2);
    2.0 * EARTH_RADIUS_M * h.sqrt().min(1.0).asin()
}

/// How far a boat at `max_speed_mps` can be from a fix `dt_ms` away, metres.
pub fn reach_m(max_speed_mps: f64, dt_ms: i64) -> f64 {
    max_speed_mps * dt_ms.unsigned_abs() as f64 / 1000.0 + POSITION_SCATTER_M
}

/// Why a fix was not taken onto the track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Refusal {
    /// Dated ahead of this machine's clock by more than [`FUTURE_TOLERANCE_MS`].
    Future {
        /// The fix time, ms since the Unix epoch.
        time_ms: i64,
        /// How far ahead of its arrival, ms.
        ahead_ms: i64,
    },
    /// Older than the newest fix on the track.
    OutOfOrder {
        /// The fix time, ms since the Unix epoch.
        time_ms: i64,
        /// How much older than the newest fix, ms.
        behind_ms: i64,
    },
    /// Out of reach of a fix on the track at the maximum speed.
    Implausible {
        /// The fix time, ms since the Unix epoch.
        time_ms: i64,
        /// Its latitude, degrees.
        lat: f64,
        /// Its longitude, degrees.
        lon: f64,
        /// Its distance from the fix on the track it is out of reach of, metres.
        distance_m: f64,
        /// The time between the two fixes, ms.
        dt_ms: i64,
        /// The speed the jump implies, m/s (infinite for fixes at one time).
        speed_mps: f64,
        /// The limit, m/s.
        max_speed_mps: f64,
    },
}

impl Refusal {
    /// A short name for counters and metrics labels.
    pub fn kind(&self) -> &'static str {
        match self {
            Refusal::Future { .. } => "future",
            Refusal::OutOfOrder { .. } => "out-of-order",
            Refusal::Implausible { .. } => "implausible",
        }
    }
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Refusal::Future { time_ms, ahead_ms } => write!(
                f,
                "a fix dated {} is {:.1} s ahead of this machine's clock (more than {} s): refused (is this machine's clock set?)",
                time_text(time_ms),
                ahead_ms as f64 / 1e3,
                FUTURE_TOLERANCE_MS / 1000
            ),
            Refusal::OutOfOrder { time_ms, behind_ms } => write!(
                f,
                "a fix dated {} is {:.1} s older than the newest fix on the track: refused",
                time_text(time_ms),
                behind_ms as f64 / 1e3
            ),
            Refusal::Implausible {
                lat,
                lon,
                distance_m,
                dt_ms,
                speed_mps,
                max_speed_mps,
                ..
            } => write!(
                f,
                "a fix at ({lat:.5}, {lon:.5}) is {} from a fix {:.1} s away on the track, {} (the limit is {max_speed_mps} m/s, `gps.max_speed_mps`): refused",
                distance_text(distance_m),
                dt_ms as f64 / 1e3,
                if speed_mps.is_finite() {
                    format!("{speed_mps:.0} m/s")
                } else {
                    "at the same time".to_string()
                }
            ),
        }
    }
}

fn distance_text(m: f64) -> String {
    if m >= 10_000.0 {
        format!("{:.0} km", m / 1e3)
    } else {
        format!("{m:.0} m")
    }
}

fn time_text(ms: i64) -> String {
    chrono::DateTime::from_timestamp_millis(ms).map_or_else(
        || format!("{ms} ms"),
        |t| t.format("%Y-%m-%dT%H:%M:%S%.3fZ").to_string(),
    )
}

/// What to do with a fix.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Take it onto the track.
    Take,
    /// The track starts again from these fixes (the refused ones that agreed, this one last).
    Restart(Vec<Fix>),
    /// Refused.
    Refuse(Refusal),
}

/// The rules of the module documentation, with the candidate track they keep.
#[derive(Debug, Clone)]
pub struct Gate {
    max_speed_mps: f64,
    candidate: Vec<Fix>,
}

impl Gate {
    /// A gate for a boat no faster than `max_speed_mps`.
    pub fn new(max_speed_mps: f64) -> Gate {
        Gate {
            max_speed_mps,
            candidate: Vec::new(),
        }
    }

    /// The limit, m/s.
    pub fn max_speed_mps(&self) -> f64 {
        self.max_speed_mps
    }

    /// Judges `fix` against `track`. A [`Verdict::Take`] or [`Verdict::Restart`] must be
    /// applied to the track before the next fix is judged.
    pub fn judge(&mut self, track: &FixTrack, fix: Fix) -> Verdict {
        let ahead = fix.time_ms.saturating_sub(fix.received_ms);
        if ahead > FUTURE_TOLERANCE_MS {
            return Verdict::Refuse(Refusal::Future {
                time_ms: fix.time_ms,
                ahead_ms: ahead,
            });
        }
        let refusal = match track.newest() {
            Some(n) if fix.time_ms < n.time_ms => Some(Refusal::OutOfOrder {
                time_ms: fix.time_ms,
                behind_ms: n.time_ms - fix.time_ms,
            }),
            // Newest first: a jump is found at the first comparison.
            _ => track.fixes().rev().find_map(|f| self.out_of_reach(f, &fix)),
        };
        match refusal {
            None => {
                self.candidate.clear();
                Verdict::Take
            }
            Some(r) => self.keep_candidate(fix).unwrap_or(Verdict::Refuse(r)),
        }
    }

    /// `Some` when `fix` is out of reach of `from` at the maximum speed.
    fn out_of_reach(&self, from: &Fix, fix: &Fix) -> Option<Refusal> {
        let d = distance_m(from.lat, from.lon, fix.lat, fix.lon);
        let dt = fix.time_ms - from.time_ms;
        (d > reach_m(self.max_speed_mps, dt)).then(|| Refusal::Implausible {
            time_ms: fix.time_ms,
            lat: fix.lat,
            lon: fix.lon,
            distance_m: d,
            dt_ms: dt,
            speed_mps: if dt == 0 {
                f64::INFINITY
            } else {
                d / (dt.unsigned_abs() as f64 / 1000.0)
            },
            max_speed_mps: self.max_speed_mps,
        })
    }

    /// Adds a refused fix to the candidate track (or starts one from it); the restart when
    /// the candidate has agreed long enough.
    fn keep_candidate(&mut self, fix: Fix) -> Option<Verdict> {
        let agrees = self
            .candidate
            .last()
            .is_some_and(|l| fix.time_ms >= l.time_ms)
            && self
                .candidate
                .iter()
                .rev()
                .all(|f| self.out_of_reach(f, &fix).is_none());
        if !agrees {
            // A candidate heard lately is not given up for a fix that disagrees with it
            // (junk sent between a receiver's fixes would otherwise keep it from forming).
            if self
                .candidate
                .last()
                .is_some_and(|l| fix.received_ms - l.received_ms < CANDIDATE_QUIET_MS)
            {
                return None;
            }
            self.candidate.clear();
        }
        match self.candidate.last_mut() {
            Some(l) if l.time_ms == fix.time_ms => *l = fix,
            _ => self.candidate.push(fix),
        }
        if self.candidate.len() > CANDIDATE_MAX {
            self.candidate.remove(0);
        }
        let first = self
            .candidate
            .first()
            .map_or(fix.received_ms, |f| f.received_ms);
        (self.candidate.len() >= REACQUIRE_FIXES && fix.received_ms - first >= REACQUIRE_MS)
            .then(|| Verdict::Restart(std::mem::take(&mut self.candidate)))
    }
}
