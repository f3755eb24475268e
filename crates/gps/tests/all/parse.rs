//! NMEA 0183 sentences in the format receivers send: GGA and RMC read, checksums verified,
//! invalid fixes and corrupted sentences refused and counted, GGA dated across midnight.

use crate::common;

use common::{DAY, DAY_MS, corrupt, gga, rmc, sentence};
use rgs_gps::{NmeaFeed, Sentence, SentenceError, parse_sentence};

const T0: i64 = DAY * DAY_MS + 10 * 3_600_000; // 2026-12-17 10:00:00 UTC

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-6
}

#[test]
fn the_classic_gga_and_rmc_lines() {
    // The examples every NMEA reference quotes, with the checksums they carry.
    let gga = "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47";
    let Ok(Sentence::Gga(g)) = parse_sentence(gga) else {
        panic!("{:?}", parse_sentence(gga))
    };
    assert_eq!(g.time_of_day_ms, Some((12 * 3600 + 35 * 60 + 19) * 1000));
    let (lat, lon) = g.position.expect("a position");
    assert!(close(lat, 48.0 + 7.038 / 60.0) && close(lon, 11.0 + 31.0 / 60.0));
    assert!(g.valid);

    let rmc = "$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A\r\n";
    let Ok(Sentence::Rmc(r)) = parse_sentence(rmc) else {
        panic!("{:?}", parse_sentence(rmc))
    };
    assert!(r.valid);
    // 1994-03-23 12:35:19 UTC.
    assert_eq!(r.time_ms(), Some(764_426_119_000));
}

#[test]
fn every_talker_and_the_southern_western_hemispheres() {
    for talker in ["GP", "GN", "GL", "GA", "BD"] {
        let line = rmc(talker, T0 + 250, -17.4812345, -149.8312345, 'A');
        let Ok(Sentence::Rmc(r)) = parse_sentence(&line) else {
            panic!("{line}: {:?}", parse_sentence(&line))
        };
        assert_eq!(r.time_ms(), Some(T0 + 250), "{line}");
        let (lat, lon) = r.position.expect("a position");
        assert!(
            close(lat, -17.4812345) && close(lon, -149.8312345),
            "{line}"
        );
        let line = gga(talker, T0, 17.5, 149.75, 2);
        assert!(
            matches!(parse_sentence(&line), Ok(Sentence::Gga(g)) if g.valid),
            "{line}"
        );
    }
}

#[test]
fn invalid_fixes_are_not_positions() {
    let mut feed = NmeaFeed::new(2000);
    assert_eq!(feed.line(&gga("GP", T0, 1.0, 2.0, 0), T0), Ok(None));
    assert_eq!(feed.line(&rmc("GP", T0, 1.0, 2.0, 'V'), T0), Ok(None));
    // A GGA with no fix usually has empty position fields.
    let empty = sentence("GPGGA,100000.00,,,,,0,00,99.99,,,,,,");
    assert_eq!(feed.line(&empty, T0), Ok(None));
    let st = feed.status();
    assert_eq!((st.sentences_ok, st.no_fix, st.fixes), (3, 3, 0));
    assert!(feed.track().with(|t| t.is_empty()));
    assert!(st.lost(T0));
}

#[test]
fn bad_and_missing_checksums_are_refused_and_counted() {
    let mut feed = NmeaFeed::new(2000);
    let good = gga("GN", T0, -17.48, -149.83, 1);
    let bad = corrupt(&good);
    let err = feed.line(&bad, T0).expect_err("a wrong checksum");
    assert!(matches!(err, SentenceError::BadChecksum { .. }), "{err}");
    let msg = err.to_string();
    assert!(msg.contains("GNGGA") && msg.contains("checksum"), "{msg}");
    let bare = good.rsplit_once('*').expect("checksum").0.to_string();
    let err = feed.line(&bare, T0).expect_err("no checksum");
    assert!(matches!(err, SentenceError::NoChecksum { .. }), "{err}");
    // A flipped character in the content, checksum as sent.
    let flipped = good.replacen("GGA,10", "GGA,11", 1);
    assert!(feed.line(&flipped, T0).is_err_and(|e| e.is_checksum()));
    // Not NMEA at all, and a sentence whose fields are wrong under a right checksum.
    assert!(feed.line("hello", T0).is_err());
    let nonsense = sentence("GPGGA,ab,cd");
    let err = feed.line(&nonsense, T0).expect_err("fields");
    assert!(
        matches!(err, SentenceError::Fields { kind: "GGA", .. }),
        "{err}"
    );
    // Another kind of sentence, fine and unused.
    assert_eq!(feed.line(&sentence("GPGSV,1,1,00"), T0), Ok(None));
    assert!(feed.line(&good, T0).is_ok_and(|f| f.is_some()));

    let st = feed.status();
    assert_eq!(st.bad_checksum, 3, "{st:?}");
    assert_eq!(st.rejected, 2, "{st:?}");
    assert_eq!((st.sentences_ok, st.fixes), (2, 1), "{st:?}");
    assert!(feed.track().with(|t| t.len()) == 1);
    assert!(!st.lost(T0 + 2000) && st.lost(T0 + 2001), "{st:?}");
}

#[test]
fn gga_takes_the_date_of_the_latest_rmc_across_midnight() {
    let midnight = (DAY + 1) * DAY_MS;
    let mut feed = NmeaFeed::new(2000);
    // The wall clock is a day off: the RMC's date wins.
    let wall = midnight + 3 * DAY_MS;
    let f = feed
        .line(&rmc("GP", midnight - 100, 1.0, 2.0, 'A'), wall)
        .expect("rmc");
    assert_eq!(f.map(|f| f.time_ms), Some(midnight - 100));
    let f = feed
        .line(&gga("GP", midnight + 200, 1.0, 2.0, 1), wall + 300)
        .expect("gga");
    assert_eq!(f.map(|f| f.time_ms), Some(midnight + 200), "the next day");
    // A late one is dated the day before (and, older than the newest fix, not taken).
    let late = parse_sentence(&gga("GP", midnight - 50, 1.0, 2.0, 1)).expect("gga");
    let mut decoder = rgs_gps::Decoder::new();
    let first = parse_sentence(&rmc("GP", midnight - 100, 1.0, 2.0, 'A')).expect("rmc");
    assert!(decoder.fix(&first, wall).is_some());
    assert_eq!(
        decoder.decode(&late, wall + 350).map(|f| f.time_ms),
        Some(midnight - 50),
        "a late one, the day before"
    );
    let f = feed
        .line(&gga("GP", midnight - 50, 1.0, 2.0, 1), wall + 350)
        .expect("gga");
    assert_eq!(f, None);
    assert_eq!(feed.status().out_of_order, 1);
}

#[test]
fn gga_without_rmc_takes_the_wall_clock_date() {
    let midnight = (DAY + 1) * DAY_MS;
    let mut feed = NmeaFeed::new(2000);
    let f = feed
        .line(&gga("GN", T0, 1.0, 2.0, 1), T0 + 40)
        .expect("gga");
    assert_eq!(f.map(|f| f.time_ms), Some(T0));
    // Received just after midnight by the wall clock, fix just before.
    let f = feed
        .line(&gga("GN", midnight - 300, 1.0, 2.0, 1), midnight + 100)
        .expect("gga");
    assert_eq!(f.map(|f| f.time_ms), Some(midnight - 300));
}
