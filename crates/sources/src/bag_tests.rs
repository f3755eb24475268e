use super::*;
use crate::encode_compressed_image;

/// The bag message behind a deferred payload.
fn message(p: &Payload) -> Option<&BagMessage> {
    match p {
        Payload::Deferred(d) => d.0.as_any().downcast_ref::<BagMessage>(),
        _ => None,
    }
}
use std::cell::Cell;

const LIMITS: FrameLimits = FrameLimits {
    max_bytes: 128 << 20,
    max_pixels: 64_000_000,
};

/// A bag in memory that counts the bytes read from it.
struct Counting {
    bytes: Vec<u8>,
    read: Cell<u64>,
}

impl ReadAt for Counting {
    fn read_exact_at(&self, buf: &mut [u8], offset: u64) -> std::io::Result<()> {
        let at = offset as usize;
        let src = self
            .bytes
            .get(at..at + buf.len())
            .ok_or_else(|| std::io::Error::from(std::io::ErrorKind::UnexpectedEof))?;
        buf.copy_from_slice(src);
        self.read.set(self.read.get() + buf.len() as u64);
        Ok(())
    }
}

/// A bag of `/lidar` chunks (`big` messages of 1 MiB each, between flushes) with the
/// camera's three messages in chunks of their own between them.
fn mixed_bag(big: usize, opts: mcap::WriteOptions) -> Vec<u8> {
    let mut w = mcap::Writer::with_options(std::io::Cursor::new(Vec::new()), opts).expect("writer");
    let img = w
        .add_schema("sensor_msgs/msg/CompressedImage", "ros2msg", b"")
        .expect("schema");
    let cloud = w
        .add_schema("sensor_msgs/msg/PointCloud2", "ros2msg", b"")
        .expect("schema");
    let cam = w
        .add_channel(img, "/cam", "cdr", &Default::default())
        .expect("channel");
    let lidar = w
        .add_channel(cloud, "/lidar", "cdr", &Default::default())
        .expect("channel");
    let mut seq = 0;
    let mut put = |w: &mut mcap::Writer<_>, channel_id, t: u64, data: &[u8]| {
        seq += 1;
        w.write_to_known_channel(
            &MessageHeader {
                channel_id,
                sequence: seq,
                log_time: t * 1_000_000,
                publish_time: t * 1_000_000,
            },
            data,
        )
        .expect("write");
    };
    let noise: Vec<u8> = (0..1u32 << 20)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
        .collect();
    for i in 0..3u64 {
        for j in 0..big as u64 {
            put(&mut w, lidar, 1000 * i + j, &noise);
        }
        w.flush().expect("flush");
        let t = 1000 * i + 500;
        let msg = encode_compressed_image(t as i64, "cam", "jpeg", &[0xff, 0xd8, i as u8]);
        put(&mut w, cam, t, &msg);
        w.flush().expect("flush");
    }
    w.finish().expect("finish");
    w.into_inner().into_inner()
}

fn payloads(bag: &Counting, frames: &[Frame]) -> Vec<Payload> {
    frames
        .iter()
        .map(|f| match message(&f.payload) {
            Some(m) => {
                let data = m.bytes(bag, bag.bytes.len() as u64).expect("bytes");
                cdr::into_payload(m.kind, data, &m.limits).expect("decodes")
            }
            None => panic!("{:?}", f.payload),
        })
        .collect()
}

#[test]
fn only_the_chunks_of_the_topic_are_read() {
    let opts = mcap::WriteOptions::new().compression(None).chunk_size(None);
    let bag = mixed_bag(4, opts);
    assert!(bag.len() > 12 << 20, "{}", bag.len());
    let len = bag.len() as u64;
    let file = Counting {
        bytes: bag,
        read: Cell::new(0),
    };
    let frames = list("cam", Path::new("b.mcap"), "/cam", &LIMITS, &file, len).expect("frames");
    assert_eq!(frames.len(), 3);
    assert_eq!(frames[2].timestamp_ms, Some(2500));
    assert!(
        file.read.get() < 1 << 20,
        "read {} bytes of a {len}-byte bag for three small messages",
        file.read.get()
    );
    let indexed = payloads(&file, &frames);

    // Without a summary the bag is walked through, the other topic's messages skipped
    // where they lie (not read), and gives the same frames.
    let opts = mcap::WriteOptions::new()
        .compression(None)
        .chunk_size(None)
        .emit_summary_records(false)
        .emit_statistics(false)
        .emit_chunk_indexes(false)
        .emit_message_indexes(false)
        .emit_summary_offsets(false);
    let bag = mixed_bag(4, opts);
    let len = bag.len() as u64;
    let file = Counting {
        bytes: bag,
        read: Cell::new(0),
    };
    let walked = list("cam", Path::new("b.mcap"), "/cam", &LIMITS, &file, len).expect("frames");
    assert!(
        file.read.get() < 1 << 20,
        "read {} bytes of a {len}-byte bag without a summary",
        file.read.get()
    );
    assert_eq!(payloads(&file, &walked), indexed);

    // Compressed chunks: each message read back by decompressing its chunk again.
    let bag = mixed_bag(1, mcap::WriteOptions::new());
    let len = bag.len() as u64;
    let file = Counting {
        bytes: bag,
        read: Cell::new(0),
    };
    let zstd = list("cam", Path::new("b.mcap"), "/cam", &LIMITS, &file, len).expect("frames");
    assert!(matches!(
        message(&zstd[0].payload),
        Some(BagMessage {
            at: At::Chunk { .. },
            ..
        })
    ));
    assert_eq!(payloads(&file, &zstd), indexed);
}
