//! Timed drops through the binary: a dispenser 1.5 m aft of the camera at 1 m/s with a
//! 200 ms lead gets each trigger 1300 ms after the frame's capture time, on a real UDP
//! socket; a decision ready after that moment is late and sends nothing; a SIGTERM cancels
//! the triggers still queued (logged, never sent); after a kill -9, `--resume` cancels the
//! one the cut run left queued and never sends it.

use crate::common::fixtures::{
    LiveRun, Setup, live_frames, make_model, one_camera, run_py, write_profile,
};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const ALONG_M: f64 = 1.5;
const LEAD_MS: i64 = 200;
/// capture + along / speed - lead, at the profile's 1 m/s.
const DUE_AFTER_MS: i64 = 1500 - LEAD_MS;

fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .expect("clock")
        .as_millis() as i64
}

/// Writes `times[i]` (ms since the epoch, UTC) as frame i's EXIF capture time (with its
/// milliseconds), in one Python call.
fn stamp(frames: &[PathBuf], times: &[i64]) {
    let script = r#"
import sys, datetime
from PIL import Image
args = sys.argv[1:]
for path, ms in zip(args[0::2], args[1::2]):
    t = datetime.datetime.fromtimestamp(int(ms) / 1000, datetime.timezone.utc)
    im = Image.open(path)
    exif = im.getexif()
    ifd = exif.get_ifd(0x8769)
    ifd[0x9003] = t.strftime("%Y:%m:%d %H:%M:%S")
    ifd[0x9291] = "%03d" % (int(ms) % 1000)
    im.load()
    im.save(path, quality=95, exif=exif)
"#;
    let mut args: Vec<String> = vec!["-c".into(), script.into()];
    for (f, t) in frames.iter().zip(times) {
        args.push(f.display().to_string());
        args.push(t.to_string());
    }
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    run_py(&refs);
}

/// Receives datagrams on a thread of its own, each with its arrival time.
struct Receiver {
    got: std::sync::Arc<std::sync::Mutex<Vec<(i64, serde_json::Value)>>>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Receiver {
    fn start(sock: &UdpSocket) -> Receiver {
        let sock = sock.try_clone().expect("socket");
        sock.set_read_timeout(Some(Duration::from_millis(20)))
            .expect("timeout");
        let got = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (g, s) = (got.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            let mut buf = [0u8; 2048];
            while !s.load(std::sync::atomic::Ordering::Relaxed) {
                if let Ok(n) = sock.recv(&mut buf) {
                    let v = serde_json::from_slice(&buf[..n]).expect("a JSON trigger");
                    g.lock().expect("got").push((now_ms(), v));
                }
            }
        });
        Receiver {
            got,
            stop,
            thread: Some(thread),
        }
    }

    /// What came, after waiting `wait` more.
    fn stop(mut self, wait: Duration) -> Vec<(i64, serde_json::Value)> {
        std::thread::sleep(wait);
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.join().expect("receiver");
        }
        self.got.lock().expect("got").clone()
    }
}

/// Copies `src` into the watched folder, at wall time `at_ms` when it is ahead.
fn drop_in(src: &Path, frames: &Path, at_ms: i64) {
    let wait = at_ms - now_ms();
    if wait > 0 {
        std::thread::sleep(Duration::from_millis(wait as u64));
    }
    std::fs::copy(src, frames.join(src.file_name().expect("name"))).expect("copy");
}

