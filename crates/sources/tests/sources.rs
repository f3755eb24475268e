//! Frame sources: a ROS 2 bag written here with the mcap crate, list files, folders and
//! watched folders with what they refuse (symbolic links, FIFOs, directories, files over
//! the size limit) and skip (other extensions).

use rgs_frames::{self as frames, FolderOptions, Frame, Payload, Refusal, Symlinks};
use rgs_sources::Watch;
use rgs_sources::WatchBackend;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

const MAX: u64 = 128 << 20;

/// The shipped profile's frame limits.
const LIMITS: rgs_sources::FrameLimits = rgs_sources::FrameLimits {
    max_bytes: MAX,
    max_pixels: 64_000_000,
};

fn bag_frames(camera: &str, bag: &Path, topic: &str) -> Result<Vec<Frame>, frames::SourceError> {
    rgs_sources::mcap(camera, bag, topic, &LIMITS)
}

/// A bag frame's message, read (as a run reads it when the frame is analysed).
fn read(f: &Frame) -> Payload {
    match &f.payload {
        Payload::Deferred(m) => m.read().unwrap_or_else(|e| panic!("{}: {e}", f.source)),
        p => panic!("{}: not a bag message: {p:?}", f.source),
    }
}

#[test]
fn mcap_bag_with_compressed_and_raw_image_topics() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bag = dir.path().join("survey.mcap");
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&bag).expect("create"));
        let mut w = mcap::Writer::new(f).expect("writer");
        let cs = w
            .add_schema(
                "sensor_msgs/msg/CompressedImage",
                "ros2msg",
                b"std_msgs/Header header\nstring format\nuint8[] data\n",
            )
            .expect("schema");
        let rs = w
            .add_schema("sensor_msgs/msg/Image", "ros2msg", b"std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n")
            .expect("schema");
        let port = w
            .add_channel(cs, "/port/image/compressed", "cdr", &BTreeMap::new())
            .expect("channel");
        let stbd = w
            .add_channel(rs, "/starboard/image_raw", "cdr", &BTreeMap::new())
            .expect("channel");
        for i in 0..3u32 {
            let t = 1_700_000_000_000 + i64::from(i) * 200;
            let data = rgs_sources::encode_compressed_image(
                t,
                "port",
                "jpeg",
                &[0xff, 0xd8, i as u8, 0xff, 0xd9],
            );
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: port,
                    sequence: i,
                    log_time: t as u64 * 1_000_000,
                    publish_time: t as u64 * 1_000_000,
                },
                &data,
            )
            .expect("write");
            let raw = rgs_sources::encode_image(t + 5, "starboard", 2, 2, "rgb8", &[i as u8; 12]);
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: stbd,
                    sequence: i,
                    log_time: (t + 5) as u64 * 1_000_000,
                    publish_time: 0,
                },
                &raw,
            )
            .expect("write");
        }
        w.finish().expect("finish");
    }
    let port = bag_frames("port", &bag, "/port/image/compressed").expect("port frames");
    assert_eq!(port.len(), 3);
    assert_eq!(port[1].timestamp_ms, Some(1_700_000_000_200));
    assert_eq!(
        read(&port[2]),
        Payload::Encoded {
            format: "jpeg".into(),
            bytes: vec![0xff, 0xd8, 2, 0xff, 0xd9]
        }
    );
    let stbd = bag_frames("starboard", &bag, "/starboard/image_raw").expect("starboard frames");
    assert!(
        matches!(&read(&stbd[0]), Payload::Raw { width: 2, height: 2, encoding, step: 6, data } if encoding == "rgb8" && data.len() == 12)
    );

    let sets =
        frames::match_frame_sets(&["port".into(), "starboard".into()], vec![port, stbd], 50.0);
    assert_eq!(sets.len(), 3);
    assert!(
        sets.iter()
            .all(|s| s.frames.len() == 2 && s.missing.is_empty())
    );

    let err = bag_frames("port", &bag, "/bow/image").expect_err("no such topic");
    assert!(
        err.to_string().contains("/port/image/compressed"),
        "lists the topics: {err}"
    );
    std::fs::write(dir.path().join("junk.mcap"), b"not a bag").expect("write");
    let err = bag_frames("port", &dir.path().join("junk.mcap"), "/x").expect_err("junk");
    assert!(
        err.to_string().contains("not a readable MCAP file"),
        "{err}"
    );
}

