//! The decision log survives a cut write, and triggers reach loopback UDP/TCP endpoints.

use rgs_dispense::dispenser::{Dispenser, Outcome, TrackPoint};
use rgs_dispense::sink::{Sink, Trigger};
use rgs_log::*;
use std::io::{BufRead, Read, Write};

fn record(seq: u64) -> DecisionRecord {
    DecisionRecord {
        format: LOG_FORMAT,
        seq,
        written_at_ms: 1_700_000_000_000 + seq,
        timestamp_ms: Some(1_700_000_000_000 + seq as i64 * 200),
        gps: Some(Gps {
            lat: -17.48 - seq as f64 * 1e-5,
            lon: -149.83,
        }),
        gps_fix: None,
        frames: vec![FrameRef {
            camera: "down".into(),
            source: format!("frames/{seq:04}.jpg"),
            timestamp_ms: None,
            capture_basis: None,
        }],
        missing_cameras: vec![],
        dropped_before: 0,
        analysis: Some(Analysis {
            level: Level::Patch,
            classes: vec!["no_deploy".into(), "coral".into(), "deploy".into()],
            cameras: vec![CameraAnalysis {
                id: "down".into(),
                side: Side::Centre,
                rows: 1,
                cols: 2,
                probs: vec![0.1, 0.7, 0.2, 0.123_456_79, 0.3, 0.576_543_2],
            }],
        }),
        patch_classes: Default::default(),
        coverage: Some(0.5),
        decision: PolicyDecision {
            policy: "primary".into(),
            deploy: seq.is_multiple_of(2),
            score: 0.5,
            reason: "test".into(),
            per_side: vec![],
            coverage: None,
            fail_safe: false,
            cause: None,
            latency_us: 3,
            log: Vec::new(),
            log_dropped: 0,
        },
        shadow: vec![],
        actuation: vec![],
        fail_safe_cause: None,
        provider: Some("cpu".into()),
        hashes: Hashes::default(),
        runtime: None,
        latency_ms: StageLatency::default(),
        late_by_ms: None,
        depth: None,
        budget_ms: None,
        motion: None,
        gps_clock_offset_ms: None,
    }
}

#[test]
fn torn_last_line_is_dropped_on_resume_and_seq_continues() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("out").join("decisions.jsonl");
    let (mut log, resumed) = DecisionLog::open(&path, false).expect("open new");
    assert!(resumed.is_none());
    for s in 0..3 {
        log.append(&record(s)).expect("append");
    }
    drop(log);
    // A write cut in the middle (power cut): half a line, no newline.
    let full = serde_json::to_string(&record(3)).expect("json");
    std::fs::OpenOptions::new()
        .append(true)
        .open(&path)
        .and_then(|mut f| f.write_all(&full.as_bytes()[..full.len() / 2]))
        .expect("tear");
    let c = read_log(&path).expect("reads");
    assert_eq!(c.records.len(), 3);
    assert!(c.torn_tail_bytes > 0);

    // Without --resume, an existing log is refused.
    let err = DecisionLog::open(&path, false).expect_err("exists");
    assert!(err.to_string().contains("--resume"), "{err}");

    let (mut log, resumed) = DecisionLog::open(&path, true).expect("resume");
    let resumed = resumed.expect("resumed");
    assert_eq!(resumed.records, 3);
    assert_eq!(resumed.dropped_torn_bytes, (full.len() / 2) as u64);
    assert_eq!(log.next_seq(), 3);
    log.append(&record(3)).expect("append");
    let c = read_log(&path).expect("reads");
    assert_eq!(c.torn_tail_bytes, 0);
    assert_eq!(
        c.records.iter().map(|r| r.seq).collect::<Vec<_>>(),
        vec![0, 1, 2, 3]
    );
    // Probabilities come back bit for bit (replay depends on it).
    assert_eq!(c.records[3], record(3));
}

