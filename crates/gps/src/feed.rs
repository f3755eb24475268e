//! From received lines to fixes on the track, counting what was refused and why.

use crate::depth::{DepthReading, MAX_DEPTH_M, SharedDepth};
use crate::gate::{Gate, Refusal, Verdict};
use crate::motion::{LastMotion, SharedMotion};
use crate::sentence::{DAY_MS, Sentence, SentenceError, parse_sentence};
use crate::track::{Fix, SharedTrack};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex, PoisonError};

/// The last fix a source added.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LastFix {
    /// The fix time, ms since the Unix epoch (UTC), as the receiver says.
    pub time_ms: i64,
    /// Latitude, degrees north.
    pub lat: f64,
    /// Longitude, degrees east.
    pub lon: f64,
    /// When it arrived, ms since the Unix epoch by this machine's clock.
    pub received_ms: i64,
}

/// A snapshot of a source's counters, for a live console.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GpsStatus {
    /// Sentences whose checksum verified and that parsed (`GGA`, `RMC` and other kinds,
    /// which are not used).
    pub sentences_ok: u64,
    /// `GGA` and `RMC` sentences that gave a fix.
    pub fixes: u64,
    /// `GGA` and `RMC` sentences that parsed but say there is no fix (`GGA` quality 0,
    /// `RMC` status `V`, no position, or no time to place it).
    pub no_fix: u64,
    /// Sentences refused for a missing or wrong checksum.
    pub bad_checksum: u64,
    /// Lines refused for another reason (not NMEA, too long, fields that do not parse).
    pub rejected: u64,
    /// Fixes refused as out of reach of the track at `max_speed_mps` ([`Refusal::Implausible`]).
    pub implausible: u64,
    /// Fixes refused as older than the newest on the track ([`Refusal::OutOfOrder`]).
    pub out_of_order: u64,
    /// Fixes refused as dated ahead of this machine's clock ([`Refusal::Future`]).
    pub future: u64,
    /// Times the track started again from refused fixes that agreed with each other (see
    /// [`crate::Gate`]).
    pub restarts: u64,
    /// Datagrams dropped for coming from a sender not in `gps.nmea_udp.senders`.
    pub foreign_datagrams: u64,
    /// The last fix refused, and why.
    pub last_refusal: Option<Refusal>,
    /// The last fix refused as implausible (a jump).
    pub last_implausible: Option<Refusal>,
    /// The last fix refused as out of order.
    pub last_out_of_order: Option<Refusal>,
    /// The last fix refused as from the future.
    pub last_future: Option<Refusal>,
    /// The sender of the last datagram dropped as foreign.
    pub last_foreign: Option<SocketAddr>,
    /// The last fix added.
    pub last_fix: Option<LastFix>,
    /// The speed and course of the newest `RMC` added that gave a speed.
    pub last_motion: Option<LastMotion>,
    /// `DPT` and `DBT` sentences that gave a depth (kept for frame sets).
    pub depth_readings: u64,
    /// `DPT` and `DBT` sentences without a depth (no bottom) or with one out of range
    /// (negative, deeper than [`MAX_DEPTH_M`]): no depth.
    pub no_depth: u64,
    /// The last depth kept, metres, and its time (ms since the Unix epoch).
    pub last_depth: Option<(f64, i64)>,
    /// The last thing that went wrong (a refused sentence, or the source's I/O error).
    pub last_error: Option<String>,
    /// The source's `max_fix_age_ms`.
    pub max_fix_age_ms: u64,
    /// The source's `max_speed_mps`.
    pub max_speed_mps: f64,
}

impl GpsStatus {
    /// Fixes refused, for any reason ([`Refusal`]).
    pub fn refused(&self) -> u64 {
        self.implausible + self.out_of_order + self.future
    }

    /// Whether the GPS counts as lost at `now_ms` (this machine's clock, ms since the Unix
    /// epoch): no fix received for more than `max_fix_age_ms`, or none ever.
    pub fn lost(&self, now_ms: i64) -> bool {
        self.last_fix.is_none_or(|f| {
            now_ms.saturating_sub(f.received_ms)
                > i64::try_from(self.max_fix_age_ms).unwrap_or(i64::MAX)
        })
    }
}