#[test]
fn list_file_paths_are_relative_to_the_list() {
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::create_dir(dir.path().join("f")).expect("mkdir");
    std::fs::write(
        dir.path().join("frames.txt"),
        "# survey 3\nf/b.jpg\n\nf/a.jpg\nf/missing.jpg\n",
    )
    .expect("write");
    std::fs::write(dir.path().join("f/a.jpg"), [0xFF, 0xD8, 0xFF, 0xD9]).expect("write");
    std::fs::write(dir.path().join("f/b.jpg"), [0xFF, 0xD8, 0xFF, 0xD9]).expect("write");
    let fr = frames::list(
        "down",
        &dir.path().join("frames.txt"),
        &FolderOptions::new(MAX),
    )
    .expect("list");
    assert_eq!(fr.len(), 3);
    assert!(fr[0].source.ends_with("f/b.jpg"), "kept in listed order");
    assert_eq!(fr[1].payload, Payload::File(dir.path().join("f/a.jpg")));
    assert!(
        matches!(&fr[2].payload, Payload::Refused { reason: Refusal::Unreadable { reason } } if reason.contains("No such file")),
        "{:?}",
        fr[2]
    );
}

fn mkfifo(p: &Path) {
    let st = std::process::Command::new("mkfifo")
        .arg(p)
        .status()
        .expect("mkfifo runs");
    assert!(st.success(), "mkfifo {}", p.display());
}

/// A sparse file of `len` bytes that starts with `magic`.
fn sparse(p: &Path, magic: &[u8], len: u64) {
    let mut f = std::fs::File::create(p).expect("create");
    f.write_all(magic).expect("write");
    f.set_len(len).expect("set_len");
}

fn refusal(frames: &[Frame], name: &str) -> Option<Refusal> {
    let f = frames
        .iter()
        .find(|f| Path::new(&f.source).file_name().is_some_and(|n| n == name))
        .unwrap_or_else(|| panic!("no frame for {name}: {frames:?}"));
    match &f.payload {
        Payload::Refused { reason } => Some(reason.clone()),
        _ => None,
    }
}

/// What every file source is tried on: a frame, a big sparse file, a link to outside, a
/// link inside, a FIFO, a directory, a `.webp` and a `.txt`.
fn hostile_folder(dir: &Path) {
    // a JPEG with EXIF (DateTime 2020:01:02 03:04:05 in IFD0, big-endian)
    let mut tiff = b"MM\0*\0\0\0\x08\0\x01\x01\x32\0\x02\0\0\0\x14\0\0\0\x1a\0\0\0\0".to_vec();
    tiff.extend(b"2020:01:02 03:04:05\0");
    let mut jpeg = vec![0xFF, 0xD8, 0xFF, 0xE1];
    jpeg.extend((tiff.len() as u16 + 8).to_be_bytes());
    jpeg.extend(b"Exif\0\0");
    jpeg.extend(tiff);
    jpeg.extend([0xFF, 0xD9]);
    std::fs::write(dir.join("a.jpg"), &jpeg).expect("write");
    sparse(
        &dir.join("big.jpg"),
        &[0xFF, 0xD8, 0xFF, 0xE1, 0xFF, 0xFF],
        3 << 29,
    );
    sparse(&dir.join("big.tif"), b"II*\0\x08\0\0\0", 3 << 29);
    std::os::unix::fs::symlink("/etc/passwd", dir.join("x.jpg")).expect("symlink");
    std::os::unix::fs::symlink("a.jpg", dir.join("inside.jpg")).expect("symlink");
    mkfifo(&dir.join("y.jpg"));
    std::fs::create_dir(dir.join("z.jpg")).expect("mkdir");
    std::fs::write(dir.join("w.webp"), b"RIFF\0\0\0\0WEBP").expect("write");
    std::fs::write(dir.join("notes.txt"), b"root:x:0:0").expect("write");
}

