//! `rgs run --serve`: the live console, through the real binary, in headless Chromium with no
//! route beyond loopback. On a boat whose port and starboard decide apart (per-side fusion)
//! the page loads, follows the records as they are written (each side's decision and what
//! became of its drop, each camera's overlay), and the crew pauses and resumes drops:
//! triggers stop at a UDP sink and start again, both controls are in the decision log, and a
//! control without the token is refused. The same run's overlay files, report and GeoJSON
//! say each side's own outcome.

use crate::common;

use common::cdp::{Chromium, chromium_binary};
use common::fixtures::*;
use common::skip::skip;
use common::{http, repo_root, rgs};
use serde_json::Value;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

const TOKEN: &str = "test-token-0123456789abcdef";

/// Copies frame `i` into the watched folder.
fn feed(made: &[std::path::PathBuf], frames: &Path, i: usize) {
    let src = &made[i];
    std::fs::copy(src, frames.join(src.file_name().expect("name"))).expect("copy frame");
}

/// What the page's panel of one side shows: decision, outcome, the outcome's font size and
/// the decision's, the outcome's background.
const SIDE_PANEL: &str = r#"((id) => {
  const el = document.getElementById("side-" + id);
  if (!el) return null;
  const d = el.querySelector(".side-decision"), o = el.querySelector(".side-outcome");
  const why = el.querySelector(".side-why");
  return [d.textContent, o.textContent, getComputedStyle(o).fontSize, getComputedStyle(d).fontSize, getComputedStyle(o).backgroundColor, why.textContent];
})"#;

