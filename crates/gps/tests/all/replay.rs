//! A recorded-style NMEA stream replayed over UDP on 127.0.0.1 at 10 Hz into a `nmea_udp`
//! source: RMC + GGA per epoch (sometimes one datagram, sometimes two), a few corrupted
//! checksums, a sentence without one, other kinds of sentence, and a 3-second dropout.

use crate::common;

use common::{DAY, DAY_MS, corrupt, gga, rmc, sentence};
use rgs_gps::{GpsSource, NoFix, now_ms};
use std::net::UdpSocket;
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// 2026-12-17 10:00:00 UTC: the stream's first epoch.
const T0: i64 = DAY * DAY_MS + 10 * 3_600_000;
/// Epochs 0..15 and 45..60 are sent (100 ms apart); 15..45 is the dropout (3 s).
const BEFORE: std::ops::Range<i64> = 0..15;
const AFTER: std::ops::Range<i64> = 45..60;
const MAX_AGE_MS: u32 = 1000;

fn time(k: i64) -> i64 {
    T0 + k * 100
}
fn lat(k: i64) -> f64 {
    -17.48 + k as f64 * 1e-5
}
fn lon(k: i64) -> f64 {
    -149.83 + k as f64 * 2e-5
}
fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-6
}

/// The datagrams of epoch `k`, and how many of their sentences have a bad or no checksum.
fn epoch(k: i64) -> (Vec<String>, u64) {
    let r = rmc("GN", time(k), lat(k), lon(k), 'A');
    let g = gga("GN", time(k), lat(k), lon(k), 1);
    match k {
        // The GGA corrupted: the RMC still gives the fix.
        3 | 50 => (vec![format!("{r}\r\n{}\r\n", corrupt(&g))], 1),
        // Both corrupted: no fix at this epoch.
        8 => (vec![format!("{}\r\n", corrupt(&r)), corrupt(&g)], 2),
        // No checksum on the RMC.
        11 => {
            let bare = r
                .rsplit_once('*')
                .map(|(b, _)| b.to_string())
                .unwrap_or_default();
            (vec![format!("{bare}\r\n{g}\r\n")], 1)
        }
        // Satellites in view, then the two sentences in their own datagrams.
        k if k % 5 == 0 => (
            vec![
                format!("{}\r\n", sentence("GNGSV,1,1,01,05,40,083,46")),
                format!("{r}\r\n"),
                format!("{g}\r\n"),
            ],
            0,
        ),
        _ => (vec![format!("{r}\r\n{g}\r\n")], 0),
    }
}