#[test]
fn a_corrupt_line_in_the_middle_is_an_error_naming_the_line() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("decisions.jsonl");
    let mut text = serde_json::to_string(&record(0)).expect("json");
    text.push_str("\n{\"format\":1,\"seq\":\n");
    text.push_str(&serde_json::to_string(&record(2)).expect("json"));
    text.push('\n');
    std::fs::write(&path, text).expect("write");
    let err = read_log(&path).expect_err("corrupt");
    assert!(err.to_string().contains("decisions.jsonl:2"), "{err}");
}

#[test]
fn record_schema_is_committed_and_current() {
    let committed = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../schemas/decision-log.schema.json");
    let generated = record_schema_text();
    if std::env::var_os("RGS_BLESS").is_some_and(|v| v == "1") {
        std::fs::write(&committed, &generated).expect("write");
    }
    let on_disk =
        std::fs::read_to_string(&committed).expect("schemas/decision-log.schema.json exists");
    assert!(
        on_disk == generated,
        "schemas/decision-log.schema.json is stale: re-bless with RGS_BLESS=1"
    );
}

fn trigger(seq: u64) -> Trigger {
    Trigger {
        kind: "drop",
        seq,
        dispenser: "port".into(),
        time_ms: 1000 * seq as i64,
        lat: Some(-17.48),
        lon: Some(-149.83),
        inventory_left: 7,
        due_ms: None,
    }
}

#[test]
fn triggers_reach_a_loopback_udp_endpoint() {
    let rx = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    rx.set_read_timeout(Some(std::time::Duration::from_secs(5)))
        .expect("timeout");
    let addr = rx.local_addr().expect("addr").to_string();
    let mut sink = Sink::udp(&addr).expect("sink");
    sink.send(&trigger(4)).expect("send");
    let mut buf = [0u8; 512];
    let n = rx.recv(&mut buf).expect("receive");
    let v: serde_json::Value = serde_json::from_slice(&buf[..n]).expect("JSON line");
    assert_eq!(v["type"], "drop");
    assert_eq!(v["seq"], 4);
    assert_eq!(v["dispenser"], "port");
    assert!(buf[..n].ends_with(b"\n"));
}

