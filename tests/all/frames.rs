//! `rgs run` on a frames folder with hostile entries next to real frames: a 1.5 GiB sparse
//! `.jpg` (JPEG magic, then a hole) and `.tif` (TIFF magic), a symbolic link to
//! `/etc/passwd`, a FIFO, a directory named like a frame, and a `.webp`. Each refused
//! entry gets a fail-safe record whose cause names it and why, the `.webp` is named in a
//! warning, the real frames are decided, nothing of `/etc/passwd` reaches the records or
//! stderr, and the peak RSS of the `rgs` process (measured by the kernel: `getrusage`
//! of the waited-for child, through the project's Python) stays under 300 MiB. The same
//! again in live mode (`--live`), the entries appearing one by one in the watched folder.

use crate::common;

use common::{python, repo_root, rgs};
use serde_json::Value;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const MIB: u64 = 1 << 20;
const SPARSE_LEN: u64 = 3 << 29; // 1.5 GiB

fn sparse(p: &Path, magic: &[u8]) {
    let mut f = std::fs::File::create(p).expect("create");
    f.write_all(magic).expect("write");
    f.set_len(SPARSE_LEN).expect("set_len (sparse)");
}

fn mkfifo(p: &Path) {
    let st = Command::new("mkfifo").arg(p).status().expect("mkfifo runs");
    assert!(st.success(), "mkfifo {}", p.display());
}

/// The refused entries and what their record's cause must say.
const REFUSED: [(&str, &str); 5] = [
    ("big.jpg", "more than the limit of"),
    ("big.tif", "more than the limit of"),
    ("x.jpg", "symbolic link"),
    ("y.jpg", "FIFO"),
    ("z.jpg", "directory"),
];

/// Makes the hostile entry `name` in `dir`.
fn hostile(dir: &Path, name: &str) {
    let p = dir.join(name);
    match name {
        "big.jpg" => sparse(&p, &[0xFF, 0xD8, 0xFF, 0xE1, 0xFF, 0xFF, b'E', b'x']),
        "big.tif" => sparse(&p, b"II*\0\x08\0\0\0"),
        "x.jpg" => std::os::unix::fs::symlink("/etc/passwd", &p).expect("symlink"),
        "y.jpg" => mkfifo(&p),
        "z.jpg" => std::fs::create_dir(&p).expect("mkdir"),
        "w.webp" => std::fs::write(
            &p,
            b"RIFF\x1a\0\0\0WEBPVP8L\x0d\0\0\0\x2f\0\0\0\x10\x07\x10\x11\x11\x88\x88\xfe\x07\0",
        )
        .expect("write"),
        other => panic!("{other}"),
    }
}

/// Runs `rgs ARGS` under the project's Python, which reports the child's peak RSS
/// (`ru_maxrss` of RUSAGE_CHILDREN, KiB on Linux) in `rss_file`.
fn rgs_with_peak_rss(args: &[&str], rss_file: &Path) -> (Output, u64) {
    let script = r#"
import resource, subprocess, sys
rc = subprocess.call(sys.argv[2:])
with open(sys.argv[1], "w") as f:
    f.write(str(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss))
sys.exit(rc)
"#;
    let out = Command::new(python())
        .arg("-c")
        .arg(script)
        .arg(rss_file)
        .arg(env!("CARGO_BIN_EXE_rgs"))
        .args(args)
        .current_dir(repo_root())
        .output()
        .expect("python runs rgs");
    let kib: u64 = std::fs::read_to_string(rss_file)
        .expect("peak RSS written")
        .trim()
        .parse()
        .expect("a number");
    (out, kib * 1024)
}

fn records(log: &Path) -> Vec<Value> {
    std::fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON record"))
        .collect()
}

fn source(r: &Value) -> &str {
    r["frames"][0]["source"].as_str().unwrap_or("")
}

fn named<'a>(recs: &'a [Value], name: &str) -> Vec<&'a Value> {
    recs.iter()
        .filter(|r| Path::new(source(r)).file_name().is_some_and(|n| n == name))
        .collect()
}

