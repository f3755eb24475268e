//! One NMEA 0183 sentence: framing and checksum are checked here (every sentence, whatever
//! its kind), the fields of `GGA` and `RMC` are read by the `nmea` crate, those of the
//! echo sounder's `DPT` and `DBT` here (the crate reads no `DBT`, nor a negative `DPT`
//! offset).

use chrono::{Datelike, NaiveDate, NaiveTime, Timelike};
use nmea::ParseResult;
use nmea::sentences::rmc::RmcStatusOfFix;
use thiserror::Error;

/// The longest sentence read, in characters without the line end. NMEA 0183 allows 82 with
/// `\r\n`; some receivers send longer ones (the `nmea` crate's limit, after gpsd's).
pub const MAX_SENTENCE_LEN: usize = nmea::SENTENCE_MAX_LEN;

/// Milliseconds in a day.
pub(crate) const DAY_MS: i64 = 86_400_000;
/// Days from 0001-01-01 (chrono's day 1 of the common era) to 1970-01-01.
const UNIX_EPOCH_DAYS_FROM_CE: i64 = 719_163;

/// A checked sentence.
#[derive(Debug, Clone, PartialEq)]
pub enum Sentence {
    /// `GGA`: fix data, time of day only.
    Gga(Gga),
    /// `RMC`: recommended minimum data, date and time.
    Rmc(Rmc),
    /// `DPT` or `DBT`: the echo sounder's water depth.
    Depth(Depth),
    /// A well-formed sentence of another kind (`GSV`, `VTG`, proprietary `P...`), not used.
    Other {
        /// Its address field (`GPGSV`, `PUBX`).
        address: String,
    },
}

/// What a `GGA` sentence says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gga {
    /// UTC time of day of the fix, ms since midnight.
    pub time_of_day_ms: Option<i64>,
    /// Latitude and longitude, degrees (north and east positive).
    pub position: Option<(f64, f64)>,
    /// The fix quality says the position is a real fix (1 GPS, 2 DGPS, 3 PPS, 4 RTK,
    /// 5 float RTK); 0 (no fix), 6 (dead reckoning), 7 (manual) and 8 (simulation) are not.
    pub valid: bool,
}

/// What an `RMC` sentence says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rmc {
    /// UTC time of day of the fix, ms since midnight.
    pub time_of_day_ms: Option<i64>,
    /// The UTC date, days since 1970-01-01.
    pub date_days: Option<i64>,
    /// Latitude and longitude, degrees (north and east positive).
    pub position: Option<(f64, f64)>,
    /// Status `A` (valid); `V` is a warning: no fix.
    pub valid: bool,
    /// Speed over ground, m/s (the sentence gives knots).
    pub sog_mps: Option<f64>,
    /// Course over ground, degrees true.
    pub cog_deg: Option<f64>,
}

/// Metres per second in one knot.
pub const MPS_PER_KNOT: f64 = 1852.0 / 3600.0;

/// What a `DPT` or `DBT` sentence says: the water depth.
///
/// - `DPT` (depth of water): the depth below the transducer plus the offset when the offset
///   is positive (the transducer's depth below the waterline: the depth below the surface);
///   with a negative offset (a keel reference) the depth below the transducer.
/// - `DBT` (depth below transducer): the metres field, else feet x 0.3048, else fathoms x
///   1.8288.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Depth {
    /// Water depth, metres (`None`: the sounder has no bottom, e.g. out of range).
    pub depth_m: Option<f64>,
    /// `DPT` or `DBT`.
    pub kind: &'static str,
}

impl Rmc {
    /// The fix time, ms since the Unix epoch (UTC), when both date and time are given.
    pub fn time_ms(&self) -> Option<i64> {
        Some(self.date_days? * DAY_MS + self.time_of_day_ms?)
    }
}

/// Why a line is not a usable sentence. Each names the sentence (as received, shortened
/// to [`MAX_SENTENCE_LEN`] characters) and the reason.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum SentenceError {
    /// No `*hh` checksum at the end.
    #[error("`{sentence}`: no checksum (an NMEA sentence ends in `*hh`), not used")]
    NoChecksum {
        /// The sentence.
        sentence: String,
    },
    /// The checksum does not match the content: corrupted on the way.
    #[error(
        "`{sentence}`: checksum {found:02X} does not match {computed:02X}, computed from its content; not used"
    )]
    BadChecksum {
        /// The sentence.
        sentence: String,
        /// The checksum it carries.
        found: u8,
        /// The XOR of its content.
        computed: u8,
    },
    /// Not an NMEA 0183 sentence at all.
    #[error("`{sentence}`: not an NMEA 0183 sentence: {why}")]
    Malformed {
        /// The line.
        sentence: String,
        /// What is wrong.
        why: &'static str,
    },
    /// A `GGA`, `RMC`, `DPT` or `DBT` whose fields do not parse.
    #[error("`{sentence}`: the fields of this {kind} sentence do not parse: {why}")]
    Fields {
        /// The sentence.
        sentence: String,
        /// `GGA`, `RMC`, `DPT` or `DBT`.
        kind: &'static str,
        /// The parser's reason.
        why: String,
    },
}