#[test]
fn triggers_reach_a_loopback_tcp_endpoint_and_reconnect() {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("addr").to_string();
    let server = std::thread::spawn(move || {
        let mut lines = Vec::new();
        // First connection: read one line, then hang up.
        let (s, _) = listener.accept().expect("accept");
        let mut r = std::io::BufReader::new(s);
        let mut l = String::new();
        r.read_line(&mut l).expect("line");
        lines.push(l);
        drop(r);
        // Second connection (the sink reconnects): read the rest.
        let (mut s, _) = listener.accept().expect("accept again");
        s.set_read_timeout(Some(std::time::Duration::from_secs(5)))
            .expect("timeout");
        let mut rest = String::new();
        let _ = s.read_to_string(&mut rest);
        lines.extend(rest.lines().map(|l| format!("{l}\n")));
        lines
    });
    let mut sink = Sink::tcp(&addr).expect("sink");
    sink.send(&trigger(1)).expect("first");
    std::thread::sleep(std::time::Duration::from_millis(200));
    // The peer closed: the first write after that may still "succeed" into the kernel
    // buffer; keep sending until the sink has reconnected (bounded).
    for seq in 2..6 {
        sink.send(&trigger(seq)).expect("send");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    drop(sink);
    let lines = server.join().expect("server");
    assert!(lines[0].contains("\"seq\":1"), "{lines:?}");
    assert!(
        lines.iter().any(|l| l.contains("\"seq\":5")),
        "reconnected and delivered: {lines:?}"
    );
}

#[test]
fn dispenser_spacing_and_inventory_over_a_track() {
    let mut d = Dispenser::new("boat", 2.0, 1.0, 3);
    let outcomes: Vec<Outcome> = (0..10)
        .map(|i| {
            d.consider(
                true,
                TrackPoint {
                    gps: None,
                    time_ms: i * 500,
                },
            )
        })
        .collect();
    // 1 m/s, 2 m spacing, frames every 0.5 s: a drop every 4th frame until empty.
    use Outcome::*;
    assert_eq!(
        outcomes,
        vec![
            Deployed, TooClose, TooClose, TooClose, Deployed, TooClose, TooClose, TooClose,
            Deployed, Empty
        ]
    );
}

#[test]
fn crew_controls_are_lines_of_the_log_and_a_resumed_log_stays_paused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("decisions.jsonl");
    let (mut log, _) = DecisionLog::open(&path, false).expect("open");
    log.append(&record(0)).expect("append");
    let pause = log
        .append_control(ControlAction::Pause, "127.0.0.1:5000 tablet", 7)
        .expect("pause");
    assert_eq!(pause.from_seq, 1, "applies from the next frame set");
    log.append(&record(1)).expect("append");
    drop(log);
    let c = read_log(&path).expect("reads");
    assert_eq!(c.records.len(), 2);
    assert_eq!(c.controls, vec![pause.clone()]);
    // Readers of frame-set records skip the control line; `next_line` gives it.
    let seqs: Vec<u64> = LogReader::open(&path)
        .expect("open")
        .map(|r| r.expect("record").seq)
        .collect();
    assert_eq!(seqs, vec![0, 1]);
    let mut reader = LogReader::open(&path).expect("open");
    let kinds: Vec<bool> = std::iter::from_fn(|| reader.next_line())
        .map(|l| matches!(l.expect("line"), LogLine::Control(_)))
        .collect();
    assert_eq!(kinds, vec![false, true, false]);
    // A log whose last control is a pause is resumed paused; a new run without --resume is
    // refused even when the log holds only a control.
    let (mut log, resumed) = DecisionLog::open(&path, true).expect("resume");
    assert_eq!(resumed.expect("resumed").paused, Some(pause));
    log.append_control(ControlAction::Resume, "127.0.0.1:5000 tablet", 8)
        .expect("resume");
    drop(log);
    let (_, resumed) = DecisionLog::open(&path, true).expect("resume");
    assert_eq!(resumed.expect("resumed").paused, None);
    let only = dir.path().join("only-control.jsonl");
    let (mut log, _) = DecisionLog::open(&only, false).expect("open");
    log.append_control(ControlAction::Pause, "x", 1)
        .expect("pause");
    drop(log);
    assert!(matches!(
        DecisionLog::open(&only, false),
        Err(LogError::Exists { .. })
    ));
    // A damaged control line is named by its line and says what is wrong with it.
    let text = std::fs::read_to_string(&path).expect("read");
    std::fs::write(
        &path,
        text.replacen("\"control\":\"pause\"", "\"control\":\"stop\"", 1),
    )
    .expect("write");
    let err = read_log(&path).expect_err("corrupt");
    let msg = err.to_string();
    assert!(
        msg.contains("decisions.jsonl:2") && msg.contains("stop"),
        "{msg}"
    );
}

#[test]
fn a_seq_that_repeats_or_goes_backwards_is_refused_by_every_reader_naming_the_line() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (seqs, how, bad_line) in [
        (vec![0, 1, 2, 2, 3], "repeats", 4),
        (vec![5, 5, 6, 7, 6, 8], "repeats", 2),
        (vec![0, 1, 3, 2], "goes backwards", 4),
    ] {
        let path = dir.path().join(format!("log-{how}-{bad_line}.jsonl"));
        let mut text = String::new();
        for s in &seqs {
            text.push_str(&serde_json::to_string(&record(*s)).expect("json"));
            text.push('\n');
        }
        std::fs::write(&path, text).expect("write");
        let name = path.file_name().and_then(|n| n.to_str()).expect("name");
        let expect = format!("{name}:{bad_line}: seq");
        for err in [
            read_log(&path).expect_err("read_log refuses"),
            LogReader::open(&path)
                .expect("open")
                .find_map(Result::err)
                .expect("the streaming reader refuses"),
            DecisionLog::open(&path, true).expect_err("resume refuses"),
        ] {
            let msg = err.to_string();
            assert!(matches!(err, LogError::Sequence { .. }), "{msg}");
            assert!(
                msg.contains(&expect) && msg.contains(how),
                "{seqs:?}: {msg}"
            );
        }
    }
    // A gap is not a repeat: seq only has to increase.
    let path = dir.path().join("gap.jsonl");
    let text: String = [0, 2]
        .iter()
        .map(|s| serde_json::to_string(&record(*s)).expect("json") + "\n")
        .collect();
    std::fs::write(&path, text).expect("write");
    assert_eq!(read_log(&path).expect("a gap reads").records.len(), 2);
}