/// What nothing may show of `/etc/passwd`: its first line, and its first 8 bytes in hex
/// (the decoder's "first bytes" of an unknown format).
fn passwd_marks() -> Vec<String> {
    let text = std::fs::read("/etc/passwd").expect("/etc/passwd");
    let first_line = String::from_utf8_lossy(&text)
        .lines()
        .next()
        .unwrap_or_default()
        .to_string();
    let hex = text
        .iter()
        .take(8)
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(" ");
    assert!(first_line.len() > 8, "{first_line:?}");
    vec![first_line, hex]
}

/// The checks common to the batch and the live run: every failed one, described.
fn check_run(recs: &[Value], log_text: &str, stderr: &str, good: &[PathBuf]) -> Vec<String> {
    let mut problems = Vec::new();
    let mut check = |ok: bool, what: String| {
        if !ok {
            problems.push(what);
        }
    };
    for (name, why) in REFUSED {
        let rs = named(recs, name);
        check(
            rs.len() == 1,
            format!("{} records for {name}, not 1", rs.len()),
        );
        let Some(r) = rs.first() else { continue };
        let cause = r["fail_safe_cause"].as_str().unwrap_or_default();
        check(
            cause.contains(name) && cause.contains("refused") && cause.contains(why),
            format!("{name}: the cause does not say it was refused and why ({why}): {cause:?}"),
        );
        check(
            r["decision"]["fail_safe"] == true && r["decision"]["deploy"] == false,
            format!("{name}: not a fail-safe decision: {}", r["decision"]),
        );
        check(r.get("analysis").is_none(), format!("{name}: analysed"));
    }
    for g in good {
        let name = g.file_name().and_then(|n| n.to_str()).expect("name");
        let rs = named(recs, name);
        check(
            rs.len() == 1,
            format!("{} records for {name}, not 1", rs.len()),
        );
        let Some(r) = rs.first() else { continue };
        check(
            r["analysis"].is_object()
                && r["decision"]["fail_safe"] == false
                && r.get("fail_safe_cause").is_none(),
            format!("{name} not analysed and decided: {}", r["fail_safe_cause"]),
        );
        check(
            r["timestamp_ms"].is_i64() && r["gps"].is_object(),
            format!("{name}: no EXIF time and position in its record"),
        );
    }
    check(
        recs.len() == REFUSED.len() + good.len(),
        format!("{} records, not {}", recs.len(), REFUSED.len() + good.len()),
    );
    check(
        named(recs, "w.webp").is_empty(),
        "a record for w.webp".into(),
    );
    check(
        stderr
            .lines()
            .any(|l| l.contains("w.webp") && l.contains("skipped")),
        "no warning names w.webp".into(),
    );
    for mark in passwd_marks() {
        check(
            !log_text.contains(&mark),
            format!("the records show {mark:?}"),
        );
        check(!stderr.contains(&mark), format!("stderr shows {mark:?}"));
    }
    problems
}

#[test]
fn a_hostile_frames_folder_gets_error_records_in_bounded_memory() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let frames = tmp.path().join("frames");
    let good = common::demo_frames(&frames, 3, 7);
    for (name, _) in REFUSED {
        hostile(&frames, name);
    }
    hostile(&frames, "w.webp");
    let out = tmp.path().join("out");
    let (run, peak) = rgs_with_peak_rss(
        &[
            "run",
            "--profile",
            "profiles/patch-threshold.yaml",
            "--frames",
            frames.to_str().expect("utf-8"),
            "--out",
            out.to_str().expect("utf-8"),
        ],
        &tmp.path().join("rss"),
    );
    let stderr = String::from_utf8_lossy(&run.stderr).to_string();
    println!(
        "rgs run over the hostile folder: peak RSS {:.1} MiB",
        peak as f64 / MIB as f64
    );
    let log = out.join("decisions.jsonl");
    let log_text = std::fs::read_to_string(&log).unwrap_or_default();
    let mut problems = check_run(&records(&log), &log_text, &stderr, &good);
    if !run.status.success() {
        problems.push(format!(
            "rgs exited with {}: a refused frame must not stop the run",
            run.status
        ));
    }
    if peak >= 300 * MIB {
        problems.push(format!("peak RSS {} MiB, over 300 MiB", peak / MIB));
    }
    assert!(problems.is_empty(), "{problems:#?}\nstderr:\n{stderr}");
}

