//! The console's server on a real socket, with a real decision log behind the controls: the
//! token, pause/resume written to the log, a stalled client dropped while the loop goes on
//! and a reading client still gets every update, `/metrics` and `/healthz`.

use rgs_console::{Console, ConsoleConfig, ControlOutcome, Controls, Published};
use rgs_log::*;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const TOKEN: &str = "console-test-token-42";

/// The run's side, as `rgs run` has it: a real log and the pause in force.
struct LogControls(Mutex<(DecisionLog, Option<ControlRecord>)>);

impl Controls for LogControls {
    fn control(&self, action: ControlAction, client: &str) -> Result<ControlOutcome, LogError> {
        let mut g = self
            .0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if (action == ControlAction::Pause) == g.1.is_some() {
            return Ok(ControlOutcome::Unchanged(g.1.clone()));
        }
        let rec = g.0.append_control(action, client, 1)?;
        g.1 = (action == ControlAction::Pause).then(|| rec.clone());
        Ok(ControlOutcome::Applied(rec))
    }
}

fn record(seq: u64, reason: &str) -> DecisionRecord {
    DecisionRecord {
        format: LOG_FORMAT,
        seq,
        written_at_ms: 1_700_000_000_000 + seq,
        timestamp_ms: None,
        gps: Some(Gps {
            lat: -17.48 + seq as f64 * 1e-5,
            lon: -149.83,
        }),
        gps_fix: None,
        frames: vec![FrameRef {
            camera: "down".into(),
            source: format!("f{seq}.jpg"),
            timestamp_ms: None,
            capture_basis: None,
        }],
        missing_cameras: vec![],
        dropped_before: 0,
        analysis: None,
        patch_classes: Default::default(),
        coverage: Some(0.25),
        decision: PolicyDecision {
            policy: "primary".into(),
            deploy: seq % 2 == 1,
            score: 0.5,
            reason: reason.into(),
            per_side: vec![],
            coverage: None,
            fail_safe: seq.is_multiple_of(5),
            cause: (seq.is_multiple_of(5))
                .then(|| "policy `primary`: ran out of fuel (budget 10 units per frame)".into()),
            latency_us: 3,
            log: vec![PolicyLogLine {
                level: PolicyLogLevel::Warn,
                message: format!("set {seq}: glare on the port camera"),
            }],
            log_dropped: 2,
        },
        shadow: vec![],
        actuation: vec![Actuation {
            dispenser: "boat".into(),
            triggered: seq % 2 == 1,
            outcome: "deployed".into(),
            inventory_left: 10,
            ack_ms: None,
            ack_missing: false,
            ..Default::default()
        }],
        fail_safe_cause: None,
        provider: Some("cpu".into()),
        hashes: Hashes::default(),
        runtime: None,
        latency_ms: StageLatency {
            inference: 12.0,
            total: 20.0,
            ..StageLatency::default()
        },
        late_by_ms: None,
        depth: None,
        budget_ms: None,
        motion: None,
        gps_clock_offset_ms: None,
    }
}

fn start(dir: &std::path::Path, stall: Duration) -> (Console, Arc<LogControls>) {
    let (log, _) = DecisionLog::open(&dir.join("decisions.jsonl"), false).expect("log");
    let controls = Arc::new(LogControls(Mutex::new((log, None))));
    let mut cfg = ConsoleConfig::new("127.0.0.1:0".parse().expect("addr"), TOKEN.into());
    cfg.cameras = vec!["down".into()];
    cfg.stall_timeout = stall;
    let console = Console::start(cfg, controls.clone()).expect("console starts");
    (console, controls)
}

fn http(
    addr: SocketAddr,
    method: &str,
    path: &str,
    auth: Option<&str>,
    body: &str,
) -> (u16, String) {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(10)))
        .expect("timeout");
    let auth = auth
        .map(|t| format!("Authorization: Bearer {t}\r\n"))
        .unwrap_or_default();
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n{auth}Content-Length: {}\r\n\r\n{body}",
        body.len()
    )
    .expect("write");
    let mut out = String::new();
    let _ = s.read_to_string(&mut out);
    let code = out
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    (
        code,
        out.split_once("\r\n\r\n")
            .map(|(_, b)| b.to_string())
            .unwrap_or_default(),
    )
}

