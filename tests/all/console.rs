//! `rgs run --serve`: the live console, through the real binary, in headless Chromium with no
//! route beyond loopback. The page loads, follows the records as they are written (decision
//! and overlay), and the crew pauses and resumes drops: triggers stop at a UDP sink and start
//! again, both controls are in the decision log, and a control without the token is refused.

use crate::common;

use common::cdp::{Chromium, chromium_binary};
use common::fixtures::*;
use common::skip::skip;
use common::{repo_root, rgs};
use serde_json::Value;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

const TOKEN: &str = "test-token-0123456789abcdef";

/// A raw HTTP/1.1 request; returns the status and the body.
fn http(addr: SocketAddr, method: &str, path: &str, headers: &[&str], body: &str) -> (u16, String) {
    let mut s = TcpStream::connect(addr).expect("console reachable");
    s.set_read_timeout(Some(Duration::from_secs(10)))
        .expect("timeout");
    let mut req = format!("{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n");
    for h in headers {
        req.push_str(h);
        req.push_str("\r\n");
    }
    req.push_str(&format!("Content-Length: {}\r\n\r\n{body}", body.len()));
    s.write_all(req.as_bytes()).expect("request");
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    let text = String::from_utf8_lossy(&out).to_string();
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let body = text
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default();
    (status, body)
}

/// Copies frame `i` into the watched folder.
fn feed(made: &[std::path::PathBuf], frames: &Path, i: usize) {
    let src = &made[i];
    std::fs::copy(src, frames.join(src.file_name().expect("name"))).expect("copy frame");
}

#[test]
fn the_crew_watches_the_run_and_pauses_and_resumes_drops_from_the_page() {
    let Some(chromium) = chromium_binary() else {
        skip("live console: chromium is not installed (cargo xtask setup installs it)");
        return;
    };
    let tmp = tempfile::tempdir().expect("tempdir");
    let (made, frames) = live_frames(tmp.path(), 18);
    let model = make_model(tmp.path(), "tiny");
    let out = tmp.path().join("out");
    let sink = UdpSocket::bind("127.0.0.1:0").expect("udp sink");
    sink.set_read_timeout(Some(Duration::from_millis(200)))
        .expect("timeout");
    let profile = write_profile(
        tmp.path(),
        &Setup {
            trigger: format!("{{ udp: \"{}\" }}", sink.local_addr().expect("addr")),
            // A watched folder that waits for the test's frames however slow Chromium starts.
            ..Setup::new(
                model,
                format!(
                    "  - {{ id: down, side: centre, source: {{ watch: {{ dir: \"{}\", stop_after_idle_s: 600 }} }} }}",
                    frames.display()
                ),
                out.clone(),
            )
        },
    );
    // Enough devices for every deploy decision of the survey.
    let text = std::fs::read_to_string(&profile).expect("profile");
    std::fs::write(&profile, text.replace("inventory: 5", "inventory: 50")).expect("profile");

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
    let addr: SocketAddr = loop {
        let line = rx
            .recv_timeout(Duration::from_secs(60))
            .expect("rgs run prints the console's address");
        if let Some(rest) = line.split("live console http://").nth(1) {
            break rest
                .split('/')
                .next()
                .and_then(|a| a.parse().ok())
                .expect("address");
        }
    };
    assert!(addr.ip().is_loopback());

    let mut page = Chromium::launch(chromium, 1280, 2500);
    page.navigate(&format!("http://{addr}/#token={TOKEN}"));
    page.wait_for(
        "document.readyState === 'complete' && !!window.rgsConsole",
        Duration::from_secs(30),
    );
    let seq = "window.rgsConsole.view && window.rgsConsole.view.decision ? window.rgsConsole.view.decision.seq : -1";
    let mut decisions = Vec::new();
    let mut shown_frames = Vec::new();
    // Feeds frame i and waits for the page to show its record, and its overlay.
    let mut step = |page: &mut Chromium, i: usize| {
        feed(&made, &frames, i);
        page.wait_for(&format!("({seq}) === {i}"), Duration::from_secs(60));
        decisions.push(page.eval("document.getElementById('decision').textContent"));
        let shown = page.wait_for(
            &format!("(() => {{ const img = document.querySelector('#cam-down img'); return img && img.complete && img.naturalWidth > 0 && Number(img.dataset.seq) === {i} ? img.naturalWidth : 0; }})()"),
            Duration::from_secs(30),
        );
        shown_frames.push((i, shown));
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

    // What the page showed followed the records: both decisions, every frame's overlay.
    let texts: Vec<&str> = decisions.iter().filter_map(Value::as_str).collect();
    assert!(texts.iter().any(|t| t.starts_with("DEPLOY")), "{texts:?}");
    assert!(
        texts.iter().any(|t| t.starts_with("NO DEPLOY")),
        "{texts:?}"
    );
    assert!(
        texts.iter().any(|t| t.contains("HELD")),
        "a held deploy says so: {texts:?}"
    );
    assert_eq!(shown_frames.len(), 18);
    let png = image::open(&shot).expect("screenshot decodes");
    assert!(png.width() >= 1000 && png.height() >= 1000);
    if std::env::var_os("RGS_UPDATE_DOCS").is_some_and(|v| v == "1") {
        std::fs::copy(&shot, repo_root().join("docs").join("console.png")).expect("docs");
    }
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
    let addr: SocketAddr = loop {
        let line = rx
            .recv_timeout(Duration::from_secs(60))
            .expect("rgs run prints the console's address");
        if let Some(rest) = line.split("live console http://").nth(1) {
            break rest
                .split('/')
                .next()
                .and_then(|a| a.parse().ok())
                .expect("address");
        }
    };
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