#[test]
fn folder_refuses_links_fifos_directories_and_big_files_before_reading() {
    let dir = tempfile::tempdir().expect("tempdir");
    hostile_folder(dir.path());
    let fr = frames::folder("down", dir.path(), &FolderOptions::new(MAX)).expect("folder");
    // every entry with a frame extension has a frame; .webp and .txt are skipped
    assert_eq!(fr.len(), 7, "{fr:?}");
    assert_eq!(refusal(&fr, "a.jpg"), None);
    assert_eq!(
        fr[0].timestamp_ms,
        Some(1_577_934_245_000),
        "the timed frame first"
    );
    for big in ["big.jpg", "big.tif"] {
        assert_eq!(
            refusal(&fr, big),
            Some(Refusal::TooLarge {
                bytes: 3 << 29,
                max: MAX
            })
        );
    }
    assert_eq!(refusal(&fr, "x.jpg"), Some(Refusal::Symlink));
    assert_eq!(refusal(&fr, "inside.jpg"), Some(Refusal::Symlink));
    assert_eq!(
        refusal(&fr, "y.jpg"),
        Some(Refusal::NotRegular { kind: "FIFO" })
    );
    assert_eq!(
        refusal(&fr, "z.jpg"),
        Some(Refusal::NotRegular { kind: "directory" })
    );

    // links that stay inside the folder, when allowed
    let within = FolderOptions {
        symlinks: Symlinks::WithinFolder,
        ..FolderOptions::new(MAX)
    };
    let fr = frames::folder("down", dir.path(), &within).expect("folder");
    assert_eq!(refusal(&fr, "inside.jpg"), None);
    assert!(
        matches!(refusal(&fr, "x.jpg"), Some(Refusal::SymlinkOutside { target, .. }) if target == Path::new("/etc/passwd")),
        "{fr:?}"
    );
    let inside = fr
        .iter()
        .find(|f| f.source.ends_with("inside.jpg"))
        .expect("inside");
    assert_eq!(inside.timestamp_ms, Some(1_577_934_245_000));

    // the same rules in a list file
    std::fs::write(
        dir.path().join("frames.txt"),
        "a.jpg\nbig.jpg\nx.jpg\ny.jpg\nz.jpg\n",
    )
    .expect("write");
    let fr = frames::list(
        "down",
        &dir.path().join("frames.txt"),
        &FolderOptions::new(MAX),
    )
    .expect("list");
    assert_eq!(fr.len(), 5);
    assert!(!fr[0].is_refused());
    assert!(fr[1..].iter().all(Frame::is_refused), "{fr:?}");
}

#[test]
fn read_frame_refuses_a_link_swapped_in_after_listing() {
    let dir = tempfile::tempdir().expect("tempdir");
    hostile_folder(dir.path());
    let fr = frames::folder("down", dir.path(), &FolderOptions::new(MAX)).expect("folder");
    let Payload::File(a) = &fr[0].payload else {
        panic!("{:?}", fr[0])
    };
    let mut buf = Vec::new();
    frames::read_frame(a, MAX, &mut buf).expect("read");
    assert!(buf.starts_with(&[0xFF, 0xD8]));
    std::fs::remove_file(a).expect("rm");
    std::os::unix::fs::symlink("/etc/passwd", a).expect("symlink");
    assert_eq!(frames::read_frame(a, MAX, &mut buf), Err(Refusal::Symlink));
    assert!(buf.is_empty() || buf.starts_with(&[0xFF, 0xD8]));
    // a file that grew past the limit after listing
    std::fs::remove_file(a).expect("rm");
    sparse(a, &[0xFF, 0xD8], 1000);
    assert_eq!(
        frames::read_frame(a, 999, &mut buf),
        Err(Refusal::TooLarge {
            bytes: 1000,
            max: 999
        })
    );
}

