//! Frame sources: a ROS 2 bag written here with the mcap crate, list files, watched
//! folders.

use rgs_survey::frames::{self, Payload, Watch};
use std::collections::BTreeMap;
use std::time::Duration;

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
            let data = frames::encode_compressed_image(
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
            let raw = frames::encode_image(t + 5, "starboard", 2, 2, "rgb8", &[i as u8; 12]);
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
    let port = frames::mcap("port", &bag, "/port/image/compressed").expect("port frames");
    assert_eq!(port.len(), 3);
    assert_eq!(port[1].timestamp_ms, Some(1_700_000_000_200));
    assert_eq!(
        port[2].payload,
        Payload::Encoded {
            format: "jpeg".into(),
            bytes: vec![0xff, 0xd8, 2, 0xff, 0xd9]
        }
    );
    let stbd = frames::mcap("starboard", &bag, "/starboard/image_raw").expect("starboard frames");
    assert!(
        matches!(&stbd[0].payload, Payload::Raw { width: 2, height: 2, encoding, step: 6, data } if encoding == "rgb8" && data.len() == 12)
    );

    let sets =
        frames::match_frame_sets(&["port".into(), "starboard".into()], vec![port, stbd], 50.0);
    assert_eq!(sets.len(), 3);
    assert!(
        sets.iter()
            .all(|s| s.frames.len() == 2 && s.missing.is_empty())
    );

    let err = frames::mcap("port", &bag, "/bow/image").expect_err("no such topic");
    assert!(
        err.to_string().contains("/port/image/compressed"),
        "lists the topics: {err}"
    );
    std::fs::write(dir.path().join("junk.mcap"), b"not a bag").expect("write");
    let err = frames::mcap("port", &dir.path().join("junk.mcap"), "/x").expect_err("junk");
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
        "# survey 3\nf/b.jpg\n\nf/a.jpg\n",
    )
    .expect("write");
    let fr = frames::list("down", &dir.path().join("frames.txt")).expect("list");
    assert_eq!(fr.len(), 2);
    assert!(fr[0].source.ends_with("f/b.jpg"), "kept in listed order");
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
    let mut w = Watch::new("down", dir.path(), Duration::from_millis(1200));
    let mut got = Vec::new();
    while let Some(f) = w.next_frame().expect("watch") {
        got.push(f.source);
    }
    writer.join().expect("writer");
    assert_eq!(got.len(), 3, "{got:?}");
    assert!(got[0].ends_with("f0.jpg"));
}
