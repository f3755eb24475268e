//! `rgs run` as a boat's service (issue 20, section 4), through the binary: systemd's
//! notify protocol on a real datagram socket (READY, WATCHDOG only while the loop
//! progresses, STOPPING), SIGTERM mid-survey then `--resume auto`, one writer per log,
//! readers refusing a repeated `seq`, a full filesystem of its own (tmpfs), the retention
//! budget over a 500-set run, and the systemd unit through `systemd-analyze verify`.

use crate::common;

use common::fixtures::*;
use common::skip::skip;
use common::{python, repo_root, rgs};
use serde_json::Value;
use std::io::{Read, Write};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

fn log_lines(log: &Path) -> usize {
    std::fs::read_to_string(log)
        .map(|t| t.lines().count())
        .unwrap_or(0)
}

fn wait_for_lines(log: &Path, n: usize, child: &mut Child) {
    let t = Instant::now();
    while log_lines(log) < n {
        assert!(
            child.try_wait().expect("try_wait").is_none(),
            "the run ended before {n} records"
        );
        assert!(t.elapsed() < Duration::from_secs(180), "no {n} records");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn sigterm(child: &Child) {
    let st = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(st.success());
}

fn records(log: &Path) -> Vec<rgs_log::DecisionRecord> {
    rgs_log::read_log(log).expect("the log reads").records
}

/// A record without what depends on the machine and the moment: wall-clock times and
/// latencies (the fields docs/decision-log.md names as machine-dependent).
fn comparable(rec: &rgs_log::DecisionRecord) -> Value {
    let mut v = serde_json::to_value(rec).expect("json");
    let o = v.as_object_mut().expect("object");
    for k in ["written_at_ms", "latency_ms", "late_by_ms"] {
        o.remove(k);
    }
    if let Some(d) = o.get_mut("decision").and_then(Value::as_object_mut) {
        d.remove("latency_us");
    }
    if let Some(Value::Array(sh)) = o.get_mut("shadow") {
        for s in sh {
            s.as_object_mut().map(|s| s.remove("latency_us"));
        }
    }
    v
}

fn survey(dir: &Path, frames: usize, alpha: f64) -> PathBuf {
    let f = dir.join("frames");
    make_frames(&f, frames);
    let model = make_model(dir, "tiny");
    let profile = write_profile(
        dir,
        &Setup {
            alpha,
            trigger: format!("{{ file: \"{}\" }}", dir.join("t.jsonl").display()),
            ..Setup::new(model, one_camera(&f), dir.join("unused"))
        },
    );
    let text = std::fs::read_to_string(&profile).expect("profile");
    std::fs::write(&profile, text.replace("inventory: 5", "inventory: 100")).expect("write");
    profile
}

fn run_cmd(profile: &Path, out: &Path) -> Command {
    let mut c = rgs();
    c.arg("run")
        .arg("--profile")
        .arg(profile)
        .arg("--out")
        .arg(out)
        .args(["--progress", "never"]);
    c
}

#[test]
fn sigterm_mid_survey_then_resume_auto_equals_an_uninterrupted_run_and_a_second_writer_is_refused()
{
    let tmp = tempfile::tempdir().expect("tempdir");
    let profile = survey(tmp.path(), 12, 0.2);
    let reference = tmp.path().join("reference");
    let r = run_cmd(&profile, &reference).output().expect("run");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));

    let out = tmp.path().join("out");
    let log = out.join("decisions.jsonl");
    let mut child = run_cmd(&profile, &out)
        .args(["--resume", "auto", "--throttle-ms", "400"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    wait_for_lines(&log, 3, &mut child);

    // A second writer on the same folder is refused at start, naming the holder.
    let second = run_cmd(&profile, &out)
        .args(["--resume", "auto"])
        .output()
        .expect("second run");
    let err = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(2), "{err}");
    assert!(err.contains(&format!("pid {}", child.id())), "{err}");

    sigterm(&child);
    let mut stderr = String::new();
    child
        .stderr
        .take()
        .expect("stderr")
        .read_to_string(&mut stderr)
        .expect("read");
    let status = child.wait().expect("wait");
    assert!(
        status.success(),
        "SIGTERM is a clean stop: {status}\n{stderr}"
    );
    assert!(stderr.contains("stopped by SIGTERM"), "{stderr}");
    assert!(stderr.contains("--resume auto"), "how to resume: {stderr}");
    assert!(!stderr.contains('\u{1b}'), "no ANSI codes off a terminal");
    let before = records(&log);
    let n = before.len();
    assert!((3..12).contains(&n), "stopped mid-survey: {n} records");
    assert!(
        before
            .iter()
            .all(|r| r.actuation.iter().all(|a| a.outcome != "stopping")),
        "the signal came between frame sets (throttled run): no drop was held"
    );
    assert!(out.join("report.html").exists() && out.join("track.geojson").exists());
    let rt = before[0]
        .runtime
        .as_ref()
        .expect("every record names its runtime");
    assert_eq!(rt.version, env!("CARGO_PKG_VERSION"));
    assert_eq!(
        rt.wit,
        vec![
            "rgs:policy@1.0.0".to_string(),
            "rgs:policy@1.1.0".to_string()
        ]
    );
    assert!(!rt.onnxruntime.is_empty() && !rt.commit.is_empty());

    // A restart, as the unit does it, finishes the same log: nothing lost or repeated.
    let resumed = run_cmd(&profile, &out)
        .args(["--resume", "auto"])
        .output()
        .expect("resume");
    let err = String::from_utf8_lossy(&resumed.stderr);
    assert!(resumed.status.success(), "{err}");
    assert!(err.contains(&format!("({n} resumed)")), "{err}");
    let after = records(&log);
    let want = records(&reference.join("decisions.jsonl"));
    assert_eq!(
        after.iter().map(comparable).collect::<Vec<_>>(),
        want.iter().map(comparable).collect::<Vec<_>>(),
        "interrupted + resumed = uninterrupted"
    );

    // The survey ended on its own: the next start keeps it and writes run-2/.
    let again = run_cmd(&profile, &out)
        .args(["--resume", "auto"])
        .output()
        .expect("again");
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{err}");
    assert!(err.contains("(0 resumed)"), "{err}");
    assert_eq!(records(&log).len(), 12, "the complete log is untouched");
    assert_eq!(
        records(&out.join("run-2").join("decisions.jsonl")).len(),
        12
    );
}

#[test]
fn replay_refuses_a_log_whose_seq_repeats_naming_the_line() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let profile = survey(tmp.path(), 4, 0.2);
    let out = tmp.path().join("out");
    let r = run_cmd(&profile, &out).output().expect("run");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let log = out.join("decisions.jsonl");
    let text = std::fs::read_to_string(&log).expect("log");
    let lines: Vec<&str> = text.lines().collect();
    // Two writers interleaved: 0 1 2 1 3.
    let mixed = [lines[0], lines[1], lines[2], lines[1], lines[3]].join("\n") + "\n";
    let bad = tmp.path().join("mixed.jsonl");
    std::fs::write(&bad, mixed).expect("write");
    let labels = tmp.path().join("labels.csv");
    std::fs::write(&labels, "image,label\nframe-0001.jpg,deploy\n").expect("labels");
    for args in [
        vec!["replay".to_string(), bad.display().to_string()],
        vec![
            "eval".into(),
            "decisions".into(),
            "--log".into(),
            bad.display().to_string(),
            labels.display().to_string(),
        ],
    ] {
        let o = rgs()
            .args(&args)
            .arg("--profile")
            .arg(&profile)
            .output()
            .expect("rgs");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} accepted it");
        assert!(
            err.contains("mixed.jsonl:4") && err.contains("seq 1 goes backwards"),
            "{args:?}: {err}"
        );
    }
}