#[test]
fn watched_folder_refuses_the_same_entries() {
    let dir = tempfile::tempdir().expect("tempdir");
    hostile_folder(dir.path());
    let mut w = Watch::new(
        "down",
        dir.path(),
        Duration::from_millis(500),
        FolderOptions::new(MAX),
    );
    let mut got = Vec::new();
    while let Some(f) = w.next_frame().expect("watch") {
        got.push(f);
    }
    assert_eq!(got.len(), 7, "{got:?}");
    assert_eq!(refusal(&got, "a.jpg"), None);
    assert_eq!(refusal(&got, "x.jpg"), Some(Refusal::Symlink));
    assert_eq!(
        refusal(&got, "y.jpg"),
        Some(Refusal::NotRegular { kind: "FIFO" })
    );
    assert!(matches!(
        refusal(&got, "big.jpg"),
        Some(Refusal::TooLarge { .. })
    ));
}

#[test]
fn watched_folder_takes_complete_frames_and_stops_when_idle() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path().to_path_buf();
    let writer = std::thread::spawn(move || {
        for i in 0..3 {
            std::fs::write(d.join(format!("f{i}.jpg")), vec![1u8; 100 + i]).expect("write");
            std::thread::sleep(Duration::from_millis(250));
        }
    });
    let mut w = Watch::new(
        "down",
        dir.path(),
        Duration::from_millis(1200),
        FolderOptions::new(MAX),
    );
    let mut got = Vec::new();
    while let Some(f) = w.next_frame().expect("watch") {
        got.push(f.source);
    }
    writer.join().expect("writer");
    assert_eq!(got.len(), 3, "{got:?}");
    assert!(got[0].ends_with("f0.jpg"));
}

/// Writes a bag of one CompressedImage topic, `/cam`, whose messages are written in the order
/// given, with `(log time ms, marker byte)` each, and a `/other` topic between them.
fn bag_out_of_order(path: &Path, opts: mcap::WriteOptions, messages: &[(u64, u8)]) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).expect("create"));
    let mut w = mcap::Writer::with_options(f, opts).expect("writer");
    let s = w
        .add_schema("sensor_msgs/msg/CompressedImage", "ros2msg", b"")
        .expect("schema");
    let o = w
        .add_schema("std_msgs/msg/String", "ros2msg", b"")
        .expect("schema");
    let cam = w
        .add_channel(s, "/cam", "cdr", &BTreeMap::new())
        .expect("channel");
    let other = w
        .add_channel(o, "/other", "cdr", &BTreeMap::new())
        .expect("channel");
    for (i, (t, marker)) in messages.iter().enumerate() {
        // header stamp 0: the frame time is the log time
        let data = rgs_sources::encode_compressed_image(0, "cam", "jpeg", &[0xff, 0xd8, *marker]);
        let header = |channel_id, log_time| mcap::records::MessageHeader {
            channel_id,
            sequence: i as u32,
            log_time,
            publish_time: log_time,
        };
        w.write_to_known_channel(&header(cam, t * 1_000_000), &data)
            .expect("write");
        // not CDR at all: it must never be decoded
        w.write_to_known_channel(&header(other, (t + 1) * 1_000_000), b"\x07junk")
            .expect("write");
    }
    w.finish().expect("finish");
}