fn scheduled(seq: u64, due_ms: i64) -> DecisionRecord {
    let mut r = record(seq);
    r.actuation = vec![Actuation {
        dispenser: "boat".into(),
        outcome: SCHEDULED_OUTCOME.into(),
        inventory_left: 9,
        schedule: Some(Schedule {
            due_ms,
            capture_ms: due_ms - 1300,
            basis: TimeBasis::Capture,
            speed_mps: 1.0,
            speed_source: SpeedSource::Profile,
            landing: r.gps,
            late_by_ms: None,
        }),
        ..Actuation::default()
    }];
    r
}

fn trigger_line(seq: u64, event: TriggerEvent, due_ms: i64) -> TriggerRecord {
    TriggerRecord {
        format: LOG_FORMAT,
        trigger: event,
        seq,
        dispenser: "boat".into(),
        due_ms,
        at_ms: due_ms + 1,
        ack_ms: None,
        ack_missing: false,
        reason: (event != TriggerEvent::Sent).then(|| "stopped".to_string()),
    }
}

#[test]
fn trigger_lines_fold_into_their_records_for_every_reader_and_unsent_ones_are_found() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("decisions.jsonl");
    let (mut log, _) = DecisionLog::open(&path, false).expect("open");
    log.append(&scheduled(0, 5_000)).expect("append");
    log.append(&record(1)).expect("append");
    log.append(&scheduled(2, 6_000)).expect("append");
    log.append_trigger(&trigger_line(0, TriggerEvent::Sent, 5_000))
        .expect("trigger");
    log.append(&scheduled(3, 7_000)).expect("append");
    log.append_trigger(&trigger_line(2, TriggerEvent::Cancelled, 6_000))
        .expect("trigger");
    log.append(&scheduled(4, 8_000)).expect("append");
    drop(log);

    let c = read_log(&path).expect("reads");
    assert_eq!(c.triggers.len(), 2);
    let outcomes = |recs: &[DecisionRecord]| -> Vec<String> {
        recs.iter()
            .map(|r| {
                r.actuation
                    .first()
                    .map_or("-".into(), |a| a.outcome.clone())
            })
            .collect()
    };
    let expected = ["deployed", "-", "cancelled", "scheduled", "scheduled"];
    assert_eq!(outcomes(&c.records), expected);
    assert!(c.records[0].actuation[0].triggered);
    assert_eq!(c.records[0].actuation[0].sent_ms, Some(5_001));
    assert_eq!(c.records[2].actuation[0].reason.as_deref(), Some("stopped"));
    // The streaming reader gives the same records in the same order.
    let streamed: Vec<DecisionRecord> = LogReader::open(&path)
        .expect("open")
        .collect::<Result<_, _>>()
        .expect("reads");
    assert_eq!(streamed, c.records);
    // A resumed run finds the two never sent.
    let (_, resumed) = DecisionLog::open(&path, true).expect("resume");
    let unsent = resumed.expect("resumed").unsent;
    assert_eq!(
        unsent,
        vec![
            (3, "boat".to_string(), 7_000),
            (4, "boat".to_string(), 8_000)
        ]
    );
}