#[test]
fn a_watched_folder_refuses_the_same_entries() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let made = common::demo_frames(&tmp.path().join("made"), 2, 7);
    let frames = tmp.path().join("frames");
    std::fs::create_dir(&frames).expect("mkdir");
    let out = tmp.path().join("out");
    let log = out.join("decisions.jsonl");
    let child = rgs()
        .args([
            "run",
            "--live",
            "--profile",
            "profiles/patch-threshold.yaml",
            "--frames",
        ])
        .arg(&frames)
        .arg("--out")
        .arg(&out)
        .current_dir(repo_root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("rgs runs");
    // One entry at a time, each once the previous one has its record (a live run keeps
    // only the newest frame set when it falls behind).
    let wait_for = |n: usize| -> Result<(), String> {
        let t = Instant::now();
        while records(&log).len() < n {
            if t.elapsed() > Duration::from_secs(30) {
                return Err(format!("no record {n} within 30 s"));
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        Ok(())
    };
    let mut good = Vec::new();
    let mut n = 0;
    let mut problems = Vec::new();
    let mut fed = Ok(());
    for (i, (name, _)) in REFUSED.iter().enumerate() {
        if let Some(src) = made.get(i) {
            let dst = frames.join(src.file_name().expect("name"));
            std::fs::copy(src, &dst).expect("copy");
            good.push(dst);
            n += 1;
            fed = fed.and_then(|_| wait_for(n));
        }
        if i == 1 {
            hostile(&frames, "w.webp");
        }
        hostile(&frames, name);
        n += 1;
        fed = fed.and_then(|_| wait_for(n));
        if let Err(e) = &fed {
            problems.push(format!("after {name}: {e}"));
            break;
        }
    }
    std::fs::write(frames.join("STOP"), b"").expect("STOP");
    let run = child.wait_with_output().expect("rgs ends");
    let stderr = String::from_utf8_lossy(&run.stderr).to_string();
    if !run.status.success() {
        problems.push(format!("rgs exited with {}", run.status));
    }
    let log_text = std::fs::read_to_string(&log).unwrap_or_default();
    problems.extend(check_run(&records(&log), &log_text, &stderr, &good));
    assert!(problems.is_empty(), "{problems:#?}\nstderr:\n{stderr}");
}

#[test]
fn a_camera_may_allow_links_that_stay_inside_its_folder() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("frames");
    let good = common::demo_frames(&dir, 2, 7);
    // A camera that names its frames by links: one inside the folder, one out of it.
    std::os::unix::fs::symlink(&good[0], dir.join("link-inside.jpg")).expect("symlink");
    let outside = tmp.path().join("elsewhere.jpg");
    std::fs::copy(&good[1], &outside).expect("copy");
    std::os::unix::fs::symlink(&outside, dir.join("link-outside.jpg")).expect("symlink");
    let shipped = std::fs::read_to_string(repo_root().join("profiles/patch-threshold.yaml"))
        .expect("profile");
    // The shipped profile, its paths made absolute, its camera allowing links in its folder.
    let root = repo_root().join("profiles");
    let text = shipped
        .replace("../", &format!("{}/../", root.display()))
        .replace(
            "    side: centre\n",
            "    side: centre\n    symlinks: within-folder\n",
        );
    assert!(text.contains("symlinks: within-folder"), "{text}");
    let profile = tmp.path().join("links.yaml");
    std::fs::write(&profile, text).expect("write");
    let out = tmp.path().join("out");
    let o = rgs()
        .args(["run", "--progress", "never", "--profile"])
        .arg(&profile)
        .arg("--frames")
        .arg(&dir)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("rgs run");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{stderr}");
    let recs = records(&out.join("decisions.jsonl"));
    let outside_recs: Vec<_> = recs
        .iter()
        .filter(|r| {
            r["fail_safe_cause"]
                .as_str()
                .is_some_and(|c| c.contains("link-outside.jpg"))
        })
        .collect();
    assert_eq!(
        outside_recs.len(),
        1,
        "the link out of the folder is refused: {recs:?}"
    );
    assert!(
        outside_recs[0]["fail_safe_cause"]
            .as_str()
            .is_some_and(|c| c.contains("outside the folder")),
        "{outside_recs:?}"
    );
    assert_eq!(
        recs.iter().filter(|r| !r["analysis"].is_null()).count(),
        3,
        "two frames and the link inside the folder analysed: {recs:?}"
    );
}

/// Writes a ROS 2 bag of `messages` on `/down` (uncompressed chunks, one message each);
/// `raw` messages are `sensor_msgs/msg/Image`, the others `CompressedImage`.
fn write_bag(path: &Path, raw: bool, messages: &[Vec<u8>]) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).expect("create"));
    let opts = mcap::WriteOptions::new().compression(None);
    let mut w = mcap::Writer::with_options(f, opts).expect("writer");
    let schema = if raw {
        "sensor_msgs/msg/Image"
    } else {
        "sensor_msgs/msg/CompressedImage"
    };
    let s = w.add_schema(schema, "ros2msg", b"").expect("schema");
    let c = w
        .add_channel(s, "/down", "cdr", &Default::default())
        .expect("channel");
    for (i, m) in messages.iter().enumerate() {
        let t = (1_764_579_600_000 + i as u64 * 500) * 1_000_000;
        let header = mcap::records::MessageHeader {
            channel_id: c,
            sequence: i as u32,
            log_time: t,
            publish_time: t,
        };
        w.write_to_known_channel(&header, m).expect("write");
        w.flush().expect("flush");
    }
    w.finish().expect("finish");
}

