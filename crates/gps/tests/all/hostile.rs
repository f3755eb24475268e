//! Valid sentences that lie: a spoofer's 1000 km jump, a fix from the future, one going
//! backwards, a walk of small jumps, a wrong first fix, senders not allowed; and a property
//! test over random valid sentences in random order (the feed never panics, never empties
//! its track, never takes a fix out of reach of the fixes before it, and keeps its track in
//! time order).

use crate::common;

use common::{DAY, DAY_MS, gga, rmc};
use proptest::prelude::*;
use rgs_gps::{
    FUTURE_TOLERANCE_MS, Fix, GpsSource, NmeaFeed, POSITION_SCATTER_M, REACQUIRE_MS, Refusal,
    Taken, distance_m, reach_m,
};
use std::net::UdpSocket;
use std::time::{Duration, Instant};

/// 2026-12-17 10:00:00 UTC.
const T0: i64 = DAY * DAY_MS + 10 * 3_600_000;
const MAX_SPEED: f64 = 10.0;
/// Metres per degree of latitude.
const M_PER_DEG: f64 = 111_195.0;

fn feed() -> NmeaFeed {
    NmeaFeed::with_max_speed(2000, MAX_SPEED)
}

/// The boat: 1 m/s north from (-17.48, -149.83).
fn boat(t: i64) -> (f64, f64) {
    (-17.48 + (t - T0) as f64 / 1000.0 / M_PER_DEG, -149.83)
}

/// The RMC and GGA of the boat at `t`, received 50 ms later.
fn epoch(feed: &mut NmeaFeed, t: i64) -> Vec<Taken> {
    let (lat, lon) = boat(t);
    [rmc("GN", t, lat, lon, 'A'), gga("GN", t, lat, lon, 1)]
        .iter()
        .map(|s| feed.take(s, t + 50).expect("valid sentence"))
        .collect()
}

fn times(feed: &NmeaFeed) -> Vec<i64> {
    feed.track()
        .with(|t| t.fixes().map(|f| f.time_ms).collect())
}

#[test]
fn a_jump_of_1000_km_is_refused_and_the_track_keeps_the_boat() {
    let mut f = feed();
    for k in 0..10 {
        epoch(&mut f, T0 + k * 100);
    }
    let held = times(&f);
    // The spoofer: valid fixes 1000 km south for 200 ms, between the boat's own.
    for k in 10..12 {
        let t = T0 + k * 100;
        let (lat, lon) = boat(t);
        let taken = f
            .take(&rmc("GP", t, lat - 9.0, lon, 'A'), t + 10)
            .expect("valid");
        match taken {
            Taken::Refused(Refusal::Implausible {
                distance_m,
                speed_mps,
                ..
            }) => {
                assert!((distance_m - 1_000_755.0).abs() < 1000.0, "{distance_m}");
                assert!(speed_mps > 1e6, "{speed_mps}");
            }
            other => panic!("{other:?}"),
        }
        epoch(&mut f, t);
    }
    let st = f.status();
    assert_eq!(st.implausible, 2, "{st:?}");
    assert!(
        st.last_error
            .as_deref()
            .is_some_and(|e| e.contains("1001 km") && e.contains("gps.max_speed_mps")),
        "{st:?}"
    );
    // The boat's own fixes all went on; the frame at 1.1 s is placed on its track.
    assert_eq!(times(&f).len(), held.len() + 2);
    let p = f.track().at(T0 + 1150).expect("a position");
    assert!((p.lat - boat(T0 + 1150).0).abs() < 1e-6, "{p:?}");
}

#[test]
fn future_and_backward_sentences_leave_the_track_as_it_was() {
    let mut f = feed();
    for k in 0..10 {
        epoch(&mut f, T0 + k * 100);
    }
    let held = times(&f);
    let (lat, lon) = boat(T0 + 900);
    // A day ahead, then the tolerance and one 10 ms step past it.
    let now = T0 + 950;
    for (t, taken) in [
        (T0 + DAY_MS, false),
        (now + FUTURE_TOLERANCE_MS + 10, false),
        (now + FUTURE_TOLERANCE_MS, true),
    ] {
        let r = f.take(&rmc("GP", t, lat, lon, 'A'), now).expect("valid");
        assert_eq!(matches!(r, Taken::Fix(_)), taken, "{t}: {r:?}");
    }
    // A day, an hour, 100 ms back.
    for back in [DAY_MS, 3_600_000, 100] {
        let r = f
            .take(&rmc("GP", T0 + 900 - back, lat, lon, 'A'), now)
            .expect("valid");
        assert!(
            matches!(r, Taken::Refused(Refusal::OutOfOrder { .. })),
            "{back}: {r:?}"
        );
    }
    let st = f.status();
    assert_eq!((st.future, st.out_of_order), (2, 3), "{st:?}");
    let mut expected = held.clone();
    expected.push(now + FUTURE_TOLERANCE_MS);
    assert_eq!(times(&f), expected, "nothing was dropped");
    assert!(f.track().at(T0 + 450).is_ok());
}

