//! The position of a frame set from the boat's GPS (the profile's `gps` source, NMEA 0183):
//! the fix nearest the set's time, interpolated between fixes, refused when further away than
//! `max_fix_age_ms`. Without a fresh fix the set keeps its frames' EXIF position, if any, and
//! the dispensers fall back to time x speed as they do without GPS. Losing and regaining the
//! GPS are logged once each; fixes the source refused (a jump beyond `gps.max_speed_mps`, out
//! of order, from the future) and datagrams from senders not allowed are logged with what
//! was refused, at most one line of each kind per [`REPORT_EVERY`], with the count since the
//! last line, so a flood of spoofed sentences cannot flood the log.

use rgs_gps::{GpsSource, GpsStatus, Refusal};
use rgs_log::{FixSource, Gps, GpsFix};
use std::time::{Duration, Instant};

/// The shortest time between two log lines about refused fixes of one kind.
pub const REPORT_EVERY: Duration = Duration::from_secs(10);

/// The kinds of refusal reported, each on its own line.
#[derive(Debug, Clone, Copy)]
enum Kind {
    Jump,
    OutOfOrder,
    Future,
    Foreign,
    Restart,
}

impl Kind {
    const ALL: [Kind; 5] = [
        Kind::Jump,
        Kind::OutOfOrder,
        Kind::Future,
        Kind::Foreign,
        Kind::Restart,
    ];

    fn count(self, s: &GpsStatus) -> u64 {
        match self {
            Kind::Jump => s.implausible,
            Kind::OutOfOrder => s.out_of_order,
            Kind::Future => s.future,
            Kind::Foreign => s.foreign_datagrams,
            Kind::Restart => s.restarts,
        }
    }

    fn last(self, s: &GpsStatus) -> Option<Refusal> {
        match self {
            Kind::Jump => s.last_implausible,
            Kind::OutOfOrder => s.last_out_of_order,
            Kind::Future => s.last_future,
            Kind::Foreign | Kind::Restart => None,
        }
    }
}

/// What was last logged of one kind.
#[derive(Debug, Default, Clone, Copy)]
struct Reported {
    count: u64,
    at: Option<Instant>,
}

/// The run's GPS and whether it is lost.
#[derive(Debug)]
pub struct Position {
    source: GpsSource,
    max_age_ms: u64,
    depth_known: Option<bool>,
    lost: Option<bool>,
    reported: [Reported; 5],
    /// The clock offset last warned about (ms), and when.
    clock_warned: Option<(f64, Instant)>,
}

/// Past this |system clock - GPS time| (ms) the run warns: frame times, GPS placement and
/// timed drops disagree by that much.
pub const CLOCK_OFFSET_WARN_MS: f64 = 1000.0;

impl Position {
    /// Starts the profile's position source (its socket or serial device is opened here, so
    /// a taken port or a missing device stops the run before its first frame set).
    pub fn start(gps: &rgs_profile::Gps) -> Result<Position, rgs_gps::GpsError> {
        let source = GpsSource::start(gps)?;
        tracing::info!(
            source = source.describe(),
            max_speed_mps = gps.max_speed_mps.get(),
            "GPS position source started"
        );
        Ok(Position {
            source,
            max_age_ms: u64::from(gps.max_fix_age_ms.get()),
            depth_known: None,
            lost: None,
            reported: [Reported::default(); 5],
            clock_warned: None,
        })
    }

    /// The boat's position at frame set `seq`'s time (`timestamp_ms`, its frames' time,
    /// else now), with how it was fixed; `None` while the GPS is lost. `exif` says whether
    /// the set has an EXIF position to fall back on (for the log line when the GPS is lost).
    pub fn locate(
        &mut self,
        seq: u64,
        timestamp_ms: Option<i64>,
        exif: bool,
    ) -> Option<(Gps, GpsFix)> {
        self.report(seq);
        let t = timestamp_ms.unwrap_or_else(rgs_gps::now_ms);
        match self.source.at(t) {
            Ok(at) => {
                if self.lost != Some(false) {
                    tracing::info!(
                        seq,
                        age_ms = at.age_ms,
                        "GPS fix: frame sets are placed by the boat's GPS"
                    );
                }
                self.lost = Some(false);
                Some((
                    Gps {
                        lat: at.lat,
                        lon: at.lon,
                    },
                    GpsFix {
                        source: FixSource::Nmea,
                        age_ms: Some(at.age_ms as f64),
                        interpolated: at.interpolated,
                    },
                ))
            }
            Err(why) => {
                if self.lost != Some(true) {
                    let fallback = if exif {
                        "the frames' EXIF position is used"
                    } else {
                        "spacing falls back to time x speed"
                    };
                    tracing::warn!(seq, "GPS lost: {why}; {fallback}");
                }
                self.lost = Some(true);
                None
            }
        }
    }