fn wait_for(source: &GpsSource, what: &str, ok: impl Fn(&rgs_gps::GpsStatus) -> bool) {
    let start = Instant::now();
    while !ok(&source.status()) {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "timed out waiting for {what}: {:?}",
            source.status()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn replayed_stream_with_bad_checksums_and_a_dropout() {
    // The stream's boat makes about 24 m/s (a fast track, for interpolation to show): the
    // speed limit is set above it.
    let feed = rgs_gps::NmeaFeed::with_max_speed(MAX_AGE_MS, 50.0);
    let source = GpsSource::udp_with("127.0.0.1:0", None, feed).expect("binds");
    let target = source.local_addr().expect("a bound address");
    assert_eq!(source.status().fixes, 0);
    assert_eq!(source.at(T0), Err(NoFix::Empty));

    let (dropout_tx, dropout_rx) = mpsc::channel();
    let sender = std::thread::spawn(move || {
        let sock = UdpSocket::bind("127.0.0.1:0").expect("sender binds");
        let mut bad = 0;
        let mut send = |range: std::ops::Range<i64>| {
            for k in range {
                let (datagrams, b) = epoch(k);
                bad += b;
                for d in datagrams {
                    sock.send_to(d.as_bytes(), target).expect("send");
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        };
        send(BEFORE);
        dropout_tx.send(()).expect("signal");
        std::thread::sleep(Duration::from_secs(3));
        send(AFTER);
        bad
    });

    // During the dropout, the live status says the GPS is lost.
    dropout_rx.recv().expect("the first part was sent");
    let dropout = Instant::now();
    wait_for(&source, "the first part", |s| {
        s.fixes + s.bad_checksum >= 30
    });
    let at_dropout = source.status();
    assert!(!at_dropout.lost(now_ms()), "{at_dropout:?}");
    std::thread::sleep(Duration::from_millis(1500).saturating_sub(dropout.elapsed()));
    let mid = source.status();
    if dropout.elapsed() < Duration::from_millis(2500) {
        assert!(mid.lost(now_ms()), "no fix for 1.5 s: lost: {mid:?}");
        assert_eq!(mid.last_fix.map(|f| f.time_ms), Some(time(14)));
    } // else the machine was too slow to look inside the dropout in time

    let bad = sender.join().expect("sender");
    // Fixes: two sentences per epoch, less the corrupted ones.
    let epochs = (BEFORE.end - BEFORE.start + AFTER.end - AFTER.start) as u64;
    wait_for(&source, "the whole stream", |s| {
        s.fixes + s.bad_checksum >= 2 * epochs
    });
    let st = source.status();
    assert_eq!(st.bad_checksum, bad, "{st:?}");
    assert_eq!(st.bad_checksum, 5, "{st:?}");
    assert_eq!(st.fixes, 2 * epochs - 5, "{st:?}");
    assert_eq!(st.rejected, 0, "{st:?}");
    assert_eq!(
        st.sentences_ok,
        st.fixes + 5,
        "GSV at 0, 5, 10, 45, 55: {st:?}"
    );
    assert!(!st.lost(now_ms()));
    assert_eq!(st.last_fix.map(|f| f.time_ms), Some(time(59)));

    // Between two epochs: interpolated.
    let p = source.at(time(4) + 30).expect("a position");
    assert!(
        p.interpolated && p.age_ms == 30 && p.fix_time_ms == time(4),
        "{p:?}"
    );
    assert!(
        close(p.lat, lat(4) + 0.3e-5) && close(p.lon, lon(4) + 0.6e-5),
        "{p:?}"
    );
    // Epoch 8 was lost to corruption: interpolated between 7 and 9.
    let p = source.at(time(8)).expect("a position");
    assert!(p.interpolated && p.age_ms == 100, "{p:?}");
    assert!(close(p.lat, lat(8)) && close(p.lon, lon(8)), "{p:?}");
    // On an epoch: that fix.
    let p = source.at(time(50)).expect("a position");
    assert!(
        !p.interpolated && p.age_ms == 0 && close(p.lat, lat(50)),
        "{p:?}"
    );
    // Into the dropout: placed while the nearest fix is within 1000 ms ...
    let p = source
        .at(time(14) + 900)
        .expect("900 ms after the last fix");
    assert!(p.interpolated && p.age_ms == 900, "{p:?}");
    let p = source.at(time(45) - 1000).expect("1000 ms before the next");
    assert_eq!(p.age_ms, 1000);
    // ... refused in the middle of it.
    assert_eq!(
        source.at(time(30)),
        Err(NoFix::TooOld {
            age_ms: 1500,
            max_fix_age_ms: 1000
        })
    );
    assert!(matches!(
        source.at(time(14) + 1100),
        Err(NoFix::TooOld { age_ms: 1100, .. })
    ));
    // After the newest fix: the newest, no extrapolation, within the limit.
    let p = source.at(time(59) + 400).expect("within the limit");
    assert!(!p.interpolated && close(p.lat, lat(59)), "{p:?}");
    assert!(matches!(
        source.at(time(59) + 1001),
        Err(NoFix::TooOld { .. })
    ));
    // Before the stream.
    assert!(source.at(time(0) - 5000).is_err());

    // Dropping the source stops its thread and frees the port.
    drop(source);
    UdpSocket::bind(target).expect("the port is free again");
}
