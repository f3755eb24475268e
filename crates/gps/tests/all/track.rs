//! The track of recent fixes: nearest fix, interpolation, the age limit, bounds.

use rgs_gps::{Fix, FixTrack, Located, NoFix};

fn fix(time_ms: i64, lat: f64, lon: f64) -> Fix {
    Fix {
        time_ms,
        lat,
        lon,
        received_ms: time_ms,
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9
}

#[test]
fn empty_track_has_no_fix() {
    assert_eq!(FixTrack::new(2000).at(0), Err(NoFix::Empty));
}

#[test]
fn interpolates_between_the_fixes_around_a_time() {
    let mut t = FixTrack::new(2000);
    t.push(fix(1000, 10.0, 20.0));
    t.push(fix(2000, 11.0, 22.0));
    let p = t.at(1250).expect("a position");
    assert!(
        p.interpolated && close(p.lat, 10.25) && close(p.lon, 20.5),
        "{p:?}"
    );
    assert_eq!((p.age_ms, p.fix_time_ms), (250, 1000));
    let p = t.at(1800).expect("a position");
    assert_eq!((p.age_ms, p.fix_time_ms), (200, 2000));
    // On a fix: that fix, not interpolated.
    assert_eq!(
        t.at(2000),
        Ok(Located {
            lat: 11.0,
            lon: 22.0,
            age_ms: 0,
            interpolated: false,
            fix_time_ms: 2000
        })
    );
}

#[test]
fn no_extrapolation_and_the_age_limit() {
    let mut t = FixTrack::new(2000);
    t.push(fix(10_000, 1.0, 2.0));
    t.push(fix(11_000, 1.5, 2.5));
    // After the newest: the newest, while within the limit.
    let p = t.at(13_000).expect("within the limit");
    assert!(!p.interpolated && p.lat == 1.5 && p.age_ms == 2000, "{p:?}");
    assert_eq!(
        t.at(13_001),
        Err(NoFix::TooOld {
            age_ms: 2001,
            max_fix_age_ms: 2000
        })
    );
    // Before the oldest, likewise.
    assert!(t.at(8_000).is_ok_and(|p| p.lat == 1.0 && p.age_ms == 2000));
    assert!(matches!(
        t.at(7_000),
        Err(NoFix::TooOld { age_ms: 3000, .. })
    ));
    // Inside a gap: refused when both fixes are too far away.
    t.push(fix(16_000, 4.0, 5.0));
    assert!(matches!(
        t.at(13_500),
        Err(NoFix::TooOld { age_ms: 2500, .. })
    ));
    let p = t.at(14_000).expect("2000 ms from the fix after the gap");
    assert!(p.interpolated && close(p.lat, 1.5 + 2.5 * 0.6), "{p:?}");
}

#[test]
fn fixes_out_of_order_and_at_the_same_time() {
    let mut t = FixTrack::new(2000);
    t.push(fix(3000, 3.0, 3.0));
    t.push(fix(1000, 1.0, 1.0));
    t.push(fix(2000, 2.0, 2.0));
    t.push(fix(2000, 2.5, 2.5)); // the GGA of the RMC's epoch
    assert_eq!(t.len(), 3);
    let times: Vec<i64> = t.fixes().map(|f| f.time_ms).collect();
    assert_eq!(times, [1000, 2000, 3000]);
    assert!(t.at(2000).is_ok_and(|p| p.lat == 2.5));
}

#[test]
fn bounded_by_span_and_capacity() {
    let mut t = FixTrack::new(2000);
    for i in 0..5000 {
        t.push(fix(i * 100, 0.0, 0.0));
    }
    assert_eq!(t.len(), FixTrack::CAPACITY);
    let mut t = FixTrack::new(2000);
    for i in 0..700 {
        t.push(fix(i * 1000, 0.0, 0.0)); // 1 Hz for 700 s
    }
    let oldest = t.fixes().next().map(|f| f.time_ms);
    assert_eq!(oldest, Some(699_000 - FixTrack::SPAN_MS));
    // A fix from before the span is not kept, and the track keeps what it had (a fix dated
    // back by a spoofer or a reset receiver never empties it).
    let len = t.len();
    assert!(!t.push(fix(5_000, 9.0, 9.0)));
    assert_eq!(t.len(), len);
    assert!(t.at(699_000).is_ok_and(|p| p.lat == 0.0));
    // Starting again is explicit.
    t.restart([fix(5_000, 9.0, 9.0)]);
    assert_eq!(t.len(), 1);
    assert!(t.at(5_000).is_ok_and(|p| p.lat == 9.0));
}

#[test]
fn across_the_antimeridian_the_short_way() {
    let mut t = FixTrack::new(2000);
    t.push(fix(0, -17.0, 179.9));
    t.push(fix(1000, -17.0, -179.9));
    let p = t.at(500).expect("a position");
    assert!(close(p.lon.abs(), 180.0), "{p:?}");
    let p = t.at(750).expect("a position");
    assert!(close(p.lon, -179.95), "{p:?}");
}