#[test]
fn mcap_frames_come_in_log_time_order_whatever_the_write_order() {
    let dir = tempfile::tempdir().expect("tempdir");
    // written out of log-time order, with two ties (30: markers 3 then 4; 10: 1 then 2)
    let messages = [(30, 3), (10, 1), (50, 6), (30, 4), (10, 2), (40, 5)];
    let layouts = [
        ("chunked", mcap::WriteOptions::new()),
        (
            "a chunk per message",
            mcap::WriteOptions::new().chunk_size(Some(16)),
        ),
        ("unchunked", mcap::WriteOptions::new().use_chunks(false)),
        (
            "no summary",
            mcap::WriteOptions::new()
                .emit_summary_records(false)
                .emit_statistics(false)
                .emit_chunk_indexes(false)
                .emit_message_indexes(false)
                .emit_summary_offsets(false),
        ),
    ];
    for (name, opts) in layouts {
        let bag = dir.path().join(format!("{}.mcap", name.replace(' ', "-")));
        bag_out_of_order(&bag, opts, &messages);
        let fr = bag_frames("cam", &bag, "/cam").unwrap_or_else(|e| panic!("{name}: {e}"));
        let got: Vec<(Option<i64>, u8)> = fr
            .iter()
            .map(|f| match read(f) {
                Payload::Encoded { bytes, .. } => (f.timestamp_ms, bytes[2]),
                p => panic!("{name}: {p:?}"),
            })
            .collect();
        assert_eq!(
            got,
            vec![
                (Some(10), 1),
                (Some(10), 2),
                (Some(30), 3),
                (Some(30), 4),
                (Some(40), 5),
                (Some(50), 6)
            ],
            "{name}"
        );
        assert!(
            fr[3].source.ends_with("#/cam@3"),
            "{name}: {}",
            fr[3].source
        );
        let err = bag_frames("cam", &bag, "/bow").expect_err("no such topic");
        assert!(
            err.to_string()
                .ends_with("no topic `/bow` (topics: /cam, /other)"),
            "{name}: {err}"
        );
        // the other topic is there, but is no image topic
        let err = bag_frames("cam", &bag, "/other").expect_err("not images");
        assert!(
            matches!(&err, frames::SourceError::Message { index: 0, message, .. } if message.contains("std_msgs/msg/String")),
            "{name}: {err}"
        );
    }
}

#[test]
fn a_big_bag_gives_only_its_topic_and_a_bad_message_by_its_log_time_index() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bag = dir.path().join("big.mcap");
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&bag).expect("create"));
        let opts = mcap::WriteOptions::new().compression(None);
        let mut w = mcap::Writer::with_options(f, opts).expect("writer");
        let s = w
            .add_schema("sensor_msgs/msg/CompressedImage", "ros2msg", b"")
            .expect("schema");
        let o = w
            .add_schema("sensor_msgs/msg/PointCloud2", "ros2msg", b"")
            .expect("schema");
        let cam = w
            .add_channel(s, "/cam", "cdr", &BTreeMap::new())
            .expect("channel");
        let lidar = w
            .add_channel(o, "/lidar", "cdr", &BTreeMap::new())
            .expect("channel");
        let cloud = vec![0x5a; 1 << 20];
        for i in 0..40u64 {
            let header = |channel_id, log_time| mcap::records::MessageHeader {
                channel_id,
                sequence: i as u32,
                log_time,
                publish_time: log_time,
            };
            w.write_to_known_channel(&header(lidar, i * 1_000_000), &cloud)
                .expect("write");
            if i % 10 == 5 {
                // The camera's messages: at 5, 15, 39 (written at i = 25) and 25 (written
                // last, truncated): the truncated one is the third in log-time order.
                let (at, cut) = match i {
                    25 => (39, false),
                    35 => (25, true),
                    _ => (i, false),
                };
                let mut data = rgs_sources::encode_compressed_image(0, "cam", "jpeg", &[1, 2, 3]);
                if cut {
                    data.truncate(data.len() - 2);
                }
                w.write_to_known_channel(&header(cam, at * 1_000_000), &data)
                    .expect("write");
            }
        }
        w.finish().expect("finish");
    }
    assert!(std::fs::metadata(&bag).expect("bag").len() > 40 << 20);
    // The truncated message is the third in log-time order: an error frame of its own,
    // named by its index and log time; the others are frames.
    let fr = bag_frames("cam", &bag, "/cam").expect("frames");
    assert_eq!(fr.len(), 4);
    assert!(fr[2].source.ends_with("#/cam@2"), "{}", fr[2].source);
    let Payload::Refused { reason } = &fr[2].payload else {
        panic!("{:?}", fr[2].payload)
    };
    let why = reason.to_string();
    assert!(why.contains("message 2 (log time 25 ms)"), "{why}");
    assert_eq!(fr[2].timestamp_ms, Some(25));
    for i in [0, 1, 3] {
        assert!(matches!(read(&fr[i]), Payload::Encoded { .. }));
    }
    let fr = bag_frames("lidar", &bag, "/cam").map(|f| f.len());
    assert_eq!(fr.ok(), Some(4));
}