/// The notify socket the test listens on, and the messages as they arrive.
fn notify_socket(dir: &Path) -> (PathBuf, mpsc::Receiver<String>) {
    let path = dir.join("notify.sock");
    let sock = UnixDatagram::bind(&path).expect("bind");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut buf = vec![0u8; 4096];
        while let Ok(n) = sock.recv(&mut buf) {
            for m in String::from_utf8_lossy(&buf[..n]).lines() {
                if tx.send(m.to_string()).is_err() {
                    return;
                }
            }
        }
    });
    (path, rx)
}

#[test]
fn notify_sees_ready_then_watchdog_only_while_the_loop_progresses_then_stopping() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let profile = survey(tmp.path(), 40, 0.0);
    // Triggers go to stdout, a pipe the test fills (a dispenser controller that stopped
    // reading): the loop blocks writing a trigger, and must stop pinging the watchdog.
    let text = std::fs::read_to_string(&profile).expect("profile");
    let trigger = text
        .lines()
        .find(|l| l.trim_start().starts_with("trigger:"))
        .expect("trigger line")
        .to_string();
    std::fs::write(&profile, text.replace(&trigger, "  trigger: stdout")).expect("write");
    let (sock, rx) = notify_socket(tmp.path());
    let (mut reader, writer) = std::io::pipe().expect("pipe");
    let out = tmp.path().join("out");
    let log = out.join("decisions.jsonl");
    let mut child = run_cmd(&profile, &out)
        .args(["--throttle-ms", "100"])
        .env("NOTIFY_SOCKET", &sock)
        .env("WATCHDOG_USEC", "400000")
        .env("JOURNAL_STREAM", "8:12345")
        .stdout(writer.try_clone().expect("clone"))
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let mut seen = Vec::new();
    let next = |seen: &mut Vec<String>, within: Duration| -> Option<String> {
        let m = rx.recv_timeout(within).ok()?;
        seen.push(m.clone());
        Some(m)
    };
    // READY, then periodic WATCHDOG while frame sets go by.
    let t = Instant::now();
    while seen.iter().filter(|m| *m == "WATCHDOG=1").count() < 3 {
        assert!(t.elapsed() < Duration::from_secs(120), "{seen:?}");
        next(&mut seen, Duration::from_secs(120));
    }
    let ready = seen.iter().position(|m| m == "READY=1").expect("READY=1");
    let first_ping = seen.iter().position(|m| m == "WATCHDOG=1").expect("ping");
    assert!(ready < first_ping, "READY before any WATCHDOG: {seen:?}");
    assert!(
        seen.iter()
            .any(|m| m.starts_with("STATUS=") && m.contains("frame sets decided"))
    );

    // Fill the pipe: the next drop's trigger blocks the loop.
    let mut filler = writer;
    std::thread::spawn(move || {
        let _ = filler.write_all(&vec![b'#'; 1 << 20]);
    });
    // Quiet: no message for 2 s (five watchdog intervals) while the process lives.
    let t = Instant::now();
    while next(&mut seen, Duration::from_secs(2)).is_some() {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "WATCHDOG=1 kept coming while the loop was blocked on its trigger sink"
        );
    }
    let stuck_at = log_lines(&log);
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(log_lines(&log), stuck_at, "the loop is stuck");
    assert!(stuck_at < 40, "stuck mid-survey, not at its end");
    assert!(child.try_wait().expect("try_wait").is_none(), "still alive");
    let quiet_until = seen.len();

    // Drain the pipe: the loop goes on, and so do the pings.
    std::thread::spawn(move || {
        let mut sink = Vec::new();
        let _ = reader.read_to_end(&mut sink);
    });
    let t = Instant::now();
    while !seen[quiet_until..].iter().any(|m| m == "WATCHDOG=1") {
        assert!(t.elapsed() < Duration::from_secs(60), "{seen:?}");
        next(&mut seen, Duration::from_secs(60));
    }
    assert!(log_lines(&log) > stuck_at);
    sigterm(&child);
    let mut stderr = String::new();
    child
        .stderr
        .take()
        .expect("stderr")
        .read_to_string(&mut stderr)
        .expect("stderr");
    let status = child.wait().expect("wait");
    while next(&mut seen, Duration::from_millis(300)).is_some() {}
    assert!(status.success(), "{status}: {stderr}");
    assert!(!stderr.contains('\u{1b}'), "no ANSI codes for the journal");
    let stopping = seen
        .iter()
        .position(|m| m == "STOPPING=1")
        .expect("STOPPING=1");
    let last_ping = seen.iter().rposition(|m| m == "WATCHDOG=1").expect("ping");
    assert!(last_ping < stopping, "STOPPING comes last: {seen:?}");
    assert_eq!(seen.iter().filter(|m| *m == "READY=1").count(), 1);
}