/// A profile around the tiny model with one camera reading `/down` of `bag`.
fn bag_profile(dir: &Path, bag: &Path, out: &Path) -> PathBuf {
    use common::fixtures::{Setup, make_model, write_profile};
    let model = make_model(dir, "tiny");
    let camera = format!(
        "  - {{ id: down, side: centre, source: {{ mcap: {{ path: \"{}\", topic: /down }} }} }}",
        bag.display()
    );
    write_profile(dir, &Setup::new(model, camera, out.to_path_buf()))
}

fn cause(r: &Value) -> &str {
    r["fail_safe_cause"].as_str().unwrap_or("")
}

#[test]
fn a_damaged_bag_gets_error_records_and_its_intact_messages_are_decided() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let jpegs = common::demo_frames(&tmp.path().join("frames"), 8, 7);
    let messages: Vec<Vec<u8>> = jpegs
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let jpeg = std::fs::read(p).expect("frame");
            let t = 1_764_579_600_000 + i as i64 * 500;
            rgs_sources::encode_compressed_image(t, "down", "jpeg", &jpeg)
        })
        .collect();
    let bag = tmp.path().join("survey.mcap");
    write_bag(&bag, false, &messages);
    let mut bytes = std::fs::read(&bag).expect("bag");
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("a summary");
    let mut chunks: Vec<_> = summary.chunk_indexes.iter().collect();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    // The message record inside chunk `i`: the first 0x05 record after the chunk header.
    let message_record = |bytes: &[u8], i: usize| {
        let c = chunks[i].chunk_start_offset as usize;
        (c..c + 200)
            .find(|&j| bytes[j] == 0x05 && bytes[j + 9..j + 11] == [1, 0])
            .expect("the message record")
    };
    // Message 2: its CDR damaged (the format string claims 4 GiB).
    let m2 = message_record(&bytes, 2) + 9 + 22;
    let fmt = (m2..m2 + 64)
        .find(|&j| bytes[j..j + 5] == [5, 0, 0, 0, b'j'])
        .expect("the format string");
    bytes[fmt..fmt + 4].copy_from_slice(&0xffff_fff0u32.to_le_bytes());
    // Message 4: its record claims 1 GiB (refused on the claim, nothing allocated for it).
    let m4 = message_record(&bytes, 4);
    bytes[m4 + 1..m4 + 9].copy_from_slice(&(1u64 << 30).to_le_bytes());
    // And the bag cut short inside the last chunk.
    let last = chunks[7];
    bytes.truncate((last.chunk_start_offset + last.chunk_length / 2) as usize);
    std::fs::write(&bag, &bytes).expect("write");

    let out = tmp.path().join("out");
    let profile = bag_profile(tmp.path(), &bag, &out);
    let (run, peak) = rgs_with_peak_rss(
        &[
            "run",
            "--progress",
            "never",
            "--profile",
            profile.to_str().expect("utf-8"),
        ],
        &tmp.path().join("rss"),
    );
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(0), "{stderr}");
    println!("rgs run on the damaged bag: peak RSS {} MiB", peak / MIB);
    let recs = records(&out.join("decisions.jsonl"));
    let at = |i: usize| format!("{}#/down@{i}", bag.display());
    let analysed: Vec<usize> = (0..8)
        .filter(|i| {
            recs.iter()
                .any(|r| source(r) == at(*i) && r["analysis"].is_object())
        })
        .collect();
    assert_eq!(analysed, vec![0, 1, 3, 5, 6], "{recs:#?}");
    for (i, why) in [
        (2, "malformed CDR"),
        (4, "claims 1073741824 bytes"),
        (7, "cut short"),
    ] {
        let r = recs
            .iter()
            .find(|r| cause(r).contains(&at(i)))
            .unwrap_or_else(|| panic!("no record for message {i}: {recs:#?}"));
        assert!(
            cause(r).contains(why) && cause(r).contains(&format!("message {i} (log time")),
            "message {i}: {}",
            cause(r)
        );
        assert!(r["decision"]["fail_safe"] == true && r["decision"]["deploy"] == false);
    }
    assert_eq!(recs.len(), 8, "{recs:#?}");
    assert!(
        peak < 400 * MIB,
        "peak RSS {} MiB: the 1 GiB claim was allocated",
        peak / MIB
    );
}

