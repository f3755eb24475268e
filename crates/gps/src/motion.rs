//! The boat's speed and course over ground from `RMC` sentences: the recent ones, and the
//! one nearest a frame set's time (what timed drops use for the moment a dispenser is over
//! the decided spot).

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, PoisonError};

/// The boat's motion from the newest `RMC` that went onto the track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LastMotion {
    /// The fix time, ms since the Unix epoch (GPS time).
    pub time_ms: i64,
    /// Speed over ground, m/s.
    pub sog_mps: f64,
    /// Course over ground, degrees true, when given.
    pub cog_deg: Option<f64>,
}

/// A bounded ring of recent `RMC` motions, in arrival order.
#[derive(Debug, Clone, Default)]
pub struct MotionTrack {
    readings: VecDeque<LastMotion>,
}

impl MotionTrack {
    /// The most kept (minutes of a 10 Hz receiver).
    pub const CAPACITY: usize = 4096;

    /// Keeps one (the oldest goes when full).
    pub fn push(&mut self, m: LastMotion) {
        if self.readings.len() == Self::CAPACITY {
            self.readings.pop_front();
        }
        self.readings.push_back(m);
    }

    /// The one nearest `time_ms`, if within `max_age_ms`, with its age (ms).
    pub fn at(&self, time_ms: i64, max_age_ms: u64) -> Option<(LastMotion, u64)> {
        self.readings
            .iter()
            .map(|m| (*m, m.time_ms.abs_diff(time_ms)))
            .min_by_key(|(_, age)| *age)
            .filter(|(_, age)| *age <= max_age_ms)
    }
}

/// A [`MotionTrack`] shared between a source thread and the survey loop.
#[derive(Debug, Clone, Default)]
pub struct SharedMotion(Arc<Mutex<MotionTrack>>);

impl SharedMotion {
    /// [`MotionTrack::at`].
    pub fn at(&self, time_ms: i64, max_age_ms: u64) -> Option<(LastMotion, u64)> {
        self.0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .at(time_ms, max_age_ms)
    }

    /// [`MotionTrack::push`].
    pub fn push(&self, m: LastMotion) {
        self.0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .push(m);
    }
}