#[test]
fn the_crew_watches_each_side_and_pauses_and_resumes_drops_from_the_page() {
    let Some(chromium) = chromium_binary() else {
        skip("live console: chromium is not installed (cargo xtask setup installs it)");
        return;
    };
    let tmp = tempfile::tempdir().expect("tempdir");
    // Port frames with deploy patches; starboard frames of the demo's reef alone, which the
    // tiny model never calls `deploy`: port decides to drop, starboard never does.
    let (made, frames) = live_frames(tmp.path(), 18);
    let made_stbd = common::demo_frames(&tmp.path().join("made-starboard"), 18, 7);
    let frames_stbd = tmp.path().join("frames-starboard");
    std::fs::create_dir(&frames_stbd).expect("mkdir");
    let model = make_model(tmp.path(), "tiny");
    let out = tmp.path().join("out");
    let sink = UdpSocket::bind("127.0.0.1:0").expect("udp sink");
    sink.set_read_timeout(Some(Duration::from_millis(200)))
        .expect("timeout");
    // Watched folders that wait for the test's frames however slow Chromium starts.
    let watch = |id: &str, dir: &Path| {
        format!(
            "  - {{ id: {id}, side: {id}, source: {{ watch: {{ dir: \"{}\", stop_after_idle_s: 600 }} }} }}",
            dir.display()
        )
    };
    let profile = write_profile(
        tmp.path(),
        &Setup {
            trigger: format!("{{ udp: \"{}\" }}", sink.local_addr().expect("addr")),
            fusion: "{ per-side: [port, starboard] }",
            ..Setup::new(
                model,
                format!(
                    "{}\n{}",
                    watch("port", &frames),
                    watch("starboard", &frames_stbd)
                ),
                out.clone(),
            )
        },
    );
    // Enough devices for every deploy decision of the survey; PNG overlays, to compare
    // their bands pixel for pixel.
    let text = std::fs::read_to_string(&profile).expect("profile");
    std::fs::write(
        &profile,
        text.replace("inventory: 5", "inventory: 50")
            .replace("/overlays\" }", "/overlays\", format: png }"),
    )
    .expect("profile");

    let mut child = rgs()
        .args([
            "run",
            "--live",
            "--progress",
            "never",
            "--serve",
            "127.0.0.1:0",
        ])
        .arg("--profile")
        .arg(&profile)
        .env(rgs::run::console::TOKEN_ENV, TOKEN)
        .current_dir(repo_root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("rgs runs");
    let (rx, reader) = common::stderr_lines(&mut child);
    let addr: SocketAddr = common::printed_address(&rx, "live console http://");
    assert!(addr.ip().is_loopback());

    let mut page = Chromium::launch(chromium, 1280, 2500);
    page.navigate(&format!("http://{addr}/#token={TOKEN}"));
    page.wait_for(
        "document.readyState === 'complete' && !!window.rgsConsole",
        Duration::from_secs(30),
    );
    let seq = "window.rgsConsole.view && window.rgsConsole.view.decision ? window.rgsConsole.view.decision.seq : -1";
    let mut panels = Vec::new();
    let mut shown_frames = Vec::new();
    // Feeds frame set i (port, then starboard) and waits for the page to show its record,
    // and both cameras' overlays.
    let mut step = |page: &mut Chromium, i: usize| {
        feed(&made, &frames, i);
        feed(&made_stbd, &frames_stbd, i);
        page.wait_for(&format!("({seq}) === {i}"), Duration::from_secs(60));
        panels.push((
            page.eval(&format!("JSON.stringify({SIDE_PANEL}('port'))")),
            page.eval(&format!("JSON.stringify({SIDE_PANEL}('starboard'))")),
            page.eval("document.querySelectorAll('#sides .side').length"),
        ));
        for cam in ["port", "starboard"] {
            let shown = page.wait_for(
                &format!("(() => {{ const img = document.querySelector('#cam-{cam} img'); return img && img.complete && img.naturalWidth > 0 && Number(img.dataset.seq) === {i} ? img.naturalWidth : 0; }})()"),
                Duration::from_secs(30),
            );
            shown_frames.push((i, shown));
        }
    };

    for i in 0..6 {
        step(&mut page, i);
    }
    // The page's controls are live with the token: pause.
    page.eval("document.getElementById('client').value = 'bridge-tablet'; document.getElementById('pause').click(); true");
    let from_seq = page.wait_for(
        "window.rgsConsole.view.paused ? window.rgsConsole.view.paused.from_seq : null",
        Duration::from_secs(30),
    );
    assert_eq!(
        from_seq,
        Value::from(6),
        "the pause applies from the next frame set"
    );
    page.wait_for(
        "document.getElementById('status').textContent === 'DROPS PAUSED'",
        Duration::from_secs(10),
    );
    for i in 6..12 {
        step(&mut page, i);
    }
    let shot = tmp.path().join("console.png");
    page.screenshot(&shot);
    page.eval("document.getElementById('resume').click(); true");
    page.wait_for(
        "window.rgsConsole.view.paused === null",
        Duration::from_secs(30),
    );
    for i in 12..18 {
        step(&mut page, i);
    }

    // Nothing but the console itself was loaded.
    let resources =
        page.eval("JSON.stringify(performance.getEntriesByType('resource').map(e => e.name))");
    let resources: Vec<String> =
        serde_json::from_str(resources.as_str().expect("string")).expect("json");
    assert!(!resources.is_empty());
    for r in &resources {
        assert!(
            r.starts_with(&format!("http://{addr}/")),
            "the page loaded {r}"
        );
    }
    // Controls without the token, or with a wrong one, are refused; so is anything but
    // pause and resume.
    let pause = r#"{"action":"pause","client":"intruder"}"#;
    let (code, body) = http(
        addr,
        "POST",
        "/api/control",
        &["Content-Type: application/json"],
        pause,
    );
    assert_eq!(code, 401, "{body}");
    let (code, _) = http(
        addr,
        "POST",
        "/api/control",
        &["Authorization: Bearer wrong-token-0123456789"],
        pause,
    );
    assert_eq!(code, 401);
    let auth = format!("Authorization: Bearer {TOKEN}");
    let (code, body) = http(
        addr,
        "POST",
        "/api/control",
        &[&auth],
        r#"{"action":"set-alpha","alpha":0.1}"#,
    );
    assert_eq!(code, 400, "{body}");
    let (code, body) = http(
        addr,
        "POST",
        "/api/control",
        &[&auth],
        r#"{"action":"resume"}"#,
    );
    assert_eq!(code, 409, "resuming a live run changes nothing: {body}");
    // The page without the token is read-only.
    // (The old page is marked, so the wait is for the new one, not the one navigating away.)
    page.eval("window.rgsOldPage = true; sessionStorage.clear(); location.href = '/'; true");
    page.wait_for(
        "!window.rgsOldPage && document.readyState === 'complete' && !!window.rgsConsole && !!window.rgsConsole.view && !!document.getElementById('pause')",
        Duration::from_secs(30),
    );
    assert_eq!(
        page.eval("document.getElementById('pause').disabled"),
        Value::Bool(true)
    );

    let (code, metrics) = http(addr, "GET", "/metrics", &[], "");
    assert_eq!(code, 200);
    for m in [
        "rgs_frame_sets_total 18",
        "rgs_stage_latency_seconds_bucket{",
        "rgs_paused_sets_total",
        "rgs_actuation_paused 0",
        "rgs_console_controls_refused_total 2",
        "rgs_decisions_total{decision=\"deploy\"}",
    ] {
        assert!(metrics.contains(m), "/metrics lacks `{m}`:\n{metrics}");
    }
    let (code, health) = http(addr, "GET", "/healthz", &[], "");
    assert_eq!(code, 200);
    let health: Value = serde_json::from_str(&health).expect("healthz json");
    assert_eq!(health["status"], "ok");
    assert_eq!(health["frame_sets"], 18);

    std::fs::write(frames.join("STOP"), b"").expect("STOP");
    std::fs::write(frames_stbd.join("STOP"), b"").expect("STOP");
    let status = child.wait().expect("rgs ends");
    let stderr = reader.join().expect("stderr");
    assert!(status.success(), "rgs run failed:\n{stderr}");
    drop(page);

    // The log: both controls, with the client, and no drop while paused.
    let log = rgs_log::read_log(&out.join("decisions.jsonl")).expect("log");
    assert_eq!(log.records.len(), 18);
    assert_eq!(log.controls.len(), 2, "{:?}", log.controls);
    let (p, r) = (&log.controls[0], &log.controls[1]);
    assert_eq!(p.control, rgs_log::ControlAction::Pause);
    assert_eq!(r.control, rgs_log::ControlAction::Resume);
    assert!(
        p.client.contains("bridge-tablet") && p.client.starts_with("127.0.0.1:"),
        "{}",
        p.client
    );
    assert_eq!((p.from_seq, r.from_seq), (6, 12));
    let triggered: Vec<u64> = log
        .records
        .iter()
        .filter(|rec| rec.actuation.iter().any(|a| a.triggered))
        .map(|rec| rec.seq)
        .collect();
    let held: Vec<u64> = log
        .records
        .iter()
        .filter(|rec| {
            rec.actuation
                .iter()
                .any(|a| a.outcome == rgs_log::PAUSED_OUTCOME)
        })
        .map(|rec| rec.seq)
        .collect();
    assert!(
        triggered.iter().any(|s| *s < 6),
        "drops before the pause: {triggered:?}"
    );
    assert!(
        triggered.iter().any(|s| *s >= 12),
        "drops after the resume: {triggered:?}"
    );
    assert!(
        triggered.iter().all(|s| !(6..12).contains(s)),
        "no drop while paused: {triggered:?}"
    );
    assert!(
        !held.is_empty() && held.iter().all(|s| (6..12).contains(s)),
        "held: {held:?}"
    );
    // The UDP sink got exactly the drops of the log.
    let mut sent = Vec::new();
    let mut buf = [0u8; 2048];
    while let Ok(n) = sink.recv(&mut buf) {
        let v: Value = serde_json::from_slice(&buf[..n]).expect("trigger json");
        sent.push(v["seq"].as_u64().expect("seq"));
    }
    assert_eq!(sent, triggered, "triggers at the sink = drops in the log");

    // What the page showed followed the records: two side panels, each with its own
    // decision and its own dispenser's outcome, the outcome as large as the decision.
    let mut seen = std::collections::BTreeSet::new();
    for (rec, (port, stbd, count)) in log.records.iter().zip(&panels) {
        assert_eq!(count, &Value::from(2), "a panel per side, no boat panel");
        for (side, shown) in [("port", port), ("starboard", stbd)] {
            let shown: Vec<String> =
                serde_json::from_str(shown.as_str().expect("panel")).expect("panel json");
            let v = rgs_overlay::sides::side(rec, side);
            let state = v.state.clone().expect("an outcome");
            assert_eq!(
                shown[0],
                if v.deploy { "DEPLOY" } else { "NO DEPLOY" },
                "set {} {side}",
                rec.seq
            );
            assert_eq!(
                shown[1],
                state.word().to_uppercase(),
                "set {} {side}",
                rec.seq
            );
            let why = state.why().map(|w| format!("by {w}")).unwrap_or_default();
            assert_eq!(shown[5], why, "set {} {side}", rec.seq);
            assert_eq!(
                shown[2], shown[3],
                "the outcome in type as large as the decision"
            );
            let [r, g, b] = state.palette().bg;
            assert_eq!(shown[4], format!("rgb({r}, {g}, {b})"), "{side} {state:?}");
            if side == "starboard" {
                assert_eq!(shown[1], "NO DROP", "starboard never decides to drop");
            }
            seen.insert(shown[1].clone());
        }
    }
    for word in ["DROPPED", "SPACING", "HELD", "NO DROP"] {
        assert!(seen.contains(word), "the page showed {word}: {seen:?}");
    }
    assert_eq!(shown_frames.len(), 36);
    let png = image::open(&shot).expect("screenshot decodes");
    assert!(png.width() >= 1000 && png.height() >= 1000);
    if std::env::var_os("RGS_UPDATE_DOCS").is_some_and(|v| v == "1") {
        std::fs::copy(&shot, repo_root().join("docs").join("console.png")).expect("docs");
    }
    each_side_s_truth_in_the_products(&out, &log.records);
}

/// The overlays, report and GeoJSON of a per-side run whose port decides to drop and whose
/// starboard never does: every overlay's band is the band of its own side's decision and
/// outcome and its own camera's deploy patches; the report has a decision and an outcome
/// column per side, the dispensers table and the legend; the track colours what was dropped.
fn each_side_s_truth_in_the_products(out: &Path, records: &[rgs_log::DecisionRecord]) {
    use rgs_overlay::{Banner, DropState, OverlaySpec, band_height, render};
    for rec in records {
        for cam in ["port", "starboard"] {
            let path = out
                .join("overlays")
                .join(format!("{:06}-{cam}.png", rec.seq));
            let file = image::open(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
                .to_rgb8();
            let banner = Banner::for_camera(rec, cam);
            let text = banner.text();
            let v = rgs_overlay::sides::side(rec, cam);
            let state = v.state.clone().expect("an outcome");
            assert_eq!(banner.state.as_ref(), Some(&state), "{text}");
            assert!(text.contains(&state.label().to_uppercase()), "{text}");
            assert!(
                !text.contains(" of 56"),
                "its own patches, not the set's: {text}"
            );
            let own = rec.patch_classes[cam].chars().filter(|c| *c == '2').count();
            assert!(
                text.contains(&format!("{own} of 28 deploy patches")),
                "{text}"
            );
            if cam == "starboard" {
                assert!(
                    text.contains("NO DEPLOY") && text.contains("| NO DROP |"),
                    "{text}"
                );
            }
            // The band of the file is that band, pixel for pixel.
            let (w, h) = file.dimensions();
            let blank = vec![0u8; (w * h * 3) as usize];
            let spec = OverlaySpec {
                cells: &[],
                patch_classes: &[],
                classes: &[],
                banner: &banner,
            };
            let want = render(&blank, w, h, &spec, w).expect("renders");
            let band = band_height(w, h);
            let differ = (0..band)
                .flat_map(|y| (0..w).map(move |x| (x, y)))
                .filter(|&(x, y)| file.get_pixel(x, y) != want.get_pixel(x, y))
                .count();
            assert_eq!(differ, 0, "{}: the band says {text}", path.display());
        }
    }
    let port_states: Vec<DropState> = records
        .iter()
        .filter_map(|r| rgs_overlay::sides::side(r, "port").state)
        .collect();
    for s in [
        DropState::Dropped,
        DropState::Spacing,
        DropState::Held("crew pause"),
    ] {
        assert!(
            port_states.contains(&s),
            "port was {s:?} somewhere: {port_states:?}"
        );
    }

    let report = std::fs::read_to_string(out.join("report.html")).expect("report");
    for want in [
        "<th>port</th><th>port outcome</th><th>starboard</th><th>starboard outcome</th>",
        "<th>late by (ms)</th>",
        "<th scope=\"row\">port</th>",
        "<th scope=\"row\">starboard</th>",
        "<th scope=\"row\">late frame sets</th>",
        "id=\"legend\"",
    ] {
        assert!(report.contains(want), "the report has {want}");
    }
    if let Some(chromium) = chromium_binary() {
        let profile_dir = tempfile::tempdir().expect("tempdir");
        let dom = std::process::Command::new(chromium)
            .args(common::cdp::HEADLESS)
            .args(["--virtual-time-budget=2000", "--dump-dom"])
            .arg(format!("--user-data-dir={}", profile_dir.path().display()))
            .arg(format!("file://{}", out.join("report.html").display()))
            .stdin(Stdio::null())
            .output()
            .expect("chromium runs");
        let dom = String::from_utf8_lossy(&dom.stdout);
        assert!(
            dom.contains("data-rgs-rendered=\"18\""),
            "the rows were drawn"
        );
        for cell in [
            "<td class=\"state state-dropped\">dropped</td>",
            "<td class=\"state state-held\">held (crew pause)</td>",
            "<td class=\"state state-spacing\">spacing</td>",
            "<td class=\"state state-no-drop\">no drop</td>",
        ] {
            assert!(dom.contains(cell), "the report's rows have {cell}");
        }
    }

    let geo: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("track.geojson")).expect("geojson"))
            .expect("geojson json");
    let points: Vec<&Value> = geo["features"]
        .as_array()
        .expect("features")
        .iter()
        .filter(|f| f["geometry"]["type"] == "Point")
        .collect();
    assert_eq!(points.len(), records.len());
    let mut colours = std::collections::BTreeMap::new();
    for (p, rec) in points.iter().zip(records) {
        let props = &p["properties"];
        let state = rgs_overlay::sides::side(rec, "port")
            .state
            .expect("outcome");
        assert_eq!(props["drop_state"], state.key(), "set {}", rec.seq);
        assert_eq!(props["outcome_port"], state.label().as_str());
        assert_eq!(props["outcome_starboard"], "no drop");
        colours.insert(state.key(), props["marker-color"].clone());
    }
    assert_eq!(colours["dropped"], "#146e28", "dropped: green");
    assert_eq!(
        colours["held"], "#0d2b8f",
        "held: dark blue, not the green of a drop"
    );
    assert_eq!(colours["spacing"], "#ffffff");
}

