//! The boat's GPS through the real binary: `rgs run` with a profile naming an NMEA 0183 UDP
//! source, fed by a local sender on 127.0.0.1 replaying a recorded-style stream (RMC + GGA at
//! 10 Hz, some sentences with bad checksums, a dropout). Each frame set gets the fix nearest
//! its time, interpolated, with the fix's age in the record; in the dropout it keeps its
//! EXIF position, and the run says the GPS was lost. The camera's clock runs 400 ms behind
//! (`clock_offset_ms: 400`): sets are placed at the corrected time. The RMC's speed and
//! course reach the records, and a GPS time weeks off this machine's clock is warned about.

use crate::common;

use common::fixtures::*;
use common::rgs;
use std::net::UdpSocket;
use std::time::Duration;

/// The demo frames' time: 2026-12-01 09:00:00 UTC, frame i at i x 0.5 s.
const DAY: &str = "011226";

fn nmea(body: &str) -> String {
    let sum = body.bytes().fold(0u8, |a, b| a ^ b);
    format!("${body}*{sum:02X}")
}

fn coord(v: f64, pos: char, neg: char, deg_digits: usize) -> String {
    let a = v.abs();
    let d = a.trunc();
    let m = (a - d) * 60.0;
    format!(
        "{:0w$}{:08.5},{}",
        d as u32,
        m,
        if v < 0.0 { neg } else { pos },
        w = deg_digits
    )
}

/// The boat's position at `t_ms` after the start: 111 m north of the frames' EXIF track
/// (so a position from the GPS is told from one from EXIF), moving east 1 m/s.
fn boat(t_ms: u64) -> (f64, f64) {
    let lat = -17.48 + 0.001;
    let lon = -149.83 + (t_ms as f64 / 1e3) / (111_320.0 * (17.48f64).to_radians().cos());
    (lat, lon)
}

fn sentences(t_ms: u64) -> [String; 2] {
    let (lat, lon) = boat(t_ms);
    let secs = t_ms / 1000;
    let time = format!(
        "09{:02}{:02}.{:02}",
        secs / 60,
        secs % 60,
        (t_ms % 1000) / 10
    );
    let (la, lo) = (coord(lat, 'N', 'S', 2), coord(lon, 'E', 'W', 3));
    [
        nmea(&format!("GPRMC,{time},A,{la},{lo},1.9,90.0,{DAY},,,A")),
        nmea(&format!("GPGGA,{time},{la},{lo},1,09,0.9,2.0,M,0.0,M,,")),
    ]
}

