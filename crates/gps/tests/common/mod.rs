//! Builds NMEA 0183 sentences as receivers send them, checksums computed here.

#![allow(dead_code)]

/// 2026-12-17, days since the Unix epoch.
pub const DAY: i64 = 20_804;
/// Milliseconds in a day.
pub const DAY_MS: i64 = 86_400_000;

/// `$content*hh` with its checksum.
pub fn sentence(content: &str) -> String {
    let sum = content.bytes().fold(0u8, |c, b| c ^ b);
    format!("${content}*{sum:02X}")
}

/// The same sentence with its checksum changed (corrupted on the way).
pub fn corrupt(sentence: &str) -> String {
    let (body, sum) = sentence.rsplit_once('*').expect("a checksum");
    let bad = u8::from_str_radix(sum, 16).expect("hex") ^ 0x21;
    format!("{body}*{bad:02X}")
}

/// `ddmm.mmmmm,N` / `dddmm.mmmmm,E` of a coordinate.
pub fn coord(v: f64, lat: bool) -> String {
    let a = v.abs();
    let deg = a.trunc();
    let min = (a - deg) * 60.0;
    let hemi = match (lat, v < 0.0) {
        (true, false) => 'N',
        (true, true) => 'S',
        (false, false) => 'E',
        (false, true) => 'W',
    };
    if lat {
        format!("{:02}{:08.5},{hemi}", deg as u32, min)
    } else {
        format!("{:03}{:08.5},{hemi}", deg as u32, min)
    }
}

/// `hhmmss.ss` of ms since midnight.
pub fn hms(ms_of_day: i64) -> String {
    let h = ms_of_day / 3_600_000;
    let m = ms_of_day / 60_000 % 60;
    let s = (ms_of_day % 60_000) as f64 / 1000.0;
    format!("{h:02}{m:02}{s:05.2}")
}

/// `ddmmyy` of days since the Unix epoch (2000-2099).
pub fn dmy(days: i64) -> String {
    // Civil from days (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!("{d:02}{m:02}{:02}", y % 100)
}

/// A GGA sentence at `time_ms` (ms since the epoch; only its time of day is written).
pub fn gga(talker: &str, time_ms: i64, lat: f64, lon: f64, quality: u8) -> String {
    sentence(&format!(
        "{talker}GGA,{},{},{},{quality},09,0.9,12.3,M,4.5,M,,",
        hms(time_ms.rem_euclid(DAY_MS)),
        coord(lat, true),
        coord(lon, false)
    ))
}

/// An RMC sentence at `time_ms` (ms since the epoch), status `A` or `V`.
pub fn rmc(talker: &str, time_ms: i64, lat: f64, lon: f64, status: char) -> String {
    sentence(&format!(
        "{talker}RMC,{},{status},{},{},1.9,84.4,{},,,A",
        hms(time_ms.rem_euclid(DAY_MS)),
        coord(lat, true),
        coord(lon, false),
        dmy(time_ms.div_euclid(DAY_MS))
    ))
}
