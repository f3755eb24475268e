//! A bag cut short mid-chunk, a damaged message or chunk in the middle, a record that
//! claims 1 GiB, a message over the frame limits: each is an error frame naming the bag,
//! the topic, the byte or the message and its log time, and every intact message is read.

use super::{bag_frames, read};
use rgs_frames::{Frame, Payload};
use std::collections::BTreeMap;
use std::path::Path;

/// A bag of `n` camera messages (`/cam`, CompressedImage, marker bytes `CAM<i>` in each)
/// written with `opts`, each message in a chunk of its own when chunked.
fn damage_bag(n: u8, opts: mcap::WriteOptions) -> Vec<u8> {
    let mut w = mcap::Writer::with_options(std::io::Cursor::new(Vec::new()), opts).expect("writer");
    let s = w
        .add_schema("sensor_msgs/msg/CompressedImage", "ros2msg", b"")
        .expect("schema");
    let cam = w
        .add_channel(s, "/cam", "cdr", &BTreeMap::new())
        .expect("channel");
    for i in 0..n {
        let t = 1000 + u64::from(i) * 100;
        let mut img = vec![0xff, 0xd8];
        img.extend_from_slice(format!("CAM{i}").as_bytes());
        img.extend(std::iter::repeat_n(i, 2000));
        let data = rgs_sources::encode_compressed_image(t as i64, "cam", "jpeg", &img);
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: cam,
                sequence: u32::from(i),
                log_time: t * 1_000_000,
                publish_time: t * 1_000_000,
            },
            &data,
        )
        .expect("write");
        w.flush().expect("flush");
    }
    w.finish().expect("finish");
    w.into_inner().into_inner()
}

fn find(hay: &[u8], needle: &[u8]) -> usize {
    hay.windows(needle.len())
        .position(|w| w == needle)
        .unwrap_or_else(|| panic!("{needle:?} not in the bag"))
}

/// The marker of each frame that reads (`Some(i)`), or `None` for an error frame, with the
/// error frames' reasons.
fn outcome(fr: &[Frame]) -> (Vec<Option<u8>>, Vec<String>) {
    let mut errors = Vec::new();
    let got = fr
        .iter()
        .map(|f| match &f.payload {
            Payload::Refused { reason } => {
                errors.push(format!("{}: {reason}", f.source));
                None
            }
            _ => match read(f) {
                Payload::Encoded { bytes, .. } => Some(bytes[5] - b'0'),
                p => panic!("{p:?}"),
            },
        })
        .collect();
    (got, errors)
}

fn write_bag(dir: &Path, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("write bag");
    p
}

#[test]
fn a_bag_cut_short_mid_chunk_gives_its_intact_messages_and_an_error_frame() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (name, opts) in [
        ("plain", mcap::WriteOptions::new().compression(None)),
        ("zstd", mcap::WriteOptions::new()),
    ] {
        let bag = damage_bag(6, opts);
        let summary = mcap::Summary::read(&bag)
            .expect("summary")
            .expect("a summary");
        let c = &summary.chunk_indexes[3];
        let cut = (c.chunk_start_offset + c.chunk_length / 2) as usize;
        let p = write_bag(dir.path(), &format!("{name}.mcap"), &bag[..cut]);
        let fr = bag_frames("cam", &p, "/cam").unwrap_or_else(|e| panic!("{name}: {e}"));
        let (got, errors) = outcome(&fr);
        assert_eq!(
            got,
            vec![Some(0), Some(1), Some(2), None],
            "{name}: {errors:?}"
        );
        assert_eq!(errors.len(), 1, "{name}: {errors:?}");
        assert!(
            errors[0].contains(&format!("{}#/cam", p.display()))
                && errors[0].contains(&format!("chunk at byte {}", c.chunk_start_offset))
                && errors[0].contains("cut short"),
            "{name}: {errors:?}"
        );
    }
}

