//! rgs-exif: what EXIF says about a camera frame (orientation, GPS position, capture time),
//! read from a bounded prefix of the file only.
//!
//! One reader for the whole runtime: `rgs-infer` applies the orientation when it decodes a
//! frame and reports the rest, and `rgs-survey`'s frame sources order frames by the capture
//! time and attach the position, so the two can never disagree about a frame.
//!
//! Only the first [`PREFIX_BYTES`] of a file are looked at, whatever its size: a JPEG's
//! EXIF must be in an APP1 segment inside them (cameras write it right after SOI; a
//! segment cut off by the bound gives the fields inside it), a TIFF's IFDs and values must
//! lie inside them, a PNG's `eXIf` chunk too. EXIF beyond the bound is treated as absent,
//! so reading EXIF costs at most [`PREFIX_BYTES`] of memory and I/O per frame. Unreadable
//! or truncated EXIF gives the fields that could be read (defaults for the rest), never an
//! error: EXIF is metadata, a frame without it is still a frame.

mod container;
mod time;
mod write;

pub use write::capture_time;

use exif::{In, Tag, Value};
use serde::Serialize;
use std::io::Read;

/// How many bytes of a file are read to find its EXIF (256 KiB: a JPEG APP1 segment is at
/// most 64 KiB, and room is left for the APP0/APP2 segments cameras put before it).
pub const PREFIX_BYTES: usize = 256 * 1024;

/// A GPS position from EXIF (WGS 84).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Gps {
    /// Degrees, north positive.
    pub latitude: f64,
    /// Degrees, east positive.
    pub longitude: f64,
    /// Metres above sea level (negative below), when present.
    pub altitude: Option<f64>,
}

/// What EXIF says about a frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Exif {
    /// EXIF orientation 1..=8 (1 when absent or out of range).
    pub orientation: u16,
    /// Position, when `GPSLatitude` and `GPSLongitude` are present and in range.
    pub gps: Option<Gps>,
    /// `DateTimeOriginal` (else `DateTime`) as written, `YYYY:MM:DD HH:MM:SS`.
    pub timestamp: Option<String>,
    /// That time in ms since the Unix epoch, with the milliseconds of `SubSecTimeOriginal`
    /// (`SubSecTime` for `DateTime`). EXIF times carry no zone: they are taken as UTC, so
    /// frames of one camera order correctly and frames of cameras set to one clock match.
    pub timestamp_ms: Option<i64>,
}

impl Default for Exif {
    fn default() -> Self {
        Exif {
            orientation: 1,
            gps: None,
            timestamp: None,
            timestamp_ms: None,
        }
    }
}

/// The EXIF of a frame whose bytes (or first bytes) are in memory; only the first
/// [`PREFIX_BYTES`] of `bytes` are looked at.
pub fn parse(bytes: &[u8]) -> Exif {
    let prefix = &bytes[..bytes.len().min(PREFIX_BYTES)];
    let Some(tiff) = container::tiff_block(prefix) else {
        return Exif::default();
    };
    let mut reader = exif::Reader::new();
    reader.continue_on_error(true);
    let fields = match reader.read_raw(tiff.to_vec()) {
        Ok(ex) => ex,
        // Truncated or partly corrupt: keep what could be read.
        Err(e) => match e.distill_partial_result(|_| {}) {
            Ok(ex) => ex,
            Err(_) => return Exif::default(),
        },
    };
    from_fields(&fields)
}

/// The EXIF of a frame read from `reader`, which is read for at most [`PREFIX_BYTES`].
pub fn read<R: Read>(reader: R) -> std::io::Result<Exif> {
    let mut prefix = Vec::with_capacity(64 * 1024);
    reader.take(PREFIX_BYTES as u64).read_to_end(&mut prefix)?;
    Ok(parse(&prefix))
}

fn from_fields(ex: &exif::Exif) -> Exif {
    let field = |tag: Tag| ex.get_field(tag, In::PRIMARY).map(|f| &f.value);
    let ascii = |tag: Tag| -> Option<&[u8]> {
        match field(tag)? {
            Value::Ascii(v) => v.first().map(Vec::as_slice),
            _ => None,
        }
    };
    let mut out = Exif::default();
    if let Some(o) = field(Tag::Orientation).and_then(|v| v.get_uint(0))
        && (1..=8).contains(&o)
    {
        out.orientation = o as u16;
    }
    for (tag, subsec) in [
        (Tag::DateTimeOriginal, Tag::SubSecTimeOriginal),
        (Tag::DateTime, Tag::SubSecTime),
    ] {
        if let Some(s) = ascii(tag) {
            let written = String::from_utf8_lossy(s).trim().to_string();
            if written.is_empty() || written.bytes().all(|c| c == b' ' || c == b':') {
                continue;
            }
            out.timestamp_ms = time::epoch_ms(s, ascii(subsec));
            out.timestamp = Some(written);
            break;
        }
    }
    let dms = |tag: Tag| -> Option<f64> {
        match field(tag)? {
            Value::Rational(v) if v.len() >= 3 => {
                Some(v[0].to_f64() + v[1].to_f64() / 60.0 + v[2].to_f64() / 3600.0)
            }
            _ => None,
        }
    };
    let reference = |tag: Tag| ascii(tag).and_then(|s| s.first().copied());
    if let (Some(lat), Some(lon)) = (dms(Tag::GPSLatitude), dms(Tag::GPSLongitude)) {
        let lat = if reference(Tag::GPSLatitudeRef) == Some(b'S') {
            -lat
        } else {
            lat
        };
        let lon = if reference(Tag::GPSLongitudeRef) == Some(b'W') {
            -lon
        } else {
            lon
        };
        let altitude = match field(Tag::GPSAltitude) {
            Some(Value::Rational(v)) if !v.is_empty() && v[0].to_f64().is_finite() => {
                let below = matches!(
                    field(Tag::GPSAltitudeRef),
                    Some(Value::Byte(b)) if b.first() == Some(&1)
                );
                Some(if below { -v[0].to_f64() } else { v[0].to_f64() })
            }
            _ => None,
        };
        if lat.is_finite() && lon.is_finite() && lat.abs() <= 90.0 && lon.abs() <= 180.0 {
            out.gps = Some(Gps {
                latitude: lat,
                longitude: lon,
                altitude,
            });
        }
    }
    out
}