/// How long the date of an `RMC` is used for `GGA` sentences without one: one hour of this
/// machine's clock after it arrived. After that (or before any `RMC`) the wall clock gives
/// the date.
const RMC_DATE_FOR_MS: i64 = 3_600_000;

/// Turns sentences into fixes. `GGA` has the time of day only: its date is that of the
/// latest `RMC` (or, failing one, of the receive time), whichever of the day before, that
/// day and the day after puts it nearest the latest `RMC`'s time carried forward by the
/// wall clock (or the receive time): a `GGA` at 00:00:00.2 after an `RMC` at 23:59:59.9
/// is on the next day.
#[derive(Debug, Clone, Default)]
pub struct Decoder {
    /// The latest valid `RMC` with a date: (fix time, received time).
    last_rmc: Option<(i64, i64)>,
}

impl Decoder {
    /// A decoder that has seen no `RMC`.
    pub fn new() -> Decoder {
        Decoder::default()
    }

    /// The fix a sentence gives, received at `received_ms` (wall clock, ms since the Unix
    /// epoch); `None` when it gives none. An `RMC` with a date dates the `GGA`s after it
    /// ([`Decoder::decode`] and [`Decoder::note`] in one).
    pub fn fix(&mut self, sentence: &Sentence, received_ms: i64) -> Option<Fix> {
        let fix = self.decode(sentence, received_ms)?;
        self.note(sentence, &fix);
        Some(fix)
    }

    /// The fix a sentence gives, without taking its date for later `GGA`s.
    pub fn decode(&self, sentence: &Sentence, received_ms: i64) -> Option<Fix> {
        let (time_ms, (lat, lon)) = match sentence {
            Sentence::Rmc(r) if r.valid => {
                let pos = r.position?;
                match r.time_ms() {
                    Some(t) => (t, pos),
                    None => (self.date_time_of_day(r.time_of_day_ms?, received_ms), pos),
                }
            }
            Sentence::Gga(g) if g.valid => (
                self.date_time_of_day(g.time_of_day_ms?, received_ms),
                g.position?,
            ),
            _ => return None,
        };
        let valid = lat.is_finite()
            && lon.is_finite()
            && (-90.0..=90.0).contains(&lat)
            && (-180.0..=180.0).contains(&lon);
        valid.then_some(Fix {
            time_ms,
            lat,
            lon,
            received_ms,
        })
    }

    /// Takes the date of an `RMC` whose fix went onto the track for the `GGA`s after it (a
    /// refused `RMC` dates nothing).
    pub fn note(&mut self, sentence: &Sentence, fix: &Fix) {
        if let Sentence::Rmc(r) = sentence
            && r.time_ms().is_some()
        {
            self.last_rmc = Some((fix.time_ms, fix.received_ms));
        }
    }

    /// A time of day on the day that puts it nearest the reference instant.
    fn date_time_of_day(&self, time_of_day_ms: i64, received_ms: i64) -> i64 {
        let reference = match self.last_rmc {
            Some((fix, got)) if (0..=RMC_DATE_FOR_MS).contains(&(received_ms - got)) => {
                fix + (received_ms - got)
            }
            _ => received_ms,
        };
        let day = reference.div_euclid(DAY_MS);
        [day - 1, day, day + 1]
            .map(|d| d * DAY_MS + time_of_day_ms)
            .into_iter()
            .min_by_key(|t| (t - reference).abs())
            .unwrap_or(day * DAY_MS + time_of_day_ms)
    }
}

/// What became of a line's fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Taken {
    /// Added to the track.
    Fix(Fix),
    /// Added, the track starting again from it and the refused fixes that agreed with it.
    Restarted(Fix),
    /// Refused by the [`Gate`].
    Refused(Refusal),
    /// The sentence gives no fix.
    NoFix,
    /// A depth reading (metres), kept; `None`: the sentence gives no usable depth.
    Depth(Option<f64>),
}