#[test]
fn a_walk_of_small_jumps_gets_no_further_than_the_speed_allows() {
    let mut f = feed();
    epoch(&mut f, T0);
    // Each fix 10 ms and 20 m (less than the scatter) further east than the last one sent.
    let (lat, lon0) = boat(T0);
    let m_per_deg_lon = M_PER_DEG * lat.to_radians().cos();
    let mut furthest: f64 = 0.0;
    for k in 1..=500 {
        let t = T0 + k * 10;
        let lon = lon0 + 20.0 * k as f64 / m_per_deg_lon;
        if let Ok(Taken::Fix(fix)) = f.take(&rmc("GP", t, lat, lon, 'A'), t) {
            furthest = furthest.max(distance_m(lat, lon0, fix.lat, fix.lon));
        }
    }
    // 5 s at 10 m/s plus one scatter, never 500 x 20 m.
    assert!(
        furthest <= reach_m(MAX_SPEED, 5000) + 1.0,
        "the walk got {furthest} m"
    );
    assert!(f.status().implausible > 400, "{:?}", f.status());
}

#[test]
fn a_real_move_after_a_long_dropout_is_taken() {
    let mut f = feed();
    epoch(&mut f, T0);
    // 30 minutes later, 5 km away (2.8 m/s): within reach.
    let t = T0 + 1_800_000;
    let (lat, lon) = boat(T0);
    let r = f
        .take(&rmc("GP", t, lat + 5000.0 / M_PER_DEG, lon, 'A'), t + 20)
        .expect("valid");
    assert!(matches!(r, Taken::Fix(_)), "{r:?}");
}

#[test]
fn a_wrong_first_fix_gives_way_to_ten_seconds_of_fixes_that_agree() {
    let mut f = feed();
    // A spoofed first fix 1000 km off, then nothing more from the spoofer.
    let (lat, lon) = boat(T0);
    assert!(matches!(
        f.take(&rmc("GP", T0, lat - 9.0, lon, 'A'), T0 + 10),
        Ok(Taken::Fix(_))
    ));
    let mut restarted_at = None;
    for k in 1..=120 {
        let t = T0 + k * 100;
        if epoch(&mut f, t)
            .iter()
            .any(|x| matches!(x, Taken::Restarted(_)))
        {
            restarted_at = Some(t);
            break;
        }
    }
    let at = restarted_at.expect("the track started again");
    // After REACQUIRE_MS of the machine's clock from the first refused fix (at T0 + 150).
    assert!(at + 50 - (T0 + 150) >= REACQUIRE_MS, "{at}");
    assert!(at - T0 <= REACQUIRE_MS + 200, "{at}");
    let st = f.status();
    assert_eq!(st.restarts, 1, "{st:?}");
    // The new track is the boat's: the fixes that agreed, the spoofed one gone.
    let p = f.track().at(T0 + 5000).expect("a position");
    assert!((p.lat - boat(T0 + 5000).0).abs() < 1e-6, "{p:?}");
    assert!(f.track().with(|t| t.fixes().all(|x| x.lat > lat - 1.0)));
}

