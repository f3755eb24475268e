//! RGS live position source: the boat's GPS, speaking NMEA 0183.
//!
//! Cameras on a vessel rarely geotag their frames; the boat's GPS receiver sends `GGA` and
//! `RMC` sentences over a serial port or, through a multiplexer or chart plotter, as UDP
//! datagrams. A [`GpsSource`] reads them on its own thread into a [`SharedTrack`] of the
//! recent fixes (the last 10 minutes, at most 4096 fixes), which the survey loop asks for
//! the position at a frame's time without ever waiting on I/O:
//!
//! ```no_run
//! # fn demo(profile: &rgs_profile::Profile, frame_time_ms: i64) -> Result<(), rgs_gps::GpsError> {
//! if let Some(gps) = &profile.gps {
//!     let source = rgs_gps::GpsSource::start(gps)?;
//!     match source.track().at(frame_time_ms) {
//!         Ok(p) => println!("{} {} ({} ms from a fix)", p.lat, p.lon, p.age_ms),
//!         Err(why) => println!("no GPS position: {why}"),
//!     }
//!     let status = source.status();
//!     if status.lost(rgs_gps::now_ms()) {
//!         println!("GPS lost; {} bad checksums", status.bad_checksum);
//!     }
//! }
//! # Ok(()) }
//! ```
//!
//! - Every sentence's checksum is verified; one without a checksum or with a wrong one is
//!   counted ([`GpsStatus::bad_checksum`]) and never used. Fields are read by the `nmea`
//!   crate. Any talker id (`GP`, `GN`, `GL`, `GA`, `BD`, ...).
//! - A `GGA` of quality 0 (or 6-8: dead reckoning, manual, simulation) and an `RMC` of
//!   status `V` are no positions ([`GpsStatus::no_fix`]).
//! - Fix times are UTC, ms since the Unix epoch: `RMC` gives date and time; `GGA` gives the
//!   time of day, dated by the latest `RMC` (else by this machine's clock), across
//!   midnight to the nearer day ([`Decoder`]).
//! - A fix is judged before it goes on the track ([`Gate`]): one dated ahead of this
//!   machine's clock, older than the newest fix, or out of reach of the track at the
//!   profile's `gps.max_speed_mps` is refused and counted ([`GpsStatus::implausible`],
//!   [`GpsStatus::out_of_order`], [`GpsStatus::future`]), and the track keeps its fixes.
//!   Refused fixes that agree with each other for 10 s, with nothing taken meanwhile,
//!   start the track again.
//! - A `nmea_udp` source with `senders` reads datagrams from those addresses only; the
//!   others are dropped and counted ([`GpsStatus::foreign_datagrams`]).
//! - [`FixTrack::at`] interpolates between the two fixes around a time and refuses
//!   ([`NoFix::TooOld`]) when the nearest fix is more than `max_fix_age_ms` away.
//! - The echo sounder's `DPT` and `DBT` sentences on the same input give the water depth
//!   ([`SharedDepth`], [`GpsSource::depth`]), dated on the GPS's clock ([`crate::DepthTrack`]).
//! - A source thread that fails (the socket, a serial adapter unplugged) logs the error
//!   with `tracing` and tries again, with a back-off up to 5 s; it stops when its
//!   [`GpsSource`] is dropped.

mod depth;
mod feed;
mod gate;
mod motion;
mod sentence;
mod source;
mod track;

pub use depth::{DepthAt, DepthReading, DepthTrack, MAX_DEPTH_M, SharedDepth};
pub use feed::{Decoder, GpsStatus, LastFix, NmeaFeed, Taken};
pub use gate::{
    FUTURE_TOLERANCE_MS, Gate, POSITION_SCATTER_M, REACQUIRE_FIXES, REACQUIRE_MS, Refusal, Verdict,
    distance_m, reach_m,
};
pub use motion::{LastMotion, MotionTrack, SharedMotion};
pub use sentence::{
    Depth, Gga, MAX_SENTENCE_LEN, Rmc, Sentence, SentenceError, checksum, parse_sentence,
};
pub use source::{GpsError, GpsSource, now_ms};
pub use track::{Fix, FixTrack, Located, NoFix, SharedTrack};