impl SentenceError {
    /// Whether the sentence was refused for its checksum (missing or wrong).
    pub fn is_checksum(&self) -> bool {
        matches!(
            self,
            SentenceError::NoChecksum { .. } | SentenceError::BadChecksum { .. }
        )
    }
}

/// The line, shortened for a message.
fn shown(line: &str) -> String {
    let mut s: String = line.chars().take(MAX_SENTENCE_LEN).collect();
    if s.len() < line.len() {
        s.push_str("...");
    }
    s.escape_debug().to_string()
}

/// The checksum of a sentence's content (between `$` and `*`).
pub fn checksum(content: &str) -> u8 {
    content.bytes().fold(0, |c, b| c ^ b)
}

/// Checks one sentence (a line; surrounding white space and `\r\n` are ignored) and reads
/// `GGA` and `RMC` fields. Talker ids (`GP`, `GN`, `GL`, `GA`, `BD`, ...) are all accepted.
pub fn parse_sentence(line: &str) -> Result<Sentence, SentenceError> {
    let line = line.trim();
    let malformed = |why| SentenceError::Malformed {
        sentence: shown(line),
        why,
    };
    if line.len() > MAX_SENTENCE_LEN {
        return Err(malformed("longer than a sentence can be"));
    }
    if !line.is_ascii() {
        return Err(malformed("it holds characters that are not ASCII"));
    }
    let Some(body) = line.strip_prefix('$').or_else(|| line.strip_prefix('!')) else {
        return Err(malformed("it does not start with `$`"));
    };
    let Some((content, sum)) = body.rsplit_once('*') else {
        return Err(SentenceError::NoChecksum {
            sentence: shown(line),
        });
    };
    let found = match u8::from_str_radix(sum, 16) {
        Ok(v) if sum.len() == 2 => v,
        _ => {
            return Err(SentenceError::NoChecksum {
                sentence: shown(line),
            });
        }
    };
    let computed = checksum(content);
    if found != computed {
        return Err(SentenceError::BadChecksum {
            sentence: shown(line),
            found,
            computed,
        });
    }
    let address = content.split(',').next().unwrap_or_default();
    if address.is_empty() || !address.bytes().all(|b| b.is_ascii_alphanumeric()) {
        return Err(malformed("its address field is not letters and digits"));
    }
    let kind = if address.len() == 5 && !address.starts_with('P') {
        &address[2..]
    } else {
        ""
    };
    let fields = |why: String, kind| SentenceError::Fields {
        sentence: shown(line),
        kind,
        why,
    };
    match kind {
        "GGA" => match nmea::parse_str(line) {
            Ok(ParseResult::GGA(g)) => Ok(Sentence::Gga(Gga {
                time_of_day_ms: g.fix_time.map(ms_of_day),
                position: g.latitude.zip(g.longitude),
                valid: g.fix_type.is_some_and(|f| f.is_valid()),
            })),
            Ok(_) => Err(fields("not read as GGA".to_string(), "GGA")),
            Err(e) => Err(fields(e.to_string(), "GGA")),
        },
        "RMC" => match nmea::parse_str(line) {
            Ok(ParseResult::RMC(r)) => Ok(Sentence::Rmc(Rmc {
                time_of_day_ms: r.fix_time.map(ms_of_day),
                date_days: r.fix_date.map(days_since_epoch),
                position: r.lat.zip(r.lon),
                valid: r.status_of_fix != RmcStatusOfFix::Invalid,
                sog_mps: r
                    .speed_over_ground
                    .map(|k| f64::from(k) * MPS_PER_KNOT)
                    .filter(|v| v.is_finite() && *v >= 0.0),
                cog_deg: r
                    .true_course
                    .map(f64::from)
                    .filter(|c| c.is_finite())
                    .map(|c| c.rem_euclid(360.0)),
            })),
            Ok(_) => Err(fields("not read as RMC".to_string(), "RMC")),
            Err(e) => Err(fields(e.to_string(), "RMC")),
        },
        "DPT" => dpt(content)
            .map(|depth_m| {
                Sentence::Depth(Depth {
                    depth_m,
                    kind: "DPT",
                })
            })
            .map_err(|why| fields(why.to_string(), "DPT")),
        "DBT" => dbt(content)
            .map(|depth_m| {
                Sentence::Depth(Depth {
                    depth_m,
                    kind: "DBT",
                })
            })
            .map_err(|why| fields(why.to_string(), "DBT")),
        _ => Ok(Sentence::Other {
            address: address.to_string(),
        }),
    }
}