/// True when this process is root (it may mount a tmpfs).
fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
}

struct Mount(PathBuf);

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_full_disk_stops_the_run_with_exit_3_and_a_readable_resumable_log() {
    if !is_root() {
        skip("mounting a small tmpfs needs root");
        return;
    }
    let tmp = tempfile::tempdir().expect("tempdir");
    let profile = survey(tmp.path(), 12, 0.2);
    let mnt = tmp.path().join("small");
    std::fs::create_dir(&mnt).expect("mkdir");
    let m = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=64k", "tmpfs"])
        .arg(&mnt)
        .output()
        .expect("mount");
    if !m.status.success() {
        skip(format!(
            "cannot mount a tmpfs here: {}",
            String::from_utf8_lossy(&m.stderr).trim()
        ));
        return;
    }
    let _mounted = Mount(mnt.clone());
    let out = mnt.join("out");
    let log = out.join("decisions.jsonl");
    let full = run_cmd(&profile, &out)
        .args(["--resume", "auto"])
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&full.stderr);
    assert_eq!(
        full.status.code(),
        Some(3),
        "the documented disk-full exit: {err}"
    );
    assert!(err.contains("the disk is full"), "{err}");
    println!("{err}");
    assert!(err.contains("--resume auto"), "{err}");
    let c = rgs_log::read_log(&log).expect("the log up to its last whole record reads");
    let n = c.records.len();
    assert!(
        (1..12).contains(&n),
        "{n} records before the disk filled: {err}"
    );
    assert_eq!(
        c.records.iter().map(|r| r.seq).collect::<Vec<_>>(),
        (0..n as u64).collect::<Vec<_>>()
    );
    // Space freed (the filesystem grown), the unit's restart finishes the survey.
    let g = Command::new("mount")
        .args(["-o", "remount,size=64m"])
        .arg(&mnt)
        .status()
        .expect("remount");
    assert!(g.success());
    let resumed = run_cmd(&profile, &out)
        .args(["--resume", "auto"])
        .output()
        .expect("resume");
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    assert_eq!(
        records(&log).iter().map(|r| r.seq).collect::<Vec<_>>(),
        (0..12).collect::<Vec<_>>()
    );
}

