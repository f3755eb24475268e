//! The position of a frame set from the boat's GPS (the profile's `gps` source, NMEA 0183):
//! the fix nearest the set's time, interpolated between fixes, refused when further away than
//! `max_fix_age_ms`. Without a fresh fix the set keeps its frames' EXIF position, if any, and
//! the dispensers fall back to time x speed as they do without GPS. Losing and regaining the
//! GPS are logged once each.

use super::record::SetInfo;
use rgs_gps::GpsSource;
use rgs_survey::{FixSource, Gps, GpsFix};

/// The run's GPS and whether it is lost.
#[derive(Debug)]
pub struct Position {
    source: GpsSource,
    lost: Option<bool>,
}

impl Position {
    /// Starts the profile's position source (its socket or serial device is opened here, so
    /// a taken port or a missing device stops the run before its first frame set).
    pub fn start(gps: &rgs_profile::Gps) -> Result<Position, rgs_gps::GpsError> {
        let source = GpsSource::start(gps)?;
        tracing::info!(source = source.describe(), "GPS position source started");
        Ok(Position { source, lost: None })
    }

    /// Gives the set the boat's position at its time (its frames' time, else now).
    pub fn locate(&mut self, info: &mut SetInfo) {
        let t = info.timestamp_ms.unwrap_or_else(rgs_gps::now_ms);
        match self.source.at(t) {
            Ok(at) => {
                if self.lost != Some(false) {
                    tracing::info!(
                        seq = info.seq,
                        age_ms = at.age_ms,
                        "GPS fix: frame sets are placed by the boat's GPS"
                    );
                }
                self.lost = Some(false);
                info.gps = Some(Gps {
                    lat: at.lat,
                    lon: at.lon,
                });
                info.gps_fix = Some(GpsFix {
                    source: FixSource::Nmea,
                    age_ms: Some(at.age_ms as f64),
                    interpolated: at.interpolated,
                });
            }
            Err(why) => {
                if self.lost != Some(true) {
                    let fallback = if info.gps.is_some() {
                        "the frames' EXIF position is used"
                    } else {
                        "spacing falls back to time x speed"
                    };
                    tracing::warn!(seq = info.seq, "GPS lost: {why}; {fallback}");
                }
                self.lost = Some(true);
            }
        }
    }

    /// The GPS as the live console shows it.
    pub fn view(&self) -> rgs_console::GpsView {
        let s = self.source.status();
        let now = rgs_gps::now_ms();
        rgs_console::GpsView {
            lost: self.lost.unwrap_or(true) || s.lost(now),
            last_fix_age_ms: s.last_fix.map(|f| now.saturating_sub(f.received_ms) as f64),
            sentences_ok: s.sentences_ok,
            bad_checksum: s.bad_checksum,
        }
    }
}
