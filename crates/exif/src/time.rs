//! EXIF date-times to ms since the Unix epoch.

/// `YYYY:MM:DD HH:MM:SS` (+ the sub-second digits) in ms since the Unix epoch, taken as
/// UTC; `None` when it is not a valid date-time.
pub(crate) fn epoch_ms(datetime: &[u8], subsec: Option<&[u8]>) -> Option<i64> {
    let dt = exif::DateTime::from_ascii(datetime).ok()?;
    let valid = dt.year >= 1
        && (1..=12).contains(&dt.month)
        && (1..=days_in_month(i64::from(dt.year), dt.month)).contains(&u32::from(dt.day))
        && dt.hour <= 23
        && dt.minute <= 59
        && dt.second <= 60;
    if !valid {
        return None;
    }
    let days = days_from_civil(i64::from(dt.year), u32::from(dt.month), u32::from(dt.day));
    let secs = days * 86_400
        + i64::from(dt.hour) * 3600
        + i64::from(dt.minute) * 60
        + i64::from(dt.second);
    Some(secs * 1000 + subsec.map_or(0, subsec_ms))
}

/// The milliseconds of a `SubSecTime` value: its leading digits as a decimal fraction of a
/// second (`"5"` is 500 ms, `"90"` 900 ms, `"123456"` 123 ms); 0 when it has none.
fn subsec_ms(s: &[u8]) -> i64 {
    let digits: Vec<i64> = s
        .iter()
        .skip_while(|c| **c == b' ')
        .take_while(|c| c.is_ascii_digit())
        .take(3)
        .map(|c| i64::from(c - b'0'))
        .collect();
    let mut ms = 0;
    for k in 0..3 {
        ms = ms * 10 + digits.get(k).copied().unwrap_or(0);
    }
    ms
}

fn days_in_month(y: i64, m: u8) -> u32 {
    match m {
        2 if (y % 4 == 0 && y % 100 != 0) || y % 400 == 0 => 29,
        2 => 28,
        4 | 6 | 9 | 11 => 30,
        _ => 31,
    }
}

/// Days since 1970-01-01 of a civil date (proleptic Gregorian).
fn days_from_civil(y: i64, m: u32, d: u32) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let m = i64::from(m);
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + i64::from(d) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_days() {
        assert_eq!(days_from_civil(1970, 1, 1), 0);
        assert_eq!(days_from_civil(2008, 3, 1), 13939);
        assert_eq!(days_from_civil(1969, 12, 31), -1);
    }

    #[test]
    fn date_times() {
        // 2007-04-15T12:24:50.900Z (the first Moorea photo's DateTimeOriginal + "90")
        assert_eq!(
            epoch_ms(b"2007:04:15 12:24:50", Some(b"90")),
            Some(1_176_639_890_900)
        );
        assert_eq!(
            epoch_ms(b"2026:12:01 09:00:01", Some(b"500")),
            Some(1_796_115_601_500)
        );
        assert_eq!(
            epoch_ms(b"2026:12:01 09:00:01", Some(b"123456")),
            Some(1_796_115_601_123)
        );
        assert_eq!(
            epoch_ms(b"2026:12:01 09:00:01", Some(b"  ")),
            Some(1_796_115_601_000)
        );
        assert_eq!(
            epoch_ms(b"2026:12:01 09:00:01", None),
            Some(1_796_115_601_000)
        );
        // what cameras without a set clock write, and impossible dates
        assert_eq!(epoch_ms(b"0000:00:00 00:00:00", None), None);
        assert_eq!(epoch_ms(b"2025:02:29 00:00:00", None), None);
        assert_eq!(
            epoch_ms(b"2024:02:29 00:00:00", None),
            Some(1_709_164_800_000)
        );
        assert_eq!(epoch_ms(b"2024:13:01 00:00:00", None), None);
        assert_eq!(epoch_ms(b"2024:01:01 24:00:00", None), None);
        assert_eq!(epoch_ms(b"2024-01-01T00:00:00", None), None);
        assert_eq!(epoch_ms(b"2024:01", None), None);
    }
}