/// Lines in, fixes onto a [`SharedTrack`], counts into a [`GpsStatus`]: what a source
/// thread runs, and what a test or a replay of a log can drive by hand.
#[derive(Debug)]
pub struct NmeaFeed {
    decoder: Decoder,
    gate: Gate,
    track: SharedTrack,
    depth: SharedDepth,
    motion: SharedMotion,
    status: Arc<Mutex<GpsStatus>>,
}

impl NmeaFeed {
    /// A feed onto an empty track with this limit, for a boat no faster than the profile's
    /// default `max_speed_mps` (10 m/s).
    pub fn new(max_fix_age_ms: u32) -> NmeaFeed {
        NmeaFeed::with_max_speed(max_fix_age_ms, rgs_profile::MaxSpeedMps::DEFAULT.get())
    }

    /// A feed onto an empty track with these limits.
    pub fn with_max_speed(max_fix_age_ms: u32, max_speed_mps: f64) -> NmeaFeed {
        NmeaFeed {
            decoder: Decoder::new(),
            gate: Gate::new(max_speed_mps),
            track: SharedTrack::new(max_fix_age_ms),
            depth: SharedDepth::default(),
            motion: SharedMotion::default(),
            status: Arc::new(Mutex::new(GpsStatus {
                max_fix_age_ms: u64::from(max_fix_age_ms),
                max_speed_mps,
                ..GpsStatus::default()
            })),
        }
    }

    /// The track it feeds.
    pub fn track(&self) -> &SharedTrack {
        &self.track
    }

    /// The depth readings it keeps (`DPT`, `DBT`).
    pub fn depth(&self) -> &SharedDepth {
        &self.depth
    }

    /// The speeds and courses it keeps (`RMC`).
    pub fn motion(&self) -> &SharedMotion {
        &self.motion
    }

    /// A snapshot of its counters.
    pub fn status(&self) -> GpsStatus {
        self.lock_status().clone()
    }

    pub(crate) fn status_handle(&self) -> Arc<Mutex<GpsStatus>> {
        Arc::clone(&self.status)
    }

    fn lock_status(&self) -> std::sync::MutexGuard<'_, GpsStatus> {
        self.status.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// One line (one sentence), received at `received_ms`. Returns the fix it added, if
    /// any; a refused sentence is counted and its error returned; a fix refused by the
    /// [`Gate`] is counted and gives `Ok(None)` (see [`NmeaFeed::take`]).
    pub fn line(&mut self, line: &str, received_ms: i64) -> Result<Option<Fix>, SentenceError> {
        self.take(line, received_ms).map(|t| match t {
            Taken::Fix(f) | Taken::Restarted(f) => Some(f),
            Taken::Refused(_) | Taken::NoFix | Taken::Depth(_) => None,
        })
    }

