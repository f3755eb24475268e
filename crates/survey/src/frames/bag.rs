//! Recorded ROS 2 bags in MCAP: `sensor_msgs/msg/CompressedImage` and `sensor_msgs/msg/Image`
//! messages, CDR-encoded, as frames; and the encoders tools and tests use to write them.

use super::{Frame, FrameError, Payload};
use std::collections::BTreeSet;
use std::path::Path;

/// The image messages of one topic in a ROS 2 bag (MCAP, CDR), in log-time order.
pub fn mcap(camera: &str, path: &Path, topic: &str) -> Result<Vec<Frame>, FrameError> {
    let bytes = std::fs::read(path).map_err(|source| FrameError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |e: mcap::McapError| FrameError::Mcap {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let mut topics = BTreeSet::new();
    let mut frames = Vec::new();
    for msg in mcap::MessageStream::new(&bytes).map_err(bad)? {
        let msg = msg.map_err(bad)?;
        topics.insert(msg.channel.topic.clone());
        if msg.channel.topic != topic {
            continue;
        }
        let index = frames.len();
        let schema = msg
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default();
        let err = |message: String| FrameError::Message {
            path: path.to_path_buf(),
            topic: topic.to_string(),
            index,
            message,
        };
        if msg.channel.message_encoding != "cdr" {
            return Err(err(format!(
                "message encoding `{}`; only ROS 2 `cdr` is read",
                msg.channel.message_encoding
            )));
        }
        let (stamp_ms, payload) = match schema.as_str() {
            "sensor_msgs/msg/CompressedImage" => decode_compressed(&msg.data).map_err(err)?,
            "sensor_msgs/msg/Image" => decode_raw(&msg.data).map_err(err)?,
            other => {
                return Err(err(format!(
                    "schema `{other}`; expected sensor_msgs/msg/CompressedImage or sensor_msgs/msg/Image"
                )));
            }
        };
        let timestamp_ms = if stamp_ms > 0 {
            Some(stamp_ms)
        } else {
            Some((msg.log_time / 1_000_000) as i64)
        };
        frames.push(Frame {
            camera: camera.to_string(),
            source: format!("{}#{topic}@{index}", path.display()),
            timestamp_ms,
            gps: None,
            payload,
        });
    }
    if frames.is_empty() && !topics.contains(topic) {
        return Err(FrameError::NoTopic {
            path: path.to_path_buf(),
            topic: topic.to_string(),
            available: topics.into_iter().collect::<Vec<_>>().join(", "),
        });
    }
    Ok(frames)
}

/// A little-endian or big-endian CDR reader (alignment relative to the payload start).
struct Cdr<'a> {
    buf: &'a [u8],
    pos: usize,
    le: bool,
}

impl<'a> Cdr<'a> {
    fn new(data: &'a [u8]) -> Result<Cdr<'a>, String> {
        if data.len() < 4 {
            return Err("message shorter than its CDR header".into());
        }
        let le = match data[1] {
            0x01 | 0x03 => true,
            0x00 | 0x02 => false,
            k => return Err(format!("unknown CDR encapsulation kind {k}")),
        };
        Ok(Cdr {
            buf: &data[4..],
            pos: 0,
            le,
        })
    }
    fn align(&mut self, n: usize) {
        self.pos = self.pos.div_ceil(n) * n;
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self.pos.checked_add(n).filter(|e| *e <= self.buf.len());
        match end {
            Some(e) => {
                let s = &self.buf[self.pos..e];
                self.pos = e;
                Ok(s)
            }
            None => Err(format!("message truncated at byte {}", self.pos + 4)),
        }
    }
    fn u32(&mut self) -> Result<u32, String> {
        self.align(4);
        let b: [u8; 4] = self
            .take(4)?
            .try_into()
            .map_err(|_| "short read".to_string())?;
        Ok(if self.le {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }
    fn i32(&mut self) -> Result<i32, String> {
        Ok(self.u32()? as i32)
    }
    fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }
    fn string(&mut self) -> Result<String, String> {
        let n = self.u32()? as usize;
        let b = self.take(n)?;
        let b = b.strip_suffix(&[0]).unwrap_or(b);
        String::from_utf8(b.to_vec()).map_err(|_| "string is not UTF-8".to_string())
    }
    fn bytes(&mut self) -> Result<Vec<u8>, String> {
        let n = self.u32()? as usize;
        Ok(self.take(n)?.to_vec())
    }
    fn header_ms(&mut self) -> Result<i64, String> {
        let sec = self.i32()?;
        let nsec = self.u32()?;
        let _frame_id = self.string()?;
        Ok(i64::from(sec) * 1000 + i64::from(nsec / 1_000_000))
    }
}

fn decode_compressed(data: &[u8]) -> Result<(i64, Payload), String> {
    let mut c = Cdr::new(data)?;
    let t = c.header_ms()?;
    let format = c.string()?;
    let bytes = c.bytes()?;
    Ok((t, Payload::Encoded { format, bytes }))
}

fn decode_raw(data: &[u8]) -> Result<(i64, Payload), String> {
    let mut c = Cdr::new(data)?;
    let t = c.header_ms()?;
    let height = c.u32()?;
    let width = c.u32()?;
    let encoding = c.string()?;
    let _big_endian = c.u8()?;
    let step = c.u32()?;
    let data = c.bytes()?;
    if u64::from(step) * u64::from(height) > data.len() as u64 {
        return Err(format!(
            "{width}x{height} image with step {step} needs {} bytes, has {}",
            u64::from(step) * u64::from(height),
            data.len()
        ));
    }
    Ok((
        t,
        Payload::Raw {
            width,
            height,
            encoding,
            step,
            data,
        },
    ))
}

/// Encodes a ROS 2 message header + CompressedImage in little-endian CDR (for tools and
/// tests that write bags).
pub fn encode_compressed_image(
    stamp_ms: i64,
    frame_id: &str,
    format: &str,
    bytes: &[u8],
) -> Vec<u8> {
    let mut w = CdrWriter::default();
    w.header(stamp_ms, frame_id);
    w.string(format);
    w.bytes(bytes);
    w.finish()
}

/// Encodes a ROS 2 `sensor_msgs/msg/Image` in little-endian CDR.
pub fn encode_image(
    stamp_ms: i64,
    frame_id: &str,
    width: u32,
    height: u32,
    encoding: &str,
    data: &[u8],
) -> Vec<u8> {
    let mut w = CdrWriter::default();
    w.header(stamp_ms, frame_id);
    w.u32(height);
    w.u32(width);
    w.string(encoding);
    w.buf.push(0);
    let channels = if encoding.starts_with("mono") { 1 } else { 3 };
    w.u32(width * channels);
    w.bytes(data);
    w.finish()
}

#[derive(Default)]
struct CdrWriter {
    buf: Vec<u8>,
}

impl CdrWriter {
    fn align(&mut self, n: usize) {
        while !self.buf.len().is_multiple_of(n) {
            self.buf.push(0);
        }
    }
    fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    fn bytes(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.buf.extend_from_slice(b);
    }
    fn header(&mut self, stamp_ms: i64, frame_id: &str) {
        self.u32((stamp_ms.div_euclid(1000)) as u32);
        self.u32((stamp_ms.rem_euclid(1000) * 1_000_000) as u32);
        self.string(frame_id);
    }
    fn finish(self) -> Vec<u8> {
        let mut out = vec![0x00, 0x01, 0x00, 0x00];
        out.extend(self.buf);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdr_round_trip() {
        let msg = encode_compressed_image(1_700_000_000_123, "cam", "jpeg", &[1, 2, 3]);
        let (t, p) = decode_compressed(&msg).expect("decodes");
        assert_eq!(t, 1_700_000_000_123);
        assert_eq!(
            p,
            Payload::Encoded {
                format: "jpeg".into(),
                bytes: vec![1, 2, 3]
            }
        );
        let raw = encode_image(5, "c", 2, 1, "rgb8", &[1, 2, 3, 4, 5, 6]);
        let (_, p) = decode_raw(&raw).expect("decodes");
        assert!(matches!(
            p,
            Payload::Raw {
                width: 2,
                height: 1,
                step: 6,
                ..
            }
        ));
        assert!(decode_raw(&raw[..raw.len() - 2]).is_err());
    }
}
