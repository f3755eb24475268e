//! A `nmea_serial` source on a pseudo-terminal: raw mode set, lines read across arbitrary
//! read boundaries, and the port "unplugged and plugged back" (the pty closed, a new one
//! behind the same device path) keeps working.

use crate::common;

use common::{DAY, DAY_MS, corrupt, gga, rmc};
use rgs_gps::GpsSource;
use rgs_profile::{BaudRate, DevicePath, FixAgeMs, Gps, GpsInput, NmeaSerial};
use std::io::Write;
use std::time::{Duration, Instant};

#[path = "../../../../tests/common/pty.rs"]
mod pty;
use pty::{link, openpty};

const T0: i64 = DAY * DAY_MS + 10 * 3_600_000;

fn wait_for(source: &GpsSource, what: &str, ok: impl Fn(&rgs_gps::GpsStatus) -> bool) {
    let start = Instant::now();
    while !ok(&source.status()) {
        assert!(
            start.elapsed() < Duration::from_secs(15),
            "timed out waiting for {what}: {:?}",
            source.status()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn serial_source_on_a_pty_survives_an_unplug() {
    let dir = tempfile::tempdir().expect("tempdir");
    let device = dir.path().join("gps");
    let mut pty = openpty();
    link(&pty.path, &device);

    let gps = Gps {
        input: GpsInput::NmeaSerial(NmeaSerial {
            device: DevicePath::try_from(device.display().to_string()).expect("absolute"),
            baud: BaudRate::try_from(4800).expect("standard"),
        }),
        max_fix_age_ms: FixAgeMs::try_from(2000).expect("in range"),
        // The stream's boat makes about 74 m/s (steps that show in a 5-decimal position).
        max_speed_mps: rgs_profile::MaxSpeedMps::try_from(100.0).expect("in range"),
    };
    let source = GpsSource::start(&gps).expect("opens the pty");
    assert!(
        source.describe().contains("4800 baud"),
        "{}",
        source.describe()
    );

    // Ten epochs at 10 Hz, written in odd-sized pieces, one GGA corrupted.
    let mut stream = String::new();
    for k in 0..10 {
        let t = T0 + k * 100;
        stream.push_str(&rmc("GP", t, 48.1, 11.5 + k as f64 * 1e-4, 'A'));
        stream.push_str("\r\n");
        let g = gga("GP", t, 48.1, 11.5 + k as f64 * 1e-4, 1);
        stream.push_str(&if k == 4 { corrupt(&g) } else { g });
        stream.push_str("\r\n");
    }
    for chunk in stream.as_bytes().chunks(37) {
        pty.master.write_all(chunk).expect("write");
        std::thread::sleep(Duration::from_millis(2));
    }
    wait_for(&source, "ten epochs", |s| s.fixes + s.bad_checksum >= 20);
    let st = source.status();
    assert_eq!(
        (st.fixes, st.bad_checksum, st.rejected),
        (19, 1, 0),
        "{st:?}"
    );
    let p = source.at(T0 + 450).expect("a position");
    assert!(
        p.interpolated && (p.lon - (11.5 + 4.5e-4)).abs() < 1e-6,
        "{p:?}"
    );

    // Unplugged: the pty goes away; a new one appears under the same device path.
    drop(pty);
    wait_for(&source, "the hang-up to be noticed", |s| {
        s.last_error
            .as_deref()
            .is_some_and(|e| e.starts_with("serial "))
    });
    let mut pty = openpty();
    link(&pty.path, &device);
    let t = T0 + 60_000;
    // A minute later, 2.6 km on (within reach at the limit).
    let again = format!("{}\r\n", rmc("GN", t, 48.12, 11.52, 'A'));
    let start = Instant::now();
    // Until the source has the new port open, what is written may be flushed on open:
    // keep sending, as a GPS does.
    while source.status().fixes < 20 {
        assert!(
            start.elapsed() < Duration::from_secs(15),
            "no fix after the replug: {:?}",
            source.status()
        );
        pty.master.write_all(again.as_bytes()).expect("write");
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(source.at(t).is_ok_and(|p| (p.lat - 48.12).abs() < 1e-9));
    drop(source);
}