#[test]
fn a_damaged_message_or_chunk_in_the_middle_is_an_error_frame_and_the_rest_are_read() {
    let dir = tempfile::tempdir().expect("tempdir");
    // A message whose CDR is damaged (its format string claims 4 GiB), uncompressed.
    let mut bag = damage_bag(7, mcap::WriteOptions::new().compression(None));
    let at = find(&bag, b"CAM3");
    // the data: ... format "jpeg\0" (len 5), pad, u32 len, 0xff 0xd8, "CAM3"
    let format_len = find(&bag[at - 40..at], &[5, 0, 0, 0, b'j']) + at - 40;
    bag[format_len..format_len + 4].copy_from_slice(&0xffff_fff0u32.to_le_bytes());
    let p = write_bag(dir.path(), "cdr.mcap", &bag);
    let (got, errors) = outcome(&bag_frames("cam", &p, "/cam").expect("frames"));
    assert_eq!(
        got,
        vec![Some(0), Some(1), Some(2), None, Some(4), Some(5), Some(6)],
        "{errors:?}"
    );
    assert!(
        errors[0].contains("#/cam@3: cannot be read: message 3 (log time 1300 ms): malformed CDR"),
        "{errors:?}"
    );

    // A compressed chunk whose bytes are damaged.
    let bag = damage_bag(7, mcap::WriteOptions::new());
    let summary = mcap::Summary::read(&bag)
        .expect("summary")
        .expect("a summary");
    let c = &summary.chunk_indexes[3];
    let mut bad = bag.clone();
    let from = (c.chunk_start_offset + c.chunk_length - 40) as usize;
    for b in &mut bad[from..from + 30] {
        *b ^= 0x5a;
    }
    let p = write_bag(dir.path(), "zstd.mcap", &bad);
    let (got, errors) = outcome(&bag_frames("cam", &p, "/cam").expect("frames"));
    assert_eq!(got.iter().flatten().count(), 6, "{got:?} {errors:?}");
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(!got.contains(&Some(3)), "{got:?}");

    // A message record inside an uncompressed chunk that claims 1 GiB: refused on its
    // claimed length (nothing allocated for it); the chunks after it are read.
    let mut bag = damage_bag(7, mcap::WriteOptions::new().compression(None));
    let summary = mcap::Summary::read(&bag)
        .expect("summary")
        .expect("a summary");
    let c = &summary.chunk_indexes[3];
    let at = find(&bag[c.chunk_start_offset as usize..], &[0x05]) + c.chunk_start_offset as usize;
    // the first message opcode after the chunk's header: its length follows
    let at = find(&bag[at..], b"CAM3") + at;
    let rec = (c.chunk_start_offset as usize..at)
        .rev()
        .find(|i| bag[*i] == 0x05 && bag[i + 9] == 1 && bag[i + 10] == 0)
        .expect("the message record");
    bag[rec + 1..rec + 9].copy_from_slice(&(1u64 << 30).to_le_bytes());
    let p = write_bag(dir.path(), "claim.mcap", &bag);
    let (got, errors) = outcome(&bag_frames("cam", &p, "/cam").expect("frames"));
    assert_eq!(
        got,
        vec![Some(0), Some(1), Some(2), None, Some(4), Some(5), Some(6)],
        "{errors:?}"
    );
    assert!(
        errors[0].contains("claims 1073741824 bytes") && errors[0].contains("log time 1300 ms"),
        "{errors:?}"
    );
}

#[test]
fn a_message_over_the_frame_limits_is_refused_before_it_is_read() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bag = damage_bag(3, mcap::WriteOptions::new().use_chunks(false));
    let p = write_bag(dir.path(), "b.mcap", &bag);
    let limits = rgs_sources::FrameLimits {
        max_bytes: 1000,
        max_pixels: 10,
    };
    let fr = rgs_sources::mcap("cam", &p, "/cam", &limits).expect("frames");
    assert_eq!(fr.len(), 3);
    for f in &fr {
        let Payload::Refused { reason } = &f.payload else {
            panic!("{f:?}")
        };
        assert!(
            reason
                .to_string()
                .contains("classifier.frame_limits.max_bytes"),
            "{reason}"
        );
    }
    // Unchunked, the record claiming 1 GiB is the last thing read: what came before it is
    // listed, then the error.
    let mut bag = bag;
    let at = find(&bag, b"CAM2");
    let rec = (0..at)
        .rev()
        .find(|i| bag[*i] == 0x05 && bag[i + 9] == 1 && bag[i + 10] == 0)
        .expect("the message record");
    bag[rec + 1..rec + 9].copy_from_slice(&(1u64 << 30).to_le_bytes());
    let p = write_bag(dir.path(), "claim.mcap", &bag);
    let (got, errors) = outcome(&bag_frames("cam", &p, "/cam").expect("frames"));
    assert_eq!(got, vec![Some(0), Some(1), None], "{errors:?}");
    assert!(errors[0].contains("past the end of the file"), "{errors:?}");
}
