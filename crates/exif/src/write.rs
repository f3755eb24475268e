//! The EXIF that a frame copy carries: its capture time, which [`crate::read`] gives back.

use exif::experimental::Writer;
use exif::{Field, In, Tag, Value};

/// A TIFF-structured EXIF block (what a JPEG's APP1 holds after `Exif\0\0`) with
/// `DateTimeOriginal` and `DateTime` at `ms` (ms since the Unix epoch, written as UTC) and
/// its milliseconds in `SubSecTimeOriginal` and `SubSecTime`; empty when `ms` is before
/// year 1 or cannot be written.
pub fn capture_time(ms: i64) -> Vec<u8> {
    let secs = ms.div_euclid(1000);
    let millis = ms.rem_euclid(1000);
    let (y, m, d) = civil_from_days(secs.div_euclid(86_400));
    let t = secs.rem_euclid(86_400);
    if !(1..=9999).contains(&y) {
        return Vec::new();
    }
    let datetime = format!(
        "{y:04}:{m:02}:{d:02} {:02}:{:02}:{:02}",
        t / 3600,
        t / 60 % 60,
        t % 60
    )
    .into_bytes();
    let subsec = format!("{millis:03}").into_bytes();
    let field = |tag, text: &[u8]| Field {
        tag,
        ifd_num: In::PRIMARY,
        value: Value::Ascii(vec![text.to_vec()]),
    };
    let fields = [
        field(Tag::DateTime, &datetime),
        field(Tag::SubSecTime, &subsec),
        field(Tag::DateTimeOriginal, &datetime),
        field(Tag::SubSecTimeOriginal, &subsec),
    ];
    let mut w = Writer::new();
    for f in &fields {
        w.push_field(f);
    }
    let mut out = std::io::Cursor::new(Vec::new());
    match w.write(&mut out, true) {
        Ok(()) => out.into_inner(),
        Err(_) => Vec::new(),
    }
}

/// Days since 1970-01-01 to (year, month, day) (H. Hinnant's `civil_from_days`).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_written_capture_time_reads_back() {
        for ms in [0, 1_176_639_890_900, 1_767_225_599_999, 951_782_400_123] {
            let tiff = super::capture_time(ms);
            // As a JPEG's APP1 would hold it.
            let mut jpeg = vec![0xFF, 0xD8, 0xFF, 0xE1];
            jpeg.extend_from_slice(&u16::try_from(tiff.len() + 8).expect("small").to_be_bytes());
            jpeg.extend_from_slice(b"Exif\0\0");
            jpeg.extend_from_slice(&tiff);
            jpeg.extend_from_slice(&[0xFF, 0xD9]);
            assert_eq!(crate::parse(&jpeg).timestamp_ms, Some(ms), "{ms}");
        }
    }
}