fn dir_bytes(d: &Path) -> u64 {
    std::fs::read_dir(d)
        .map(|rd| {
            rd.filter_map(Result::ok)
                .map(|e| match e.metadata() {
                    Ok(m) if m.is_dir() => dir_bytes(&e.path()),
                    Ok(m) => m.len(),
                    Err(_) => 0,
                })
                .sum()
        })
        .unwrap_or(0)
}

#[test]
fn the_retention_budget_holds_over_a_500_set_run_and_the_log_is_never_removed() {
    const SETS: usize = 500;
    const BUDGET: u64 = 3 << 20;
    let tmp = tempfile::tempdir().expect("tempdir");
    let frames = tmp.path().join("frames");
    let code = r#"
import sys, random
from PIL import Image
random.seed(3)
for i in range(int(sys.argv[2])):
    im = Image.new("RGB", (224, 128), (random.randrange(256), 90, 60))
    for k in range(i % 3):
        im.paste((255, 255, 255), (k * 32, 0, (k + 1) * 32, 32))
    im.save(f"{sys.argv[1]}/f-{i:04}.jpg", quality=80)
"#;
    std::fs::create_dir(&frames).expect("mkdir");
    let o = Command::new(python())
        .args(["-c", code])
        .arg(&frames)
        .arg(SETS.to_string())
        .current_dir(repo_root())
        .output()
        .expect("python");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let model = make_model(tmp.path(), "tiny");
    let out = tmp.path().join("out");
    let profile = write_profile(
        tmp.path(),
        &Setup {
            trigger: format!("{{ file: \"{}\" }}", tmp.path().join("t.jsonl").display()),
            ..Setup::new(model, one_camera(&frames), out.clone())
        },
    );
    let text = std::fs::read_to_string(&profile).expect("profile");
    let text = text.replace(
        "outputs:\n",
        &format!("outputs:\n  retention: {{ max_bytes: {BUDGET} }}\n"),
    );
    std::fs::write(&profile, text).expect("write");
    let r = rgs()
        .args(["run", "--progress", "never", "--profile"])
        .arg(&profile)
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    let used = dir_bytes(&out);
    let log_bytes = std::fs::metadata(out.join("decisions.jsonl"))
        .expect("log")
        .len();
    let mut kept: Vec<String> = std::fs::read_dir(out.join("overlays"))
        .expect("overlays")
        .map(|e| e.expect("entry").file_name().to_string_lossy().to_string())
        .collect();
    kept.sort();
    println!(
        "{SETS} sets: outputs {used} bytes (budget {BUDGET}), log {log_bytes} bytes, {} overlays kept",
        kept.len()
    );
    assert!(
        used <= BUDGET,
        "{used} bytes over the budget of {BUDGET}: {err}"
    );
    assert_eq!(
        records(&out.join("decisions.jsonl")).len(),
        SETS,
        "the log is whole"
    );
    assert!(
        !kept.is_empty() && kept.len() < SETS,
        "{} overlays kept",
        kept.len()
    );
    // Oldest first: what is left is the newest, contiguous up to the last set.
    let first: usize = kept[0][..6].parse().expect("seq");
    assert_eq!(
        first + kept.len(),
        SETS,
        "kept the newest: {:?}",
        &kept[..3]
    );
    assert!(err.contains("overlays removed, oldest first"), "{err}");
}