#[test]
fn controls_need_the_token_and_are_written_to_the_log() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (console, _controls) = start(tmp.path(), Duration::from_secs(5));
    let addr = console.local_addr();
    console.publish(&record(0, "first"), Published::default());
    let pause = r#"{"action":"pause","client":"tablet"}"#;
    assert_eq!(http(addr, "POST", "/api/control", None, pause).0, 401);
    assert_eq!(
        http(
            addr,
            "POST",
            "/api/control",
            Some("console-test-token-43"),
            pause
        )
        .0,
        401
    );
    assert_eq!(
        http(
            addr,
            "POST",
            "/api/control",
            Some(TOKEN),
            r#"{"action":"stop"}"#
        )
        .0,
        400
    );
    let (code, body) = http(addr, "POST", "/api/control", Some(TOKEN), pause);
    assert_eq!(code, 200, "{body}");
    assert!(body.contains("\"from_seq\":0"), "{body}");
    let (code, body) = http(addr, "POST", "/api/control", Some(TOKEN), pause);
    assert_eq!(code, 409, "{body}");
    assert!(body.contains("already paused"), "{body}");
    let (_, state) = http(addr, "GET", "/api/state", None, "");
    assert!(state.contains("\"paused\":{"), "{state}");
    assert!(
        state.contains(
            r#""log":["warn: set 0: glare on the port camera","(2 more lines dropped)"]"#
        ),
        "the policy's own log lines are on the console: {state}"
    );
    let (code, _) = http(
        addr,
        "POST",
        "/api/control",
        Some(TOKEN),
        r#"{"action":"resume"}"#,
    );
    assert_eq!(code, 200);
    let (_, metrics) = http(addr, "GET", "/metrics", None, "");
    assert!(
        metrics.contains("rgs_console_controls_refused_total 2"),
        "{metrics}"
    );
    assert!(
        metrics.contains("rgs_fail_safe_total{cause=\"plugin-fuel\"} 1"),
        "{metrics}"
    );
    assert!(metrics.contains("rgs_actuation_paused 0"), "{metrics}");
    drop(console);
    let log = read_log(&tmp.path().join("decisions.jsonl")).expect("log");
    assert_eq!(log.controls.len(), 2);
    assert!(
        log.controls[0].client.ends_with(" tablet"),
        "{:?}",
        log.controls[0]
    );
    assert_eq!(log.controls[1].control, ControlAction::Resume);
    let resumed = DecisionLog::open(&tmp.path().join("decisions.jsonl"), true)
        .expect("reopen")
        .1
        .expect("resumed");
    assert_eq!(resumed.paused, None, "the last control was a resume");
}

#[test]
fn a_client_that_stops_reading_is_dropped_and_the_others_get_every_update() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (console, _controls) = start(tmp.path(), Duration::from_millis(300));
    let addr = console.local_addr();
    // A page that never reads.
    let mut stalled = TcpStream::connect(addr).expect("connect");
    write!(
        stalled,
        "GET /api/events HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"
    )
    .expect("request");
    // A page that reads everything.
    let mut reading = TcpStream::connect(addr).expect("connect");
    reading
        .set_read_timeout(Some(Duration::from_secs(20)))
        .expect("timeout");
    write!(
        reading,
        "GET /api/events HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"
    )
    .expect("request");
    let reader = std::thread::spawn(move || {
        let mut last = None;
        for line in BufReader::new(reading).lines() {
            let Ok(line) = line else { break };
            if let Some(data) = line.strip_prefix("data:") {
                let v: serde_json::Value = serde_json::from_str(data).expect("json");
                last = v["view"]["decision"]["seq"].as_u64();
                if last == Some(399) {
                    break;
                }
            }
        }
        last
    });
    std::thread::sleep(Duration::from_millis(200));
    // Big updates fill the stalled socket's buffers fast; the loop never waits for it.
    let reason = "r".repeat(64 * 1024);
    let mut slowest = Duration::ZERO;
    for seq in 0..400 {
        let t = Instant::now();
        console.publish(&record(seq, &reason), Published::default());
        slowest = slowest.max(t.elapsed());
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(
        reader.join().expect("reader"),
        Some(399),
        "the reading page got the last update"
    );
    let dropped = |m: &str| -> u64 {
        m.lines()
            .find_map(|l| l.strip_prefix("rgs_console_clients_dropped_total "))
            .and_then(|v| v.trim().parse().ok())
            .unwrap_or(0)
    };
    let t = Instant::now();
    let metrics = loop {
        let (_, m) = http(addr, "GET", "/metrics", None, "");
        if dropped(&m) >= 1 || t.elapsed() > Duration::from_secs(10) {
            break m;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(
        dropped(&metrics) >= 1,
        "the stalled page was dropped:\n{metrics}"
    );
    eprintln!("slowest publish with a stalled client: {slowest:?}");
    let (_, health) = http(addr, "GET", "/healthz", None, "");
    assert!(health.contains("\"frame_sets\":400"), "{health}");
    drop(stalled.flush());
}

/// A raw request with the Host header given (`None`: no Host line), HTTP/1.1 or 1.0.
fn with_host(addr: SocketAddr, version: &str, method: &str, path: &str, host: Option<&str>) -> u16 {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(10)))
        .expect("timeout");
    let host = host.map(|h| format!("Host: {h}\r\n")).unwrap_or_default();
    let body = r#"{"action":"pause"}"#;
    write!(
        s,
        "{method} {path} {version}\r\n{host}Connection: close\r\nAuthorization: Bearer {TOKEN}\r\nContent-Length: {}\r\n\r\n{}",
        if method == "POST" { body.len() } else { 0 },
        if method == "POST" { body } else { "" }
    )
    .expect("write");
    // The status line is enough (the event stream never ends).
    let mut line = String::new();
    let _ = BufReader::new(s).read_line(&mut line);
    line.split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0)
}

