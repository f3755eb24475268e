//! Cameras as RTSP streams, against a real RTSP server on 127.0.0.1 (GStreamer's, from
//! Debian's packages: `tests/tools/rtsp_server.py`, fed the demo frames as H.264 at 5 frames
//! a second): the decisions of `rgs run` on the stream agree with `rgs run` on the same
//! frames as files (the figure is printed), a server restarted mid-run is reconnected (the
//! records' sessions, the console's `/metrics` and `/healthz`), the frame copies are read
//! back as a folder survey, and a server that accepts and sends nothing does not stall the
//! loop.

use crate::common;

use common::fixtures::*;
use common::skip::skip;
use common::{repo_root, rgs};
use std::io::{BufRead, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The server's frame rate: frame `k` of a session is at RTP time `k / FPS`.
const FPS: f64 = 5.0;
/// Frames the server loops over.
const FRAMES: usize = 30;

/// Whether Debian's python3 has GStreamer's RTSP server and the pipeline's elements.
fn server_available() -> bool {
    Command::new("/usr/bin/python3")
        .args([
            "-c",
            "import gi; gi.require_version('Gst', '1.0'); gi.require_version('GstRtspServer', '1.0'); \
             from gi.repository import Gst, GstRtspServer; Gst.init(None); \
             raise SystemExit(0 if Gst.ElementFactory.find('x264enc') else 1)",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// The test server, stopped when dropped.
struct Server(Child);

impl Server {
    /// Serves `frames` on rtsp://127.0.0.1:`port`/down, once it says it listens.
    fn start(port: u16, frames: &Path) -> Server {
        let mut child = Command::new("/usr/bin/python3")
            .arg(repo_root().join("tests/tools/rtsp_server.py"))
            .args(["--port", &port.to_string(), "--fps", &FPS.to_string()])
            .arg("--mount")
            .arg(format!("down={}", frames.display()))
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("the RTSP server starts");
        let mut line = String::new();
        std::io::BufReader::new(child.stdout.take().expect("stdout"))
            .read_line(&mut line)
            .expect("the server's first line");
        assert_eq!(line.trim(), "ready", "the RTSP server did not start");
        Server(child)
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .args(["-TERM", &self.0.id().to_string()])
            .status();
        let _ = self.0.wait();
    }
}

/// A plain GET; the body.
fn get(addr: SocketAddr, path: &str) -> String {
    let Ok(mut s) = TcpStream::connect(addr) else {
        return String::new();
    };
    let _ = s.set_read_timeout(Some(Duration::from_secs(5)));
    let _ = write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    );
    let mut out = String::new();
    let _ = s.read_to_string(&mut out);
    out.split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default()
}

/// `(session, RTP time s)` of a stream frame's source `rtsp://...#session=N&t=T`.
fn stream_position(source: &str) -> Option<(u64, f64)> {
    let (_, frag) = source.split_once('#')?;
    let mut session = None;
    let mut t = None;
    for kv in frag.split('&') {
        match kv.split_once('=') {
            Some(("session", v)) => session = v.parse().ok(),
            Some(("t", v)) => t = v.parse().ok(),
            _ => {}
        }
    }
    Some((session?, t?))
}

fn records(log: &Path) -> Vec<rgs_log::DecisionRecord> {
    rgs_log::read_log(log)
        .map(|c| c.records)
        .unwrap_or_default()
}

/// Waits up to `secs` for `cond`, panicking with `what` and what rgs said.
fn wait_for(
    secs: u64,
    what: &str,
    said: &std::sync::mpsc::Receiver<String>,
    mut cond: impl FnMut() -> bool,
) {
    let t = Instant::now();
    while !cond() {
        if t.elapsed() > Duration::from_secs(secs) {
            let lines: Vec<String> = said.try_iter().collect();
            panic!("{what} within {secs} s; rgs said:\n{}", lines.join("\n"));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A stream camera's profile line.
fn rtsp_camera(id: &str, side: &str, url: &str, extra: &str) -> String {
    format!("  - {{ id: {id}, side: {side}, source: {{ rtsp: {{ url: \"{url}\"{extra} }} }} }}")
}

/// The profile of [`write_profile`] with the frame copies on, in folder `dir`.
fn profile_in(dir: &Path, model: &Path, cameras: String, out: &Path, copies: bool) -> PathBuf {
    std::fs::create_dir_all(dir).expect("mkdir");
    let p = write_profile(
        dir,
        &Setup {
            // Enough devices for every deploy decision.
            ..Setup::new(model.to_path_buf(), cameras, out.to_path_buf())
        },
    );
    let mut text = std::fs::read_to_string(&p)
        .expect("profile")
        .replace("inventory: 5", "inventory: 1000")
        .replace(
            "  overlays: { enabled: true,",
            "  overlays: { enabled: false,",
        );
    if copies {
        text.push_str(&format!(
            "  frames: {{ dir: \"{}/frames\", every_n: 1, quality: 90 }}\n",
            out.display()
        ));
    }
    std::fs::write(&p, text).expect("profile");
    p
}

/// `count` frames of [`make_frames`] and the tiny model in a fresh folder; `None` (after
/// [`skip`]) without the test server.
fn stream_fixtures(count: usize) -> Option<(tempfile::TempDir, PathBuf, PathBuf)> {
    if !server_available() {
        skip(
            "camera streams: GStreamer's RTSP server is not installed (cargo xtask setup installs it)",
        );
        return None;
    }
    let tmp = tempfile::tempdir().expect("tempdir");
    let frames = tmp.path().join("frames");
    make_frames(&frames, count);
    let model = make_model(tmp.path(), "tiny");
    Some((tmp, frames, model))
}

/// `rgs run ARGS` to its end, which must be a success.
fn run_to_end(args: &[&std::ffi::OsStr]) {
    let out = rgs()
        .args(["run", "--progress", "never"])
        .args(args)
        .current_dir(repo_root())
        .output()
        .expect("rgs runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_stream_survey_agrees_with_its_frames_as_files_and_outlives_a_server_restart() {
    let Some((tmp, frames, model)) = stream_fixtures(FRAMES) else {
        return;
    };

    // The same frames as files: frame k's decision.
    let files_out = tmp.path().join("files-out");
    let files_profile = profile_in(
        &tmp.path().join("files"),
        &model,
        one_camera(&frames),
        &files_out,
        false,
    );
    run_to_end(&["--profile".as_ref(), files_profile.as_os_str()]);
    let mut by_file = std::collections::BTreeMap::new();
    for r in records(&files_out.join("decisions.jsonl")) {
        let name = Path::new(&r.frames[0].source)
            .file_name()
            .expect("name")
            .to_string_lossy()
            .to_string();
        by_file.insert(name, r.decision.deploy);
    }
    assert_eq!(by_file.len(), FRAMES, "one record per frame file");
    assert!(
        by_file.values().any(|d| *d) && by_file.values().any(|d| !*d),
        "the frames decide both ways: {by_file:?}"
    );

    // The same frames as an RTSP stream, the server stopped and started again mid-run.
    let port = free_port();
    let url = format!("rtsp://127.0.0.1:{port}/down");
    let mut server = Some(Server::start(port, &frames));
    let out_dir = tmp.path().join("stream-out");
    let log = out_dir.join("decisions.jsonl");
    let profile = profile_in(
        &tmp.path().join("stream"),
        &model,
        rtsp_camera("down", "centre", &url, ", timeout_s: 2"),
        &out_dir,
        true,
    );
    let started = Instant::now();
    let mut child = rgs()
        .args(["--log-level", "info", "run", "--progress", "never"])
        .args(["--serve", "127.0.0.1:0", "--profile"])
        .arg(&profile)
        .current_dir(repo_root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("rgs runs");
    let (said, all) = common::stderr_lines(&mut child);
    let console: SocketAddr = common::printed_address(&said, "live console http://");
    let sessions = |s: u64| {
        records(&log)
            .iter()
            .filter(|r| {
                r.frames
                    .first()
                    .and_then(|f| stream_position(&f.source))
                    .is_some_and(|(n, _)| n == s)
            })
            .count()
    };
    wait_for(60, "30 frame sets of the first session", &said, || {
        sessions(1) >= 30
    });
    let metrics = get(console, "/metrics");
    assert!(
        metrics.contains("rgs_camera_stream_up{camera=\"down\"} 1"),
        "{metrics}"
    );
    // The server goes away: the console says so, and the loop goes on waiting.
    drop(server.take());
    wait_for(20, "the console showing the stream down", &said, || {
        get(console, "/metrics").contains("rgs_camera_stream_up{camera=\"down\"} 0")
    });
    let health = get(console, "/healthz");
    assert!(
        health.contains("\"down\":\"reconnecting\"") || health.contains("\"down\":\"connecting\""),
        "{health}"
    );
    std::thread::sleep(Duration::from_secs(1));
    server = Some(Server::start(port, &frames));
    wait_for(60, "30 frame sets of the second session", &said, || {
        sessions(2) >= 30
    });
    let metrics = get(console, "/metrics");
    assert!(
        metrics.contains("rgs_camera_stream_up{camera=\"down\"} 1"),
        "{metrics}"
    );
    let reconnects: u64 = metrics
        .lines()
        .find(|l| l.starts_with("rgs_camera_stream_reconnects_total{camera=\"down\"}"))
        .and_then(|l| l.split_whitespace().last())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    assert!(reconnects >= 1, "{metrics}");
    let sent = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(sent.success());
    let status = child.wait().expect("rgs ends");
    let said_all = all.join().expect("stderr");
    assert!(status.success(), "{said_all}");
    drop(server);
    eprintln!(
        "rtsp: the stream run took {:.1} s",
        started.elapsed().as_secs_f64()
    );

    // Agreement, set by set: a frame's RTP time in its session says which file it is.
    let recs = records(&log);
    let mut agree = 0;
    let mut compared = 0;
    let mut bases = std::collections::BTreeMap::new();
    for r in &recs {
        let Some(f) = r.frames.first() else { continue };
        let (_, t) = stream_position(&f.source).unwrap_or_else(|| panic!("{}", f.source));
        let k = ((t * FPS).round() as usize) % FRAMES;
        let expected = by_file[&format!("frame-{k:04}.jpg")];
        compared += 1;
        agree += usize::from(r.decision.deploy == expected);
        *bases.entry(format!("{:?}", f.capture_basis)).or_insert(0) += 1;
        assert!(f.timestamp_ms.is_some(), "{f:?}");
    }
    let share = 100.0 * agree as f64 / compared.max(1) as f64;
    eprintln!(
        "rtsp: decisions on the stream agree with rgs run on the same frames as files on {agree} of {compared} frame sets ({share:.1} %); capture time bases {bases:?}"
    );
    assert!(compared >= 60, "{compared} frame sets");
    assert!(share >= 90.0, "agreement {share:.1} % < 90 %");
    assert!(
        bases
            .keys()
            .all(|b| b == "Some(Rtcp)" || b == "Some(Arrival)"),
        "{bases:?}"
    );
    assert!(
        bases.contains_key("Some(Rtcp)"),
        "the server's sender reports were used: {bases:?}"
    );

    // The copies of what the camera saw, read back as a folder survey, decide the same.
    let copies = out_dir.join("frames").join("down");
    let copied = std::fs::read_dir(&copies).expect("copies").count();
    assert_eq!(copied, recs.len(), "one copy per frame set");
    let again = tmp.path().join("again");
    let frames_arg = format!("down={}", copies.display());
    run_to_end(&[
        "--profile".as_ref(),
        profile.as_os_str(),
        "--frames".as_ref(),
        frames_arg.as_ref(),
        "--out".as_ref(),
        again.as_os_str(),
    ]);
    let replayed = records(&again.join("decisions.jsonl"));
    assert_eq!(replayed.len(), recs.len());
    for (a, b) in recs.iter().zip(&replayed) {
        assert_eq!(
            a.frames[0].timestamp_ms, b.frames[0].timestamp_ms,
            "a copy's EXIF time is its frame's"
        );
        assert_eq!(
            a.decision.deploy, b.decision.deploy,
            "{:?} / {:?}",
            a.frames, b.frames
        );
    }
}

#[test]
fn a_server_that_accepts_and_sends_nothing_does_not_stall_the_loop() {
    let Some((tmp, frames, model)) = stream_fixtures(10) else {
        return;
    };
    let port = free_port();
    let _server = Server::start(port, &frames);
    // Accepts every connection and never says a word.
    let silent = TcpListener::bind("127.0.0.1:0").expect("bind");
    let silent_addr = silent.local_addr().expect("addr");
    let held = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let h = held.clone();
    std::thread::spawn(move || {
        for c in silent.incoming().flatten() {
            h.lock().expect("lock").push(c);
        }
    });
    let out_dir = tmp.path().join("out");
    let cameras = format!(
        "{}\n{}",
        rtsp_camera("port", "port", &format!("rtsp://127.0.0.1:{port}/down"), ""),
        rtsp_camera(
            "starboard",
            "starboard",
            &format!("rtsp://{silent_addr}/silent"),
            ", transport: tcp, timeout_s: 1"
        )
    );
    let profile = profile_in(&tmp.path().join("p"), &model, cameras, &out_dir, false);
    let t = Instant::now();
    let out = rgs()
        .args([
            "--log-level",
            "info",
            "run",
            "--progress",
            "never",
            "--max-sets",
            "20",
        ])
        .arg("--profile")
        .arg(&profile)
        .current_dir(repo_root())
        .output()
        .expect("rgs runs");
    let took = t.elapsed();
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{said}");
    assert!(took < Duration::from_secs(30), "took {took:?}:\n{said}");
    let recs = records(&out_dir.join("decisions.jsonl"));
    assert_eq!(recs.len(), 20, "{said}");
    for r in &recs {
        assert_eq!(r.missing_cameras, vec!["starboard".to_string()], "{r:?}");
        assert_eq!(r.frames.len(), 1);
        assert_eq!(r.frames[0].camera, "port");
    }
    // Tried again after each silent second.
    let tries = held.lock().expect("lock").len();
    assert!(
        tries >= 2,
        "{tries} connections to the silent server:\n{said}"
    );
    assert!(
        said.contains("no answer within 1.0 s while connecting"),
        "{said}"
    );
    eprintln!(
        "rtsp: 20 frame sets in {:.1} s beside a silent camera ({tries} connections to it)",
        took.as_secs_f64()
    );
}