#[test]
fn a_bag_of_large_messages_is_decided_in_memory_bounded_by_a_few_messages() {
    let tmp = tempfile::tempdir().expect("tempdir");
    // 1600 x 1600 rgb8: 7.7 MB a message.
    let (w, h) = (1600u32, 1600u32);
    let msg_bytes = u64::from(w * h * 3);
    let pixels: Vec<u8> = (0..w * h * 3).map(|i| (i % 251) as u8).collect();
    let message = |i: i64| {
        rgs_sources::encode_image(1_764_579_600_000 + i * 500, "down", w, h, "rgb8", &pixels)
    };
    let peak_of = |n: usize| {
        let dir = tmp.path().join(format!("n{n}"));
        std::fs::create_dir(&dir).expect("mkdir");
        let bag = dir.join("big.mcap");
        let msgs: Vec<Vec<u8>> = (0..n as i64).map(message).collect();
        write_bag(&bag, true, &msgs);
        drop(msgs);
        let out = dir.join("out");
        let profile = bag_profile(&dir, &bag, &out);
        let (run, peak) = rgs_with_peak_rss(
            &[
                "run",
                "--progress",
                "never",
                "--profile",
                profile.to_str().expect("utf-8"),
            ],
            &dir.join("rss"),
        );
        assert_eq!(
            run.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let recs = records(&out.join("decisions.jsonl"));
        assert_eq!(recs.len(), n);
        assert!(recs.iter().all(|r| r["analysis"].is_object()), "{recs:#?}");
        let size = std::fs::metadata(&bag).expect("bag").len();
        std::fs::remove_file(&bag).expect("rm");
        (peak, size)
    };
    let mib = |b: u64| b / MIB;
    let (one, _) = peak_of(1);
    let (eight, _) = peak_of(8);
    let (many, size) = peak_of(24);
    println!(
        "peak RSS: 1 message {} MiB, 8 messages {} MiB, 24 messages ({} MiB bag) {} MiB",
        mib(one),
        mib(eight),
        mib(size),
        mib(many)
    );
    // What is in memory is the decode pipeline's few messages in flight, whatever the
    // bag's length: 16 more messages (123 MB) add less than half their worth (18 MiB
    // here; the bound leaves room for the allocator). Collected first, they would all be
    // held at once.
    assert!(
        many < eight + 8 * msg_bytes,
        "peak RSS {} MiB for 24 messages, {} MiB for 8: the bag is held, not streamed",
        mib(many),
        mib(eight)
    );
    assert!(
        many < one + 10 * msg_bytes,
        "peak RSS {} MiB for 24 messages, {} MiB for one: more than 10 messages more",
        mib(many),
        mib(one)
    );
}