#[test]
fn a_frame_written_in_pieces_is_taken_once_complete() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path().to_path_buf();
    let pieces: Vec<Vec<u8>> = vec![
        vec![0xFF, 0xD8],
        vec![7; 5000],
        vec![8; 3000],
        vec![0xFF, 0xD9],
    ];
    let whole: Vec<u8> = pieces.concat();
    // (the idle time counts from the last frame, not from the last write)
    let mut w = Watch::new(
        "down",
        dir.path(),
        Duration::from_secs(3),
        FolderOptions::new(MAX),
    );
    let writer = std::thread::spawn(move || {
        let mut f = std::fs::File::create(d.join("slow.jpg")).expect("create");
        for p in pieces {
            f.write_all(&p).expect("write");
            f.flush().expect("flush");
            // longer than the settle times: only the close says it is complete
            std::thread::sleep(Duration::from_millis(400));
        }
        drop(f);
        Instant::now()
    });
    let mut got = Vec::new();
    while let Some(f) = w.next_frame().expect("watch") {
        got.push((f, Instant::now()));
    }
    let closed = writer.join().expect("writer");
    assert_eq!(w.backend(), Some(WatchBackend::Events));
    assert_eq!(got.len(), 1, "taken once: {got:?}");
    let (f, at) = &got[0];
    assert!(*at >= closed, "taken before the writer closed it");
    let Payload::File(p) = &f.payload else {
        panic!("{f:?}")
    };
    let mut buf = Vec::new();
    frames::read_frame(p, MAX, &mut buf).expect("read");
    assert_eq!(buf, whole, "complete");
}

#[test]
fn a_frame_moved_into_the_folder_is_taken_and_a_stop_file_ends_the_watch() {
    let dir = tempfile::tempdir().expect("tempdir");
    let elsewhere = tempfile::tempdir().expect("tempdir");
    let d = dir.path().to_path_buf();
    let e = elsewhere.path().to_path_buf();
    let writer = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(100));
        std::fs::write(e.join("m.jpg"), [0xFF, 0xD8, 0xFF, 0xD9]).expect("write");
        std::fs::rename(e.join("m.jpg"), d.join("m.jpg")).expect("rename");
        // written under another name, then renamed within the folder
        std::fs::write(d.join("n.part"), [0xFF, 0xD8, 0xFF, 0xD9]).expect("write");
        std::fs::rename(d.join("n.part"), d.join("n.jpg")).expect("rename");
        std::thread::sleep(Duration::from_millis(600));
        std::fs::write(d.join("STOP"), b"").expect("STOP");
    });
    let start = Instant::now();
    let mut w = Watch::new(
        "down",
        dir.path(),
        Duration::from_secs(20),
        FolderOptions::new(MAX),
    );
    let mut got = Vec::new();
    while let Some(f) = w.next_frame().expect("watch") {
        got.push(f.source);
    }
    writer.join().expect("writer");
    assert!(start.elapsed() < Duration::from_secs(10), "STOP ended it");
    assert_eq!(got.len(), 2, "{got:?}");
    assert!(
        got[0].ends_with("m.jpg") && got[1].ends_with("n.jpg"),
        "{got:?}"
    );
}