#[test]
fn datagrams_from_senders_not_allowed_are_dropped_and_counted() {
    let allowed = UdpSocket::bind("127.0.0.2:0").expect("sender on 127.0.0.2");
    let other = UdpSocket::bind("127.0.0.1:0").expect("sender on 127.0.0.1");
    let gps: rgs_profile::Gps = serde_json::from_value(serde_json::json!({
        "nmea_udp": {"listen": "127.0.0.1:10110", "senders": ["127.0.0.2"]},
        "max_fix_age_ms": 2000
    }))
    .expect("gps section");
    let rgs_profile::GpsInput::NmeaUdp(udp) = &gps.input else {
        panic!("{gps:?}")
    };
    // The profile's senders, on a free port.
    let source = GpsSource::udp_with("127.0.0.1:0", udp.senders.clone(), feed()).expect("binds");
    assert!(
        source.describe().contains("from 127.0.0.2"),
        "{}",
        source.describe()
    );
    let to = source.local_addr().expect("bound");
    let now = rgs_gps::now_ms();
    let (lat, lon) = boat(T0);
    other
        .send_to(rmc("GP", now - 100, lat - 9.0, lon, 'A').as_bytes(), to)
        .expect("send");
    allowed
        .send_to(rmc("GP", now, lat, lon, 'A').as_bytes(), to)
        .expect("send");
    let start = Instant::now();
    while source.status().fixes == 0 || source.status().foreign_datagrams == 0 {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "{:?}",
            source.status()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let st = source.status();
    assert_eq!((st.fixes, st.foreign_datagrams, st.sentences_ok), (1, 1, 1));
    assert_eq!(st.last_foreign, other.local_addr().ok());
    assert!(source.at(now).is_ok_and(|p| (p.lat - lat).abs() < 1e-6));
}

/// One random, valid sentence: its kind, talker, validity, time and position.
#[derive(Debug, Clone)]
struct Random {
    gga: bool,
    valid: bool,
    /// ms from the receive time (10 ms steps, as `hhmmss.ss`), often in the past, sometimes
    /// ahead.
    offset_ms: i64,
    /// Near the boat (metres off) or anywhere.
    place: Place,
    /// ms of this machine's clock since the sentence before (10 ms steps: the sentences
    /// carry hundredths of a second).
    gap_ms: i64,
}

#[derive(Debug, Clone)]
enum Place {
    Near(f64, f64),
    Anywhere(f64, f64),
}

fn random() -> impl Strategy<Value = Random> {
    let place = prop_oneof![
        3 => (-40.0..40.0f64, -40.0..40.0f64).prop_map(|(n, e)| Place::Near(n, e)),
        1 => (-89.0..89.0f64, -179.9..179.9f64).prop_map(|(a, b)| Place::Anywhere(a, b)),
    ];
    let offset = prop_oneof![
        6 => (-50i64..=0).prop_map(|k| k * 10),
        2 => (-100_000i64..=0).prop_map(|k| k * 10),
        1 => (0i64..=1_000).prop_map(|k| k * 10),
        1 => (-10_000_000i64..10_000_000).prop_map(|k| k * 10),
    ];
    (
        any::<bool>(),
        prop::bool::weighted(0.9),
        offset,
        place,
        0i64..150,
    )
        .prop_map(|(gga, valid, offset_ms, place, gap)| Random {
            gga,
            valid,
            offset_ms,
            place,
            gap_ms: gap * 10,
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn random_valid_sentences_never_move_the_boat_beyond_reach(
        events in prop::collection::vec(random(), 1..150)
    ) {
        let mut f = feed();
        let mut received = T0;
        let mut ever_held = false;
        for e in &events {
            received += e.gap_ms;
            let t = received + e.offset_ms;
            let (lat, lon) = match e.place {
                Place::Near(n, east) => {
                    let (la, lo) = boat(received);
                    (la + n / M_PER_DEG, lo + east / (M_PER_DEG * la.to_radians().cos()))
                }
                Place::Anywhere(a, b) => (a, b),
            };
            let s = if e.gga {
                gga("GP", t, lat, lon, if e.valid { 1 } else { 0 })
            } else {
                rmc("GN", t, lat, lon, if e.valid { 'A' } else { 'V' })
            };
            let before: Vec<Fix> = f.track().with(|tr| tr.fixes().copied().collect());
            let taken = f.take(&s, received).expect("a valid checksum parses");
            let after: Vec<Fix> = f.track().with(|tr| tr.fixes().copied().collect());
            ever_held |= !after.is_empty();
            prop_assert!(!ever_held || !after.is_empty(), "the track was emptied by {s}");
            prop_assert!(
                after.windows(2).all(|w| w[0].time_ms < w[1].time_ms),
                "out of time order after {s}"
            );
            match taken {
                Taken::Fix(fix) => {
                    prop_assert!(fix.time_ms <= received + FUTURE_TOLERANCE_MS);
                    if let Some(newest) = before.last() {
                        prop_assert!(fix.time_ms >= newest.time_ms, "{s} older than {newest:?}");
                    }
                    for g in &before {
                        let d = distance_m(g.lat, g.lon, fix.lat, fix.lon);
                        let reach = reach_m(MAX_SPEED, fix.time_ms - g.time_ms);
                        prop_assert!(d <= reach, "{s}: {d} m from {g:?}, more than {reach} m");
                    }
                }
                Taken::Restarted(fix) => {
                    prop_assert!(fix.time_ms <= received + FUTURE_TOLERANCE_MS);
                    prop_assert_eq!(after.last().copied(), Some(fix));
                }
                Taken::Refused(_) | Taken::NoFix | Taken::Depth(_) => {
                    prop_assert_eq!(&before, &after, "a refused or depth sentence changed the track");
                }
            }
        }
        // Any two fixes on the track are within reach of each other.
        let track: Vec<Fix> = f.track().with(|tr| tr.fixes().copied().collect());
        for (i, a) in track.iter().enumerate() {
            for b in &track[i + 1..] {
                let d = distance_m(a.lat, a.lon, b.lat, b.lon);
                prop_assert!(d <= reach_m(MAX_SPEED, b.time_ms - a.time_ms));
            }
        }
        let st = f.status();
        prop_assert_eq!(st.sentences_ok, events.len() as u64);
        prop_assert!(POSITION_SCATTER_M > 0.0);
    }
}