/// The status of `GET path` sent with this Host header.
fn status_with_host(addr: SocketAddr, path: &str, host: &str) -> u16 {
    let mut s = TcpStream::connect(addr).expect("console reachable");
    s.set_read_timeout(Some(Duration::from_secs(10)))
        .expect("timeout");
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"
    )
    .expect("request");
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    String::from_utf8_lossy(&out)
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0)
}

#[test]
fn the_console_answers_only_its_address_localhost_and_the_serve_host_names() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (made, frames) = live_frames(tmp.path(), 1);
    let model = make_model(tmp.path(), "tiny");
    let out = tmp.path().join("out");
    let profile = write_profile(
        tmp.path(),
        &Setup::new(model, one_camera(&frames), out.clone()),
    );
    let mut child = rgs()
        .args([
            "run",
            "--live",
            "--progress",
            "never",
            "--serve",
            "127.0.0.1:0",
            "--serve-host",
            "boat.local",
        ])
        .arg("--profile")
        .arg(&profile)
        .arg("--frames")
        .arg(&frames)
        .env(rgs::run::console::TOKEN_ENV, TOKEN)
        .current_dir(repo_root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("rgs runs");
    let (rx, reader) = common::stderr_lines(&mut child);
    let addr: SocketAddr = common::printed_address(&rx, "live console http://");
    feed(&made, &frames, 0);
    let port = addr.port();
    // A page elsewhere, rebinding its own name to the boat: refused on every route asked.
    for path in ["/api/state", "/api/frame/down", "/metrics", "/healthz", "/"] {
        assert_eq!(status_with_host(addr, path, "evil.example"), 421, "{path}");
        assert_eq!(
            status_with_host(addr, path, &format!("evil.example:{port}")),
            421,
            "{path}"
        );
    }
    for host in [
        format!("boat.local:{port}"),
        "boat.local".to_string(),
        addr.to_string(),
        format!("localhost:{port}"),
    ] {
        assert_eq!(status_with_host(addr, "/api/state", &host), 200, "{host}");
    }
    std::fs::write(frames.join("STOP"), b"").expect("STOP");
    let status = child.wait().expect("rgs ends");
    let stderr = reader.join().expect("stderr");
    assert!(status.success(), "rgs run failed:\n{stderr}");
    assert!(
        stderr.contains("refused (421)"),
        "the run says a foreign Host was refused:\n{stderr}"
    );
    // A name that is no name is refused before the run starts.
    let bad = rgs()
        .args([
            "run",
            "--serve",
            "127.0.0.1:0",
            "--serve-host",
            "boat local",
        ])
        .arg("--profile")
        .arg(&profile)
        .current_dir(repo_root())
        .output()
        .expect("rgs runs");
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("`boat local` is not a host name"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
}