#[test]
fn the_systemd_unit_passes_systemd_analyze_verify() {
    let unit = repo_root().join("deploy/systemd/rgs@.service");
    let text = std::fs::read_to_string(&unit).expect("the unit");
    for key in [
        "Type=notify",
        "WatchdogSec=",
        "Restart=on-failure",
        "--resume auto",
        "ProtectSystem=strict",
        "ReadWritePaths=/var/lib/rgs",
        "NoNewPrivileges=yes",
        "User=rgs",
    ] {
        assert!(text.contains(key), "the unit lacks {key}");
    }
    let Ok(v) = Command::new("systemd-analyze").arg("--version").output() else {
        skip("systemd-analyze is not installed (Debian package `systemd`)");
        return;
    };
    assert!(v.status.success());
    // Verified as installed with the binary at the path ExecStart names: here, the one
    // built for these tests.
    let tmp = tempfile::tempdir().expect("tempdir");
    let installed = text.replace("/usr/bin/rgs", env!("CARGO_BIN_EXE_rgs"));
    std::fs::write(tmp.path().join("rgs@.service"), installed).expect("write");
    let o = Command::new("systemd-analyze")
        .args(["verify", "--man=no"])
        .arg(tmp.path().join("rgs@reef-north.service"))
        .output()
        .expect("systemd-analyze");
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    // verify exits 0 on a key it ignores: nothing said is the pass.
    assert!(o.status.success() && said.trim().is_empty(), "{said}");
}