    /// One line, as [`NmeaFeed::line`], saying what became of its fix.
    pub fn take(&mut self, line: &str, received_ms: i64) -> Result<Taken, SentenceError> {
        let parsed = parse_sentence(line);
        let taken = match &parsed {
            Ok(Sentence::Depth(d)) => {
                let depth = d
                    .depth_m
                    .filter(|m| m.is_finite() && (0.0..=MAX_DEPTH_M).contains(m));
                if let Some(depth_m) = depth {
                    self.depth.push(DepthReading {
                        time_ms: self.gps_time(received_ms),
                        depth_m,
                    });
                }
                Taken::Depth(depth)
            }
            Ok(s) => match self.decoder.decode(s, received_ms) {
                None => Taken::NoFix,
                Some(f) => {
                    let gate = &mut self.gate;
                    let taken = self.track.with_mut(|t| match gate.judge(t, f) {
                        Verdict::Take => {
                            t.push(f);
                            Taken::Fix(f)
                        }
                        Verdict::Restart(fixes) => {
                            t.restart(fixes);
                            Taken::Restarted(f)
                        }
                        Verdict::Refuse(r) => Taken::Refused(r),
                    });
                    if matches!(taken, Taken::Fix(_) | Taken::Restarted(_)) {
                        self.decoder.note(s, &f);
                    }
                    taken
                }
            },
            Err(_) => Taken::NoFix,
        };
        let mut st = self.lock_status();
        match &parsed {
            Ok(s) => {
                st.sentences_ok += 1;
                match taken {
                    Taken::Fix(f) | Taken::Restarted(f) => {
                        st.fixes += 1;
                        st.restarts += u64::from(matches!(taken, Taken::Restarted(_)));
                        st.last_fix = Some(LastFix {
                            time_ms: f.time_ms,
                            lat: f.lat,
                            lon: f.lon,
                            received_ms,
                        });
                        if let Sentence::Rmc(r) = s
                            && let Some(sog_mps) = r.sog_mps
                        {
                            let m = LastMotion {
                                time_ms: f.time_ms,
                                sog_mps,
                                cog_deg: r.cog_deg,
                            };
                            st.last_motion = Some(m);
                            self.motion.push(m);
                        }
                    }
                    Taken::Refused(r) => {
                        match r {
                            Refusal::Future { .. } => {
                                st.future += 1;
                                st.last_future = Some(r);
                            }
                            Refusal::OutOfOrder { .. } => {
                                st.out_of_order += 1;
                                st.last_out_of_order = Some(r);
                            }
                            Refusal::Implausible { .. } => {
                                st.implausible += 1;
                                st.last_implausible = Some(r);
                            }
                        }
                        st.last_refusal = Some(r);
                        st.last_error = Some(r.to_string());
                    }
                    Taken::NoFix => {
                        if matches!(s, Sentence::Gga(_) | Sentence::Rmc(_)) {
                            st.no_fix += 1;
                        }
                    }
                    Taken::Depth(Some(m)) => {
                        st.depth_readings += 1;
                        st.last_depth = Some((m, self.gps_time(received_ms)));
                    }
                    Taken::Depth(None) => st.no_depth += 1,
                }
            }
            Err(e) => {
                if e.is_checksum() {
                    st.bad_checksum += 1;
                } else {
                    st.rejected += 1;
                }
                st.last_error = Some(e.to_string());
            }
        }
        drop(st);
        parsed.map(|_| taken)
    }

    /// The lines of a chunk of text (a datagram: one or more sentences), each as
    /// [`NmeaFeed::line`]; blank lines are skipped. Refused sentences are logged at debug
    /// level.
    pub fn text(&mut self, text: &str, received_ms: i64) {
        for line in text.split(['\n', '\r']) {
            if line.trim().is_empty() {
                continue;
            }
            match self.take(line, received_ms) {
                Err(e) => tracing::debug!(error = %e, "NMEA sentence refused"),
                Ok(Taken::Refused(r)) => tracing::debug!(refusal = %r, "GPS fix refused"),
                Ok(Taken::Restarted(f)) => {
                    tracing::debug!(time_ms = f.time_ms, "GPS track started again")
                }
                Ok(_) => {}
            }
        }
    }

    /// A time on the GPS's clock for a line received at `received_ms` (a depth sentence has
    /// no time of its own): the newest fix's time plus the time since it arrived, when it
    /// arrived within the last minute; else `received_ms` (this machine's clock).
    fn gps_time(&self, received_ms: i64) -> i64 {
        const FRESH_MS: i64 = 60_000;
        self.track
            .with(|t| t.newest())
            .filter(|f| (0..=FRESH_MS).contains(&(received_ms - f.received_ms)))
            .map_or(received_ms, |f| f.time_ms + (received_ms - f.received_ms))
    }

    /// Counts a datagram dropped for coming from a sender not allowed.
    pub(crate) fn foreign(&mut self, from: SocketAddr) {
        let mut st = self.lock_status();
        st.foreign_datagrams += 1;
        st.last_foreign = Some(from);
    }

    /// Counts a line dropped for being longer than `max` bytes.
    pub(crate) fn overlong(&mut self, max: usize) {
        let mut st = self.lock_status();
        st.rejected += 1;
        st.last_error = Some(format!(
            "a line longer than {max} bytes, not NMEA 0183: dropped"
        ));
    }

    /// Records a source's I/O error for the status.
    pub(crate) fn source_error(&self, message: String) {
        self.lock_status().last_error = Some(message);
    }
}