#[test]
fn the_polling_watch_takes_the_same_frames_and_refuses_the_same_entries() {
    let dir = tempfile::tempdir().expect("tempdir");
    hostile_folder(dir.path());
    let d = dir.path().to_path_buf();
    let writer = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(300));
        for i in 0..3 {
            let mut f = std::fs::File::create(d.join(format!("f{i}.jpg"))).expect("create");
            // in pieces, faster than the polls
            for _ in 0..4 {
                f.write_all(&[1u8; 50]).expect("write");
                std::thread::sleep(Duration::from_millis(10));
            }
            drop(f);
            std::thread::sleep(Duration::from_millis(300));
        }
    });
    let mut w = Watch::new(
        "down",
        dir.path(),
        Duration::from_millis(1200),
        FolderOptions::new(MAX),
    )
    .polling();
    let mut got = Vec::new();
    while let Some(f) = w.next_frame().expect("watch") {
        got.push(f);
    }
    writer.join().expect("writer");
    assert_eq!(w.backend(), Some(WatchBackend::Polling));
    assert_eq!(got.len(), 10, "{got:?}");
    assert_eq!(refusal(&got, "x.jpg"), Some(Refusal::Symlink));
    assert_eq!(
        refusal(&got, "y.jpg"),
        Some(Refusal::NotRegular { kind: "FIFO" })
    );
    assert_eq!(
        refusal(&got, "z.jpg"),
        Some(Refusal::NotRegular { kind: "directory" })
    );
    assert!(matches!(
        refusal(&got, "big.tif"),
        Some(Refusal::TooLarge { .. })
    ));
    let new: Vec<&Frame> = got
        .iter()
        .filter(|f| {
            Path::new(&f.source)
                .file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('f'))
        })
        .collect();
    assert_eq!(new.len(), 3, "{got:?}");
    for f in new {
        let Payload::File(p) = &f.payload else {
            panic!("{f:?}")
        };
        assert_eq!(std::fs::metadata(p).expect("frame").len(), 200, "complete");
    }
}

#[test]
fn a_watch_ends_after_idle_without_a_new_frame() {
    let dir = tempfile::tempdir().expect("tempdir");
    for poll in [false, true] {
        let start = Instant::now();
        let mut w = Watch::new(
            "down",
            dir.path(),
            Duration::from_millis(400),
            FolderOptions::new(MAX),
        );
        if poll {
            w = w.polling();
        }
        assert_eq!(w.next_frame().expect("watch"), None);
        let took = start.elapsed();
        assert!(
            took >= Duration::from_millis(400) && took < Duration::from_secs(3),
            "poll {poll}: {took:?}"
        );
        // an empty file is not a frame, and keeps nothing waiting
        std::fs::write(dir.path().join(format!("empty-{poll}.jpg")), b"").expect("write");
        let start = Instant::now();
        assert_eq!(w.next_frame().expect("watch"), None, "poll {poll}");
        assert!(start.elapsed() < Duration::from_millis(300), "already idle");
    }
    let missing = dir.path().join("none");
    let mut w = Watch::new(
        "down",
        &missing,
        Duration::from_millis(100),
        FolderOptions::new(MAX),
    );
    let err = w.next_frame().expect_err("no folder");
    assert!(err.to_string().contains("No such file"), "{err}");
}

/// Damaged bags: cut short, a damaged message or chunk, a record claiming 1 GiB.
#[path = "sources_bag/damage.rs"]
mod damage;