/// A depth field: empty is `None`; anything but a number is an error.
fn number(field: &str) -> Result<Option<f64>, &'static str> {
    if field.is_empty() {
        return Ok(None);
    }
    field
        .parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .map(Some)
        .ok_or("a depth field is not a number")
}

/// The depth of a `DPT` sentence's content (`xxDPT,<depth>,<offset>[,<range>]`): below
/// the transducer, plus a positive offset (to the waterline).
fn dpt(content: &str) -> Result<Option<f64>, &'static str> {
    let f: Vec<&str> = content.split(',').collect();
    if !(3..=4).contains(&f.len()) {
        return Err("expected `DPT,<depth>,<offset>[,<range>]`");
    }
    let offset = number(f[2])?.filter(|o| *o > 0.0).unwrap_or(0.0);
    Ok(number(f[1])?.map(|d| d + offset))
}

/// The depth of a `DBT` sentence's content (`xxDBT,<feet>,f,<metres>,M,<fathoms>,F`):
/// metres, else feet, else fathoms; `None` when all three are empty.
fn dbt(content: &str) -> Result<Option<f64>, &'static str> {
    let f: Vec<&str> = content.split(',').collect();
    if f.len() != 7 || f[2] != "f" && !f[2].is_empty() || f[4] != "M" && !f[4].is_empty() {
        return Err("expected `DBT,<feet>,f,<metres>,M,<fathoms>,F`");
    }
    let value = |i: usize, factor: f64| number(f[i]).map(|v| v.map(|v| v * factor));
    Ok(value(3, 1.0)?.or(value(1, 0.3048)?).or(value(5, 1.8288)?))
}

fn ms_of_day(t: NaiveTime) -> i64 {
    i64::from(t.num_seconds_from_midnight()) * 1000
        + (i64::from(t.nanosecond()) + 500_000) / 1_000_000
}

fn days_since_epoch(d: NaiveDate) -> i64 {
    i64::from(d.num_days_from_ce()) - UNIX_EPOCH_DAYS_FROM_CE
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn epoch_day() {
        let d = NaiveDate::from_ymd_opt(1970, 1, 2).expect("date");
        assert_eq!(days_since_epoch(d), 1);
    }

    fn sentence(content: &str) -> String {
        format!("${content}*{:02X}", checksum(content))
    }

    #[test]
    fn depth_from_dpt_and_dbt() {
        let depth = |content: &str| match parse_sentence(&sentence(content)) {
            Ok(Sentence::Depth(d)) => d.depth_m,
            other => panic!("{content}: {other:?}"),
        };
        assert_eq!(
            depth("SDDPT,5.2,0.5"),
            Some(5.7),
            "offset to the waterline added"
        );
        assert_eq!(
            depth("SDDPT,5.2,-1.0"),
            Some(5.2),
            "keel offset: below the transducer"
        );
        assert_eq!(depth("SDDPT,5.2,"), Some(5.2));
        assert_eq!(depth("SDDPT,,0.5"), None, "no bottom");
        assert_eq!(
            depth("SDDPT,12.5,0.0,100"),
            Some(12.5),
            "NMEA 3: a range field"
        );
        assert!(matches!(
            parse_sentence(&sentence("SDDPT,deep,0.5")),
            Err(SentenceError::Fields { kind: "DPT", .. })
        ));
        assert_eq!(depth("SDDBT,19.7,f,6.0,M,3.3,F"), Some(6.0));
        assert_eq!(
            depth("SDDBT,10.0,f,,M,,F").map(|d| (d * 1e4).round()),
            Some(30480.0)
        );
        assert_eq!(depth("SDDBT,,f,,M,,F"), None);
        assert!(matches!(
            parse_sentence(&sentence("SDDBT,x,f,y,M,z,F")),
            Err(SentenceError::Fields { kind: "DBT", .. })
        ));
        assert!(matches!(
            parse_sentence(&sentence("SDDBT,1,2")),
            Err(SentenceError::Fields { kind: "DBT", .. })
        ));
        assert!(parse_sentence("$SDDBT,19.7,f,6.0,M,3.3,F*00").is_err_and(|e| e.is_checksum()));
    }

    #[test]
    fn other_kinds_and_framing() {
        let content = "GPGSV,1,1,00";
        let line = format!("${content}*{:02X}", checksum(content));
        assert_eq!(
            parse_sentence(&line),
            Ok(Sentence::Other {
                address: "GPGSV".into()
            })
        );
        assert!(matches!(
            parse_sentence("GPGGA,1*00"),
            Err(SentenceError::Malformed { .. })
        ));
        assert!(parse_sentence("$GPGGA,1").is_err_and(|e| e.is_checksum()));
        assert!(parse_sentence("$GPGGA,1*4").is_err_and(|e| e.is_checksum()));
    }
}
