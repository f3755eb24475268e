//! Water depth from the boat's echo sounder (NMEA 0183 `DPT` or `DBT` on a GPS input): the
//! recent readings, and the depth at a frame set's time.
//!
//! A depth sentence carries no time of its own. A reading is dated on the GPS's clock when
//! a fix arrived recently (the fix's time plus the time since it arrived), so it lines up
//! with frame sets placed by the GPS; else by this machine's clock.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, PoisonError};

/// The deepest reading taken (m): the deepest ocean; anything deeper is a garbled sentence.
pub const MAX_DEPTH_M: f64 = 11_000.0;

/// One depth reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthReading {
    /// Its time, ms since the Unix epoch (the GPS's clock when known, see the module).
    pub time_ms: i64,
    /// Water depth, metres (see [`crate::Depth`]).
    pub depth_m: f64,
}

/// The depth for a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthAt {
    /// Water depth, metres.
    pub depth_m: f64,
    /// |time asked - time of the reading|, ms.
    pub age_ms: u64,
}

/// A bounded ring of recent readings, in arrival order: at most [`DepthTrack::CAPACITY`].
#[derive(Debug, Clone, Default)]
pub struct DepthTrack {
    readings: VecDeque<DepthReading>,
}

impl DepthTrack {
    /// The most readings kept (an echo sounder sends 1 to 10 per second: minutes of them).
    pub const CAPACITY: usize = 4096;

    /// Keeps a reading (the oldest goes when full).
    pub fn push(&mut self, r: DepthReading) {
        if self.readings.len() == Self::CAPACITY {
            self.readings.pop_front();
        }
        self.readings.push_back(r);
    }

    /// The reading nearest `time_ms`, if one is within `max_age_ms`.
    pub fn at(&self, time_ms: i64, max_age_ms: u64) -> Option<DepthAt> {
        self.readings
            .iter()
            .map(|r| (r.time_ms.abs_diff(time_ms), r.depth_m))
            .min_by_key(|(age, _)| *age)
            .filter(|(age, _)| *age <= max_age_ms)
            .map(|(age_ms, depth_m)| DepthAt { depth_m, age_ms })
    }

    /// Number of readings kept.
    pub fn len(&self) -> usize {
        self.readings.len()
    }

    /// Whether no reading is kept.
    pub fn is_empty(&self) -> bool {
        self.readings.is_empty()
    }
}

/// A [`DepthTrack`] shared between a source thread and the survey loop.
#[derive(Debug, Clone, Default)]
pub struct SharedDepth(Arc<Mutex<DepthTrack>>);

impl SharedDepth {
    /// [`DepthTrack::at`].
    pub fn at(&self, time_ms: i64, max_age_ms: u64) -> Option<DepthAt> {
        self.0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .at(time_ms, max_age_ms)
    }

    /// [`DepthTrack::push`].
    pub fn push(&self, r: DepthReading) {
        self.0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .push(r);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_nearest_reading_within_the_age_limit() {
        let mut t = DepthTrack::default();
        assert_eq!(t.at(0, 1000), None);
        for (time_ms, depth_m) in [(1000, 5.0), (2000, 6.0), (3000, 7.5)] {
            t.push(DepthReading { time_ms, depth_m });
        }
        assert_eq!(
            t.at(2400, 1000),
            Some(DepthAt {
                depth_m: 6.0,
                age_ms: 400
            })
        );
        assert_eq!(t.at(3600, 1000).map(|d| d.depth_m), Some(7.5));
        assert_eq!(t.at(5000, 1000), None, "too old");
        for i in 0..DepthTrack::CAPACITY as i64 {
            t.push(DepthReading {
                time_ms: 10_000 + i,
                depth_m: 1.0,
            });
        }
        assert_eq!(t.len(), DepthTrack::CAPACITY);
        assert_eq!(t.at(1000, 10), None, "the oldest went");
    }
}