fn wait_records(log: &Path, n: usize) -> Vec<rgs_log::DecisionRecord> {
    let t = Instant::now();
    loop {
        let recs = rgs_log::read_log(log)
            .map(|c| c.records)
            .unwrap_or_default();
        if recs.len() >= n {
            return recs;
        }
        assert!(t.elapsed() < Duration::from_secs(60), "no record {n}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn profile(dir: &Path, frames: &Path, out: &Path, port: u16) -> PathBuf {
    let model = make_model(dir, "tiny");
    let mut setup = Setup::new(model, one_camera(frames), out.to_path_buf());
    setup.trigger = format!("{{ udp: \"127.0.0.1:{port}\" }}");
    let p = write_profile(dir, &setup);
    let text = std::fs::read_to_string(&p)
        .expect("profile")
        .replace("min_spacing_m: 1.0", "min_spacing_m: 0.01")
        .replace("inventory: 5", "inventory: 100")
        .replace(
            "  when_empty: continue-survey\n",
            &format!(
                "  when_empty: continue-survey\n  offset_m: {{ along: {ALONG_M}, across: 0.4 }}\n  lead_ms: {LEAD_MS}\n"
            ),
        );
    std::fs::write(&p, text).expect("profile");
    p
}

/// The deploying frames of [`live_frames`] (frame i deploys unless i % 3 == 0).
fn deploys(i: usize) -> bool {
    !i.is_multiple_of(3)
}

#[test]
fn triggers_go_out_when_the_dispenser_is_over_the_spot_and_queued_ones_are_cancelled() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (made, frames) = live_frames(tmp.path(), 12);
    let out = tmp.path().join("out");
    let sock = UdpSocket::bind("127.0.0.1:0").expect("udp");
    let port = sock.local_addr().expect("addr").port();
    let profile = profile(tmp.path(), &frames, &out, port);
    let log = out.join("decisions.jsonl");

    // 1. On time and late. Frame 1 (deploys) was captured 5 s ago: its moment has passed.
    let run = LiveRun::start(&profile, &frames, &log);
    let receiver = Receiver::start(&sock);
    stamp(&made[1..2], &[now_ms() - 5_000]);
    drop_in(&made[1], &frames, 0);
    let first = wait_records(&log, 1);
    let late = &first[0].actuation[0];
    assert_eq!(late.outcome, "late", "{late:?}");
    let s = late
        .schedule
        .as_ref()
        .expect("a late drop keeps its schedule");
    assert!(s.late_by_ms.is_some_and(|l| l > 3_000.0), "{s:?}");
    // Frames 2..=6 captured 900 ms apart from 1.5 s ahead, each dropped in at its time.
    let t0 = now_ms() + 1_500;
    let times: Vec<i64> = (0..5).map(|k| t0 + k * 900).collect();
    stamp(&made[2..7], &times);
    for (k, f) in made[2..7].iter().enumerate() {
        drop_in(f, &frames, times[k]);
    }
    wait_records(&log, 6);
    let got = receiver.stop(Duration::from_millis(2_000));
    let (status, stderr) = run.stop();
    assert!(status.success(), "{stderr}");

    let contents = rgs_log::read_log(&log).expect("log");
    let recs = &contents.records;
    assert_eq!(recs.len(), 6);
    let expected: Vec<u64> = (2..7)
        .filter(|i| deploys(*i))
        .map(|i| i as u64 - 1)
        .collect();
    let seqs: Vec<u64> = got
        .iter()
        .map(|(_, v)| v["seq"].as_u64().expect("seq"))
        .collect();
    assert_eq!(
        seqs, expected,
        "one trigger per deploying set, none for the late one"
    );
    let mut offsets = Vec::new();
    for (arrived, v) in &got {
        let seq = v["seq"].as_u64().expect("seq") as usize;
        let rec = &recs[seq];
        let a = &rec.actuation[0];
        let s = a.schedule.as_ref().expect("schedule");
        let capture = times[seq - 1];
        assert_eq!(
            rec.timestamp_ms,
            Some(capture),
            "the EXIF time is the set's"
        );
        assert_eq!(s.capture_ms, capture);
        assert_eq!(s.basis, rgs_log::TimeBasis::Capture, "{s:?}");
        assert_eq!(s.speed_source, rgs_log::SpeedSource::Profile);
        assert_eq!(s.due_ms, capture + DUE_AFTER_MS, "{s:?}");
        assert_eq!(
            v["due_ms"].as_i64(),
            Some(s.due_ms),
            "the trigger carries its time"
        );
        assert_eq!(
            a.outcome, "deployed",
            "folded in from its trigger line: {a:?}"
        );
        assert!(a.triggered);
        let sent = a.sent_ms.expect("sent_ms");
        assert!(sent >= s.due_ms, "sent at {sent}, due {}", s.due_ms);
        offsets.push(arrived - s.due_ms);
    }
    let worst = offsets
        .iter()
        .map(|o| o.abs())
        .max()
        .expect("some triggers");
    eprintln!("timed drops: trigger arrival - due time (ms): {offsets:?}");
    assert!(worst < 400, "triggers {offsets:?} ms off their moment");
    assert_eq!(
        contents
            .triggers
            .iter()
            .filter(|t| t.trigger == rgs_log::TriggerEvent::Sent)
            .count(),
        got.len(),
        "a `sent` trigger line per trigger"
    );

    // 2. A SIGTERM with a trigger queued: cancelled, logged, never sent.
    let out2 = tmp.path().join("out2");
    std::fs::remove_dir_all(&frames).expect("rm");
    std::fs::create_dir(&frames).expect("mkdir");
    let text = std::fs::read_to_string(&profile).expect("profile");
    let profile2 = tmp.path().join("profile2.yaml");
    std::fs::write(
        &profile2,
        text.replace(&out.display().to_string(), &out2.display().to_string())
            .replace(&format!("along: {ALONG_M}"), "along: 4.0"),
    )
    .expect("profile");
    let log2 = out2.join("decisions.jsonl");
    let run = LiveRun::start(&profile2, &frames, &log2);
    let receiver = Receiver::start(&sock);
    // Frame 7 deploys; due 3.8 s after its capture.
    stamp(&made[7..8], &[now_ms()]);
    drop_in(&made[7], &frames, 0);
    let recs = wait_records(&log2, 1);
    assert_eq!(
        recs[0].actuation[0].outcome, "scheduled",
        "{:?}",
        recs[0].actuation
    );
    let (status, stderr) = run.signal("TERM");
    assert!(
        status.success(),
        "a stop signal ends the run cleanly: {stderr}"
    );
    let got = receiver.stop(Duration::from_millis(4_500));
    assert!(got.is_empty(), "a cancelled trigger is never sent: {got:?}");
    let c = rgs_log::read_log(&log2).expect("log");
    assert_eq!(c.records[0].actuation[0].outcome, "cancelled");
    let t = &c.triggers[0];
    assert_eq!(t.trigger, rgs_log::TriggerEvent::Cancelled);
    assert!(
        t.reason.as_deref().is_some_and(|r| r.contains("stopped")),
        "{t:?}"
    );
    assert!(stderr.contains("timed drop cancelled"), "{stderr}");

    // 3. kill -9 with a trigger queued, then --resume: the old trigger is cancelled, not sent.
    let out3 = tmp.path().join("out3");
    std::fs::remove_dir_all(&frames).expect("rm");
    std::fs::create_dir(&frames).expect("mkdir");
    let profile3 = tmp.path().join("profile3.yaml");
    std::fs::write(
        &profile3,
        std::fs::read_to_string(&profile2)
            .expect("profile")
            .replace(&out2.display().to_string(), &out3.display().to_string()),
    )
    .expect("profile");
    let log3 = out3.join("decisions.jsonl");
    let receiver = Receiver::start(&sock);
    let run = LiveRun::start(&profile3, &frames, &log3);
    stamp(&made[8..9], &[now_ms()]);
    drop_in(&made[8], &frames, 0);
    wait_records(&log3, 1);
    let (status, _) = run.signal("KILL");
    assert!(!status.success());
    let left = rgs_log::read_log(&log3).expect("log");
    assert_eq!(left.records[0].actuation[0].outcome, "scheduled");
    assert!(left.triggers.is_empty());
    let resumed = crate::common::rgs()
        .args(["run", "--resume", "--progress", "never", "--profile"])
        .arg(&profile3)
        .arg("--frames")
        .arg(&frames)
        .current_dir(crate::common::repo_root())
        .output()
        .expect("rgs runs");
    let stderr = String::from_utf8_lossy(&resumed.stderr);
    assert!(resumed.status.success(), "{stderr}");
    let got = receiver.stop(Duration::from_millis(4_500));
    assert!(
        got.is_empty(),
        "--resume never sends an old trigger: {got:?}"
    );
    let c = rgs_log::read_log(&log3).expect("log");
    assert_eq!(
        c.records[0].actuation[0].outcome, "cancelled",
        "{:?}",
        c.records[0]
    );
    assert!(
        c.triggers[0]
            .reason
            .as_deref()
            .is_some_and(|r| r.contains("resumed run never sends")),
        "{:?}",
        c.triggers
    );
    assert!(stderr.contains("never sent"), "{stderr}");
}
