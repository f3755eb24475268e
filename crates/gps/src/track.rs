//! The recent fixes, and the position at a frame's time.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, PoisonError};
use thiserror::Error;

/// One GPS fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fix {
    /// The fix time, ms since the Unix epoch (UTC), as the receiver says.
    pub time_ms: i64,
    /// Latitude, degrees north.
    pub lat: f64,
    /// Longitude, degrees east.
    pub lon: f64,
    /// When the sentence arrived, ms since the Unix epoch by this machine's clock.
    pub received_ms: i64,
}

/// A position for a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Located {
    /// Latitude, degrees north.
    pub lat: f64,
    /// Longitude, degrees east.
    pub lon: f64,
    /// |time asked - time of the nearest fix|, ms.
    pub age_ms: u64,
    /// Interpolated between the two fixes around the time (else: one fix's position).
    pub interpolated: bool,
    /// The time of the nearest fix, ms since the Unix epoch (UTC).
    pub fix_time_ms: i64,
}

/// Why there is no position for a time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum NoFix {
    /// No fix has been received (or all were dropped).
    #[error("no GPS fix yet")]
    Empty,
    /// The nearest fix is further from the time than the limit.
    #[error("the nearest GPS fix is {age_ms} ms away, more than the {max_fix_age_ms} ms allowed")]
    TooOld {
        /// |time asked - time of the nearest fix|, ms.
        age_ms: u64,
        /// The limit.
        max_fix_age_ms: u64,
    },
}

/// A bounded ring of recent fixes, in time order: at most [`FixTrack::CAPACITY`] fixes
/// spanning at most [`FixTrack::SPAN_MS`].
#[derive(Debug, Clone)]
pub struct FixTrack {
    fixes: VecDeque<Fix>,
    max_fix_age_ms: u64,
}

impl FixTrack {
    /// The most fixes kept.
    pub const CAPACITY: usize = 4096;
    /// The longest time span kept, ms (10 minutes).
    pub const SPAN_MS: i64 = 600_000;

    /// An empty track that places a time when its nearest fix is at most `max_fix_age_ms`
    /// away.
    pub fn new(max_fix_age_ms: u32) -> FixTrack {
        FixTrack {
            fixes: VecDeque::new(),
            max_fix_age_ms: u64::from(max_fix_age_ms),
        }
    }

    /// The limit.
    pub fn max_fix_age_ms(&self) -> u64 {
        self.max_fix_age_ms
    }

    /// Number of fixes held.
    pub fn len(&self) -> usize {
        self.fixes.len()
    }

    /// Whether no fix is held.
    pub fn is_empty(&self) -> bool {
        self.fixes.is_empty()
    }

    /// The newest fix.
    pub fn newest(&self) -> Option<Fix> {
        self.fixes.back().copied()
    }

    /// The fixes, oldest first.
    pub fn fixes(&self) -> impl DoubleEndedIterator<Item = &Fix> + ExactSizeIterator {
        self.fixes.iter()
    }

    /// Adds a fix in time order. A fix at the time of one held replaces it (`GGA` and
    /// `RMC` of one epoch give one fix). A fix more than [`FixTrack::SPAN_MS`] before the
    /// newest is not kept (it would be the first to go); nothing else is dropped for it.
    /// The oldest fixes go when the span or the capacity is passed. Returns whether the
    /// fix was kept. (What a source feeds is judged first: see [`crate::Gate`].)
    pub fn push(&mut self, fix: Fix) -> bool {
        if let Some(newest) = self.newest()
            && fix.time_ms < newest.time_ms - Self::SPAN_MS
        {
            return false;
        }
        let at = self.fixes.partition_point(|f| f.time_ms < fix.time_ms);
        match self.fixes.get_mut(at) {
            Some(same) if same.time_ms == fix.time_ms => *same = fix,
            _ => self.fixes.insert(at, fix),
        }
        let newest = self.newest().map_or(fix.time_ms, |f| f.time_ms);
        while self.fixes.len() > Self::CAPACITY
            || self
                .fixes
                .front()
                .is_some_and(|f| f.time_ms < newest - Self::SPAN_MS)
        {
            self.fixes.pop_front();
        }
        true
    }