    /// The water depth at frame set `seq`'s time (the echo sounder's `DPT`/`DBT` on the GPS
    /// input, dated on the GPS's clock) and the reading's age, when one is within
    /// `gps.max_fix_age_ms`. Losing and regaining the depth are logged once each.
    pub fn depth(&mut self, seq: u64, timestamp_ms: Option<i64>) -> Option<(f64, u64)> {
        let t = timestamp_ms.unwrap_or_else(rgs_gps::now_ms);
        let at = self.source.depth().at(t, self.max_age_ms);
        match (at.is_some(), self.depth_known) {
            (true, Some(true)) | (false, Some(false)) => {}
            (true, _) => tracing::info!(seq, "depth: frame sets carry the echo sounder's depth"),
            (false, None) => {}
            (false, Some(true)) => tracing::warn!(
                seq,
                "depth lost: no DPT/DBT reading within {} ms of the set",
                self.max_age_ms
            ),
        }
        if at.is_some() || self.depth_known.is_some() {
            self.depth_known = Some(at.is_some());
        }
        at.map(|d| (d.depth_m, d.age_ms))
    }

    /// The boat's speed and course over ground at `timestamp_ms` (else now), from the `RMC`
    /// nearest that time, when it is within `max_fix_age_ms` of it.
    pub fn motion(&self, timestamp_ms: Option<i64>) -> Option<rgs_log::Motion> {
        let t = timestamp_ms.unwrap_or_else(rgs_gps::now_ms);
        let (m, age_ms) = self.source.motion().at(t, self.max_age_ms)?;
        Some(rgs_log::Motion {
            sog_mps: m.sog_mps,
            cog_deg: m.cog_deg,
            age_ms,
        })
    }

    /// This machine's clock minus GPS time (ms), from the newest fix (its arrival less its
    /// time); warned about past [`CLOCK_OFFSET_WARN_MS`], again when it moves by more than
    /// that or after [`REPORT_EVERY`] x 30.
    pub fn clock_offset(&mut self, seq: u64) -> Option<f64> {
        let f = self.source.status().last_fix?;
        let offset = (f.received_ms - f.time_ms) as f64;
        if offset.abs() > CLOCK_OFFSET_WARN_MS {
            let again = self.clock_warned.is_none_or(|(o, at)| {
                (o - offset).abs() > CLOCK_OFFSET_WARN_MS || at.elapsed() > REPORT_EVERY * 30
            });
            if again {
                tracing::warn!(
                    seq,
                    offset_ms = offset,
                    "this machine's clock is {:.1} s {} GPS time: frame times, GPS placement and timed drops are off by as much (set the clock from the GPS, e.g. chrony with a GPS source)",
                    offset.abs() / 1000.0,
                    if offset > 0.0 { "ahead of" } else { "behind" }
                );
                self.clock_warned = Some((offset, Instant::now()));
            }
        } else if self.clock_warned.take().is_some() {
            tracing::info!(
                seq,
                offset_ms = offset,
                "this machine's clock agrees with GPS time again"
            );
        }
        Some(offset)
    }

    /// Logs what the source refused since the last line of each kind, rate-limited.
    fn report(&mut self, seq: u64) {
        let s = self.source.status();
        for (kind, done) in Kind::ALL.into_iter().zip(&mut self.reported) {
            let total = kind.count(&s);
            let new = total.saturating_sub(done.count);
            if new == 0 || done.at.is_some_and(|t| t.elapsed() < REPORT_EVERY) {
                continue;
            }
            *done = Reported {
                count: total,
                at: Some(Instant::now()),
            };
            let what = kind
                .last(&s)
                .map_or_else(String::new, |r| format!(": the last, {r}"));
            match kind {
                Kind::Jump => tracing::warn!(
                    seq,
                    refused = new,
                    total,
                    "GPS jump refused: {new} fixes out of reach of the track at gps.max_speed_mps {} m/s{what}",
                    s.max_speed_mps
                ),
                Kind::OutOfOrder => tracing::warn!(
                    seq,
                    refused = new,
                    total,
                    "GPS fixes out of time order refused: {new}{what}"
                ),
                Kind::Future => tracing::warn!(
                    seq,
                    refused = new,
                    total,
                    "GPS fixes from the future refused: {new}{what}"
                ),
                Kind::Foreign => tracing::warn!(
                    seq,
                    dropped = new,
                    total,
                    "GPS datagrams from senders not in gps.nmea_udp.senders dropped: {new} (the last from {})",
                    s.last_foreign
                        .map_or_else(|| "?".to_string(), |a| a.to_string())
                ),
                Kind::Restart => tracing::warn!(
                    seq,
                    total,
                    "GPS track started again from fixes that agreed with each other for {} s while the old track heard nothing",
                    rgs_gps::REACQUIRE_MS / 1000
                ),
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
            implausible: s.implausible,
            out_of_order: s.out_of_order,
            future: s.future,
            restarts: s.restarts,
            foreign_datagrams: s.foreign_datagrams,
            last_refusal: s.last_refusal.map(|r| r.to_string()),
        }
    }
}
