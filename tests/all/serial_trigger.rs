//! A serial trigger sink through the binary: `rgs run` sends each drop as a line to a
//! dispenser controller on a pseudo-terminal, waits for its `ack` and records the delay; the
//! controller unplugged and plugged back in under the same device name is reopened; a
//! controller that does not answer is recorded as `ack_missing`, the trigger still sent.

use crate::common::fixtures::*;
use crate::common::pty::{Pty, link, openpty};
use std::io::{Read, Write};
use std::os::fd::AsRawFd;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// A controller on the master side of `pty`: it keeps every line it reads and answers `ack
/// <seq>` after 15 ms to the triggers `answers` accepts, until told to stop (it then lets go
/// of the master, so that dropping `pty` unplugs the device).
struct Controller {
    lines: Arc<Mutex<Vec<String>>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Controller {
    fn on(pty: &Pty, answers: fn(u64) -> bool) -> Controller {
        let lines = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let mut master = pty.master.try_clone().expect("master");
        let (kept, stopped) = (Arc::clone(&lines), Arc::clone(&stop));
        let thread = std::thread::spawn(move || {
            let mut pending = Vec::new();
            let mut buf = [0u8; 256];
            while !stopped.load(Ordering::Relaxed) {
                match rgs_serial::wait_readable(master.as_raw_fd(), 20) {
                    Ok(rgs_serial::Ready::Data) => match master.read(&mut buf) {
                        Ok(n) if n > 0 => pending.extend_from_slice(&buf[..n]),
                        _ => break,
                    },
                    Ok(rgs_serial::Ready::Timeout) => continue,
                    _ => break,
                }
                while let Some(end) = pending.iter().position(|b| *b == b'\n') {
                    let line: Vec<u8> = pending.drain(..=end).collect();
                    let line = String::from_utf8_lossy(&line).trim().to_string();
                    let v: serde_json::Value = serde_json::from_str(&line).expect("a JSON line");
                    let seq = v["seq"].as_u64().expect("seq");
                    kept.lock().expect("lines").push(line);
                    if answers(seq) {
                        std::thread::sleep(Duration::from_millis(15));
                        let _ = master.write_all(format!("ack {seq}\r\n").as_bytes());
                    }
                }
            }
        });
        Controller {
            lines,
            stop,
            thread: Some(thread),
        }
    }

    /// Stops reading and lets go of the master; the lines it read.
    fn stop(mut self) -> Vec<String> {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.join().expect("controller");
        }
        self.lines.lock().expect("lines").clone()
    }
}

#[test]
fn drops_go_to_a_serial_controller_acked_and_survive_an_unplug() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (made, frames) = live_frames(tmp.path(), 12);
    let model = make_model(tmp.path(), "tiny");
    let out = tmp.path().join("out");
    let device = tmp.path().join("dispenser");
    let first = openpty();
    link(&first.path, &device);
    let first_controller = Controller::on(&first, |_| true);

    let mut setup = Setup::new(model, one_camera(&frames), out.clone());
    setup.trigger = format!(
        "{{ serial: {{ device: \"{}\", baud: 9600, ack_timeout_ms: 400 }} }}",
        device.display()
    );
    let profile = write_profile(tmp.path(), &setup);
    let text = std::fs::read_to_string(&profile)
        .expect("profile")
        .replace("min_spacing_m: 1.0", "min_spacing_m: 0.01")
        .replace("inventory: 5", "inventory: 100");
    std::fs::write(&profile, text).expect("profile");

    let log = out.join("decisions.jsonl");
    let run = LiveRun::start(&profile, &frames, &log);
    run.feed(&made, 0..6);
    // Unplugged, and another controller plugged in under the same name; this one answers
    // the even frame sets only.
    let first_lines = first_controller.stop();
    drop(first);
    let second = openpty();
    link(&second.path, &device);
    let second_controller = Controller::on(&second, |seq| seq % 2 == 0);
    run.feed(&made, 6..12);
    let (status, stderr) = run.stop();
    assert!(status.success(), "{stderr}");
    let second_lines = second_controller.stop();

    let recs = rgs_log::read_log(&log).expect("log").records;
    assert_eq!(recs.len(), 12);
    let sent: Vec<(u64, &rgs_log::Actuation)> = recs
        .iter()
        .flat_map(|r| r.actuation.iter().map(move |a| (r.seq, a)))
        .filter(|(_, a)| a.triggered)
        .collect();
    let (before, after): (Vec<_>, Vec<_>) = sent.iter().partition(|(seq, _)| *seq < 6);
    assert!(
        !before.is_empty() && !after.is_empty(),
        "drops before and after the unplug: {sent:?}"
    );
    let received = |lines: &[String]| -> Vec<u64> {
        lines
            .iter()
            .map(|l| {
                let v: serde_json::Value = serde_json::from_str(l).expect("JSON");
                assert_eq!(v["type"], "drop", "{l}");
                v["seq"].as_u64().expect("seq")
            })
            .collect()
    };
    let seqs = |v: &[&(u64, &rgs_log::Actuation)]| v.iter().map(|(s, _)| *s).collect::<Vec<_>>();
    assert_eq!(
        received(&first_lines),
        seqs(&before),
        "the first controller got each drop once"
    );
    assert_eq!(
        received(&second_lines),
        seqs(&after),
        "the second one, after the reopen"
    );
    for (seq, a) in &sent {
        if *seq < 6 || seq % 2 == 0 {
            let ack = a
                .ack_ms
                .unwrap_or_else(|| panic!("set {seq}: an ack: {a:?}"));
            assert!((15.0..400.0).contains(&ack), "set {seq}: {ack} ms");
            assert!(!a.ack_missing);
        } else {
            assert_eq!(a.ack_ms, None, "set {seq}: {a:?}");
            assert!(a.ack_missing, "set {seq}: no ack came: {a:?}");
        }
    }
    assert!(
        stderr.contains("no ack from the dispenser controller"),
        "a missing ack is logged:\n{stderr}"
    );
}