#[test]
fn frame_sets_get_the_boats_fix_nearest_their_time_and_survive_a_dropout() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (made, frames) = live_frames(tmp.path(), 12);
    let model = make_model(tmp.path(), "tiny");
    let out = tmp.path().join("out");
    // A free port for the run's GPS socket.
    let port = UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("free port")
        .port();
    let profile = write_profile(
        tmp.path(),
        &Setup::new(model, one_camera(&frames), out.clone()),
    );
    let text = std::fs::read_to_string(&profile).expect("profile");
    let text = text
        .replace(
            "outputs:",
            &format!("gps: {{ nmea_udp: \"127.0.0.1:{port}\", max_fix_age_ms: 300 }}\noutputs:"),
        )
        .replace("side: centre,", "side: centre, clock_offset_ms: 400,");
    std::fs::write(&profile, text).expect("profile");

    let log = out.join("decisions.jsonl");
    let run = LiveRun::start(&profile, &frames, &log);
    run.wait_for_line("GPS position source started");
    // The recorded stream, 0 to 6 s at 10 Hz; nothing from 1.6 s to 4.4 s (the dropout);
    // every seventh sentence with a wrong checksum.
    let sender = UdpSocket::bind("127.0.0.1:0").expect("sender");
    let mut bad = 0;
    let mut n = 0;
    for k in 0..=60u64 {
        let t = k * 100;
        if t > 1500 && t < 4500 {
            continue;
        }
        for mut s in sentences(t) {
            n += 1;
            if n % 7 == 0 {
                s.replace_range(s.len() - 2.., "00");
                bad += 1;
            }
            sender
                .send_to(format!("{s}\r\n").as_bytes(), ("127.0.0.1", port))
                .expect("send");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    std::thread::sleep(Duration::from_millis(300));
    run.feed(&made, 0..made.len());
    let (status, stderr) = run.stop();
    assert!(status.success(), "{stderr}");
    assert!(bad > 0);

    let recs = rgs_log::read_log(&log).expect("log").records;
    assert_eq!(recs.len(), 12);
    for (i, r) in recs.iter().enumerate() {
        let t = i as u64 * 500 + 400;
        let fix = r.gps_fix.expect("every set has a position: GPS or EXIF");
        let gps = r.gps.expect("position");
        let in_dropout = t > 1500 + 300 && t < 4500 - 300;
        if in_dropout {
            assert_eq!(
                fix.source,
                rgs_log::FixSource::Exif,
                "set {i} at {t} ms: {fix:?}"
            );
            assert!((gps.lat - -17.48).abs() < 1e-6, "EXIF latitude: {gps:?}");
        } else {
            assert_eq!(
                fix.source,
                rgs_log::FixSource::Nmea,
                "set {i} at {t} ms: {fix:?}"
            );
            let age = fix.age_ms.expect("age");
            assert!(age <= 100.0, "set {i}: the nearest fix is {age} ms away");
            let (lat, lon) = boat(t);
            assert!(
                (gps.lat - lat).abs() < 2e-6 && (gps.lon - lon).abs() < 2e-6,
                "set {i}: {gps:?} vs ({lat}, {lon})"
            );
            let m = r.motion.expect("the RMC's speed and course");
            assert!((m.sog_mps - 1.9 * 1852.0 / 3600.0).abs() < 1e-3, "{m:?}");
            assert_eq!(m.cog_deg, Some(90.0));
        }
        let offset = r.gps_clock_offset_ms.expect("the clock check");
        assert!(
            offset > 86_400_000.0,
            "GPS time is weeks behind this clock: {offset}"
        );
    }
    assert!(recs.iter().any(|r| {
        r.gps_fix
            .is_some_and(|f| f.source == rgs_log::FixSource::Exif)
    }));
    assert!(
        stderr.contains("GPS lost"),
        "the run says the GPS was lost:\n{stderr}"
    );
    assert_eq!(
        stderr.matches("this machine's clock is").count(),
        1,
        "the clock offset is warned about once:\n{stderr}"
    );
}

/// An RMC at `t_ms` after the frames' start, at a position, dated `ddmmyy`.
fn rmc_at(t_ms: u64, lat: f64, lon: f64, date: &str) -> String {
    let secs = t_ms / 1000;
    let time = format!(
        "09{:02}{:02}.{:02}",
        secs / 60,
        secs % 60,
        (t_ms % 1000) / 10
    );
    nmea(&format!(
        "GPRMC,{time},A,{},{},1.9,90.0,{date},,,A",
        coord(lat, 'N', 'S', 2),
        coord(lon, 'E', 'W', 3)
    ))
}

#[test]
fn spoofed_jumps_dated_sentences_and_foreign_senders_do_not_move_the_boat() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (made, frames) = live_frames(tmp.path(), 12);
    let model = make_model(tmp.path(), "tiny");
    let out = tmp.path().join("out");
    let port = UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("free port")
        .port();
    let profile = write_profile(
        tmp.path(),
        &Setup::new(model, one_camera(&frames), out.clone()),
    );
    let text = std::fs::read_to_string(&profile).expect("profile");
    // The plotter on 127.0.0.1; 127.0.0.2 is not one of its senders.
    let text = text.replace(
        "outputs:",
        &format!("gps: {{ nmea_udp: {{ listen: \"127.0.0.1:{port}\", senders: [\"127.0.0.1\"] }}, max_fix_age_ms: 300, max_speed_mps: 5 }}\noutputs:"),
    );
    std::fs::write(&profile, text).expect("profile");

    let log = out.join("decisions.jsonl");
    let run = LiveRun::start(&profile, &frames, &log);
    run.wait_for_line("GPS position source started");
    let plotter = UdpSocket::bind("127.0.0.1:0").expect("sender");
    let foreign = UdpSocket::bind("127.0.0.2:0").expect("a sender on 127.0.0.2");
    let send = |s: &UdpSocket, line: &str| {
        s.send_to(format!("{line}\r\n").as_bytes(), ("127.0.0.1", port))
            .expect("send");
    };
    // First of all, a foreign sender's fix 1000 km away: were it read, it would be the
    // track's first fix.
    let (lat0, lon0) = boat(0);
    send(&foreign, &rmc_at(0, lat0 - 9.0, lon0, DAY));
    std::thread::sleep(Duration::from_millis(50));
    for k in 0..=60u64 {
        let t = k * 100;
        for s in sentences(t) {
            send(&plotter, &s);
        }
        let (lat, lon) = boat(t);
        match t {
            // Valid fixes 1000 km south for 200 ms, between the boat's own.
            2000..=2200 => send(&plotter, &rmc_at(t + 50, lat - 9.0, lon, DAY)),
            // A fix dated half a year ahead of this machine's clock, one a day back.
            3000 => send(&plotter, &rmc_at(t + 50, lat, lon, "010627")),
            3500 => send(&plotter, &rmc_at(t + 50, lat, lon, "301126")),
            _ => {}
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    std::thread::sleep(Duration::from_millis(300));
    run.feed(&made, 0..made.len());
    let (status, stderr) = run.stop();
    assert!(status.success(), "{stderr}");

    // Every frame set, the spoofed 200 ms included, is placed on the boat's true track.
    let recs = rgs_log::read_log(&log).expect("log").records;
    assert_eq!(recs.len(), 12);
    for (i, r) in recs.iter().enumerate() {
        let t = i as u64 * 500;
        let fix = r.gps_fix.expect("a position");
        assert_eq!(fix.source, rgs_log::FixSource::Nmea, "set {i}: {fix:?}");
        let gps = r.gps.expect("position");
        let (lat, lon) = boat(t);
        assert!(
            (gps.lat - lat).abs() < 2e-6 && (gps.lon - lon).abs() < 2e-6,
            "set {i} at {t} ms: {gps:?} vs ({lat}, {lon})"
        );
    }
    for said in [
        "GPS jump refused: 3 fixes",
        "1001 km from a fix",
        "GPS fixes from the future refused: 1",
        "GPS fixes out of time order refused: 1",
        "GPS datagrams from senders not in gps.nmea_udp.senders dropped: 1 (the last from 127.0.0.2:",
    ] {
        assert!(stderr.contains(said), "the run says `{said}`:\n{stderr}");
    }
    assert!(!stderr.contains("GPS lost"), "{stderr}");
}

/// The echo sounder's `DPT` at `depth_m` (offset 0.3 m: the transducer below the waterline).
fn dpt(depth_m: f64) -> String {
    nmea(&format!("SDDPT,{:.1},0.3", depth_m - 0.3))
}

#[test]
fn the_echo_sounders_depth_sizes_each_sets_footprint_and_holds_drops_outside_the_range() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (made, frames) = live_frames(tmp.path(), 12);
    let model = make_model(tmp.path(), "tiny");
    let out = tmp.path().join("out");
    let port = UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("free port")
        .port();
    let camera = format!(
        "  - {{ id: down, side: centre, source: {{ folder: \"{}\" }}, draft_m: 0.5, fov_deg: {{ along: 60, across: 75 }} }}",
        frames.display()
    );
    let mut setup = Setup::new(model, camera, out.clone());
    setup.vessel = "{ name: RV Test, speed_mps: 1.0, footprint_along_track_m: 5.0, depth_m: { min: 1.4, max: 10.4 } }".into();
    setup.extra_decision = String::new();
    let profile = write_profile(tmp.path(), &setup);
    let text = std::fs::read_to_string(&profile)
        .expect("profile")
        .replace(
            "outputs:",
            &format!("gps: {{ nmea_udp: \"127.0.0.1:{port}\", max_fix_age_ms: 300 }}\noutputs:"),
        )
        // Drops as often as the decisions ask: the depth is what holds them.
        .replace("min_spacing_m: 1.0", "min_spacing_m: 0.01")
        .replace(
            "  report: ",
            &format!("  kml: \"{}/track.kml\"\n  report: ", out.display()),
        )
        .replace("inventory: 5", "inventory: 100");
    std::fs::write(&profile, text).expect("profile");
    let validated = rgs()
        .args(["validate", "--no-sources"])
        .arg(&profile)
        .output()
        .expect("rgs validate");
    assert!(
        validated.status.success(),
        "{}",
        String::from_utf8_lossy(&validated.stdout)
    );

    let log = out.join("decisions.jsonl");
    let run = LiveRun::start(&profile, &frames, &log);
    run.wait_for_line("GPS position source started");
    // 0 to 6 s at 10 Hz: the fixes, and the depth: 5 m to 3 s, then 15 m (past the range).
    let sender = UdpSocket::bind("127.0.0.1:0").expect("sender");
    for k in 0..=60u64 {
        let t = k * 100;
        let depth = if t < 3000 { 5.0 } else { 15.0 };
        let [rmc, gga] = sentences(t);
        let datagram = format!("{rmc}\r\n{gga}\r\n{}\r\n", dpt(depth));
        sender
            .send_to(datagram.as_bytes(), ("127.0.0.1", port))
            .expect("send");
        std::thread::sleep(Duration::from_millis(2));
    }
    std::thread::sleep(Duration::from_millis(300));
    run.feed(&made, 0..made.len());
    let (status, stderr) = run.stop();
    assert!(status.success(), "{stderr}");

    let recs = rgs_log::read_log(&log).expect("log").records;
    assert_eq!(recs.len(), 12, "every set is analysed, decided and logged");
    let footprint = |altitude: f64| 2.0 * altitude * 30f64.to_radians().tan();
    let mut held = 0;
    let mut inside_deploys = 0;
    for (i, r) in recs.iter().enumerate() {
        let t = i as u64 * 500;
        assert!(r.analysis.is_some(), "set {i} analysed");
        let d = r
            .depth
            .unwrap_or_else(|| panic!("set {i} at {t} ms has a depth"));
        let want = match t {
            ..=2500 => 5.0,
            3500.. => 15.0,
            _ => d.depth_m,
        };
        assert!((d.depth_m - want).abs() < 1e-9, "set {i} at {t} ms: {d:?}");
        let altitude = d.altitude_m.expect("the camera gives its draft");
        assert!((altitude - (want - 0.5)).abs() < 1e-9, "{d:?}");
        let f = d.footprint_along_m.expect("and its field of view");
        assert!((f - footprint(altitude)).abs() < 1e-6, "{d:?}");
        let budget = r.budget_ms.expect("a budget");
        assert!(
            (budget - f * 1000.0).abs() < 1e-3,
            "at 1 m/s: {budget} ms for {f} m"
        );
        let outside = !(1.4..=10.4).contains(&d.depth_m);
        for a in &r.actuation {
            if outside && r.decision.deploy {
                assert_eq!(a.outcome, "depth", "set {i} at {} m: {a:?}", d.depth_m);
                assert!(!a.triggered);
                held += 1;
            } else {
                assert_ne!(a.outcome, "depth", "set {i} at {} m: {a:?}", d.depth_m);
                inside_deploys += usize::from(a.triggered);
            }
        }
    }
    assert!(held > 0, "some deploy decision past the range was held");
    assert!(inside_deploys > 0, "and some inside it dropped");
    let geojson = std::fs::read_to_string(out.join("track.geojson")).expect("geojson");
    assert!(
        geojson.contains("\"depth_m\": 5.0") && geojson.contains("\"depth_m\": 15.0"),
        "the track shows the depth: {geojson}"
    );
    // The same track as KML: a placemark per set, styled by what happened, with its depth.
    let kml = std::fs::read_to_string(out.join("track.kml")).expect("kml");
    let doc = roxmltree::Document::parse(&kml).expect("well-formed KML");
    let marks: Vec<_> = doc
        .descendants()
        .filter(|n| n.has_tag_name("Placemark"))
        .collect();
    assert_eq!(
        marks.len(),
        recs.len() + 1,
        "a placemark per set and the track"
    );
    for (r, m) in recs.iter().zip(&marks) {
        let style = m
            .descendants()
            .find(|n| n.has_tag_name("styleUrl"))
            .and_then(|n| n.text())
            .expect("style");
        let dropped = r.actuation.iter().any(|a| a.triggered);
        let want = match (dropped, r.decision.deploy) {
            (true, _) => "#dropped",
            (false, true) => "#held",
            (false, false) => "#no-deploy",
        };
        assert_eq!(style, want, "set {}", r.seq);
        let depth = m
            .descendants()
            .find(|n| n.attribute("name") == Some("depth_m"))
            .and_then(|n| n.descendants().find(|c| c.has_tag_name("value")))
            .and_then(|n| n.text())
            .expect("depth");
        assert_eq!(depth, format!("{:.2}", r.depth.expect("depth").depth_m));
    }
}