#[test]
fn every_route_answers_only_the_hosts_it_knows() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (log, _) = DecisionLog::open(&tmp.path().join("decisions.jsonl"), false).expect("log");
    let controls = Arc::new(LogControls(Mutex::new((log, None))));
    let mut cfg = ConsoleConfig::new("127.0.0.1:0".parse().expect("addr"), TOKEN.into());
    cfg.cameras = vec!["down".into()];
    cfg.hosts = vec!["boat.local".into()];
    let console = Console::start(cfg, controls).expect("console starts");
    let addr = console.local_addr();
    let port = addr.port();
    console.publish(&record(0, "first"), Published::default());
    let routes = [
        ("GET", "/"),
        ("GET", "/app.js"),
        ("GET", "/style.css"),
        ("GET", "/api/state"),
        ("GET", "/api/events"),
        ("GET", "/api/frame/down"),
        ("POST", "/api/control"),
        ("GET", "/metrics"),
        ("GET", "/healthz"),
        ("GET", "/no-such-route"),
    ];
    let foreign = [
        Some("evil.example".to_string()),
        Some(format!("evil.example:{port}")),
        Some(format!("localhost.evil.example:{port}")),
        Some(format!("127.0.0.2:{port}")),
        Some(format!("boat.local.evil.example:{port}")),
        Some(String::new()),
        None,
    ];
    let known = [
        addr.to_string(),
        "127.0.0.1".to_string(),
        format!("localhost:{port}"),
        "localhost".to_string(),
        format!("[::1]:{port}"),
        format!("BOAT.local:{port}"),
    ];
    let mut refused = 0;
    for (method, path) in routes {
        for host in &foreign {
            let code = with_host(addr, "HTTP/1.1", method, path, host.as_deref());
            assert_eq!(code, 421, "{method} {path} with Host {host:?}");
            refused += 1;
        }
        // A request in absolute form is judged by its authority.
        let code = with_host(
            addr,
            "HTTP/1.1",
            method,
            &format!("http://evil.example:{port}{path}"),
            Some(&addr.to_string()),
        );
        assert_eq!(code, 421, "{method} absolute-form {path}");
        refused += 1;
        for host in &known {
            let code = with_host(addr, "HTTP/1.1", method, path, Some(host));
            assert!(
                code != 421 && code != 0,
                "{method} {path} with Host {host}: {code}"
            );
        }
    }
    // What each route answers a known host, for the record.
    let host = format!("boat.local:{port}");
    assert_eq!(
        with_host(addr, "HTTP/1.1", "GET", "/api/state", Some(&host)),
        200
    );
    assert_eq!(
        with_host(addr, "HTTP/1.1", "GET", "/no-such-route", Some(&host)),
        404
    );
    // An HTTP/1.0 client without a Host is no browser: answered.
    assert_eq!(with_host(addr, "HTTP/1.0", "GET", "/healthz", None), 200);
    let (_, metrics) = http(addr, "GET", "/metrics", None, "");
    assert!(
        metrics.contains(&format!("rgs_console_hosts_refused_total {refused}")),
        "{metrics}"
    );
}

#[test]
fn a_bad_host_name_is_refused_at_start() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (log, _) = DecisionLog::open(&tmp.path().join("decisions.jsonl"), false).expect("log");
    let controls = Arc::new(LogControls(Mutex::new((log, None))));
    let mut cfg = ConsoleConfig::new("127.0.0.1:0".parse().expect("addr"), TOKEN.into());
    cfg.hosts = vec!["boat local".into()];
    let err = Console::start(cfg, controls).expect_err("refused");
    assert!(err.to_string().contains("`boat local`"), "{err}");
}