    /// Starts the track again from `fixes` (the old fixes go).
    pub fn restart(&mut self, fixes: impl IntoIterator<Item = Fix>) {
        self.fixes.clear();
        for f in fixes {
            self.push(f);
        }
    }

    /// The position at `time_ms` (ms since the Unix epoch, UTC): between two fixes,
    /// linearly interpolated (latitude and longitude; across the antimeridian the short
    /// way); before the first or after the newest fix, that fix's position (no
    /// extrapolation). Refused when the nearest fix is more than the limit away.
    pub fn at(&self, time_ms: i64) -> Result<Located, NoFix> {
        let i = self.fixes.partition_point(|f| f.time_ms < time_ms);
        let before = i.checked_sub(1).and_then(|j| self.fixes.get(j));
        let after = self.fixes.get(i);
        let located = match (before, after) {
            (_, Some(b)) if b.time_ms == time_ms => one(b, 0),
            (Some(a), Some(b)) => {
                let (da, db) = (time_ms - a.time_ms, b.time_ms - time_ms);
                let f = da as f64 / (b.time_ms - a.time_ms) as f64;
                let nearest = if da <= db { a } else { b };
                Located {
                    lat: a.lat + (b.lat - a.lat) * f,
                    lon: wrap_lon(a.lon + short_way(a.lon, b.lon) * f),
                    age_ms: da.min(db).unsigned_abs(),
                    interpolated: true,
                    fix_time_ms: nearest.time_ms,
                }
            }
            (Some(a), None) => one(a, time_ms - a.time_ms),
            (None, Some(b)) => one(b, b.time_ms - time_ms),
            (None, None) => return Err(NoFix::Empty),
        };
        if located.age_ms > self.max_fix_age_ms {
            Err(NoFix::TooOld {
                age_ms: located.age_ms,
                max_fix_age_ms: self.max_fix_age_ms,
            })
        } else {
            Ok(located)
        }
    }
}

fn one(f: &Fix, age: i64) -> Located {
    Located {
        lat: f.lat,
        lon: f.lon,
        age_ms: age.unsigned_abs(),
        interpolated: false,
        fix_time_ms: f.time_ms,
    }
}

/// `to - from` in degrees of longitude, the short way round (-180..=180).
fn short_way(from: f64, to: f64) -> f64 {
    let d = to - from;
    if d > 180.0 {
        d - 360.0
    } else if d < -180.0 {
        d + 360.0
    } else {
        d
    }
}

/// A longitude brought back into -180..=180.
fn wrap_lon(lon: f64) -> f64 {
    if lon > 180.0 {
        lon - 360.0
    } else if lon < -180.0 {
        lon + 360.0
    } else {
        lon
    }
}

/// A [`FixTrack`] shared between the thread that feeds it and those that ask it. Every
/// call holds its lock for a lookup or an insertion only, never across I/O.
#[derive(Debug, Clone)]
pub struct SharedTrack(Arc<Mutex<FixTrack>>);

impl SharedTrack {
    /// An empty shared track.
    pub fn new(max_fix_age_ms: u32) -> SharedTrack {
        SharedTrack(Arc::new(Mutex::new(FixTrack::new(max_fix_age_ms))))
    }

    /// [`FixTrack::at`].
    pub fn at(&self, time_ms: i64) -> Result<Located, NoFix> {
        self.with(|t| t.at(time_ms))
    }

    /// [`FixTrack::push`].
    pub fn push(&self, fix: Fix) -> bool {
        self.with_mut(|t| t.push(fix))
    }

    /// Runs `f` on the track (a copy of it: `with(Clone::clone)`).
    pub fn with<R>(&self, f: impl FnOnce(&FixTrack) -> R) -> R {
        f(&self.0.lock().unwrap_or_else(PoisonError::into_inner))
    }

    pub(crate) fn with_mut<R>(&self, f: impl FnOnce(&mut FixTrack) -> R) -> R {
        f(&mut self.0.lock().unwrap_or_else(PoisonError::into_inner))
    }
}
