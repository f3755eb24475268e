//! ROS 2 CDR: `sensor_msgs/msg/CompressedImage` and `sensor_msgs/msg/Image`, decoded by
//! `cdr-encoding` (the CDR of RustDDS and ros2-client) without copying their pixels, and the
//! encoders tools and tests use to write them.
//!
//! A message is checked in place ([`check`]: its structure, its header stamp, the size of its
//! image against the profile's frame limits) while a bag is listed, and decoded into a
//! payload ([`into_payload`]) only when the frame is analysed, reusing the message's own
//! buffer for the image bytes.

use rgs_frames::Payload;

/// Which image message a channel carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `sensor_msgs/msg/CompressedImage`.
    Compressed,
    /// `sensor_msgs/msg/Image`.
    Raw,
}

/// Why a message is not an image the runtime reads.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    /// A channel whose messages are not CDR.
    #[error("message encoding `{0}`; only ROS 2 `cdr` is read")]
    Encoding(String),
    /// A channel of another message type.
    #[error("schema `{0}`; expected sensor_msgs/msg/CompressedImage or sensor_msgs/msg/Image")]
    Schema(String),
    /// Fewer bytes than the encapsulation header.
    #[error("message shorter than its CDR header")]
    Short,
    /// An encapsulation kind other than CDR or PL_CDR.
    #[error("unknown CDR encapsulation kind {0}")]
    Encapsulation(u8),
    /// The message does not decode as its type.
    #[error("malformed CDR: {0}")]
    Malformed(String),
    /// The image's byte sequence would start inside the header.
    #[error("malformed CDR: the image bytes overlap the header")]
    Overlap,
    /// An encoded image over `max_bytes`.
    #[error(
        "a {bytes}-byte image, more than the limit of {max} bytes (classifier.frame_limits.max_bytes)"
    )]
    TooManyBytes {
        /// The image's bytes.
        bytes: u64,
        /// The limit.
        max: u64,
    },
    /// A raw image over `max_pixels`.
    #[error(
        "a {width}x{height} image ({pixels} pixels), more than the limit of {max} pixels (classifier.frame_limits.max_pixels)"
    )]
    TooManyPixels {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Width x height.
        pixels: u64,
        /// The limit.
        max: u64,
    },
    /// A raw image with fewer bytes than its rows need.
    #[error("{width}x{height} image with step {step} needs {need} bytes, has {has}")]
    ShortImage {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Bytes per row.
        step: u32,
        /// Bytes the rows need.
        need: u64,
        /// Bytes there are.
        has: usize,
    },
}

impl Kind {
    /// The kind of a channel's messages, from its encoding and schema name.
    pub fn of(encoding: &str, schema: &str) -> Result<Kind, CdrError> {
        if encoding != "cdr" {
            return Err(CdrError::Encoding(encoding.to_string()));
        }
        match schema {
            "sensor_msgs/msg/CompressedImage" => Ok(Kind::Compressed),
            "sensor_msgs/msg/Image" => Ok(Kind::Raw),
            other => Err(CdrError::Schema(other.to_string())),
        }
    }
}

/// The profile's frame limits, as they bound a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameLimits {
    /// `classifier.frame_limits.max_bytes`: the most bytes of an encoded image.
    pub max_bytes: u64,
    /// `classifier.frame_limits.max_pixels`: the most pixels of a raw image.
    pub max_pixels: u64,
}

/// Room in a message for its header, frame id, format or encoding strings.
const MESSAGE_OVERHEAD: u64 = 64 << 10;

impl FrameLimits {
    /// The most bytes a message of either kind may have: an encoded image of `max_bytes`,
    /// or a raw image of `max_pixels` at 4 bytes a pixel, with room for its header. A
    /// longer message is refused on its claimed length, before it is read.
    pub fn message_bytes(&self) -> u64 {
        self.max_bytes
            .max(self.max_pixels.saturating_mul(4))
            .saturating_add(MESSAGE_OVERHEAD)
    }
}

/// ROS 2 `builtin_interfaces/msg/Time`.
#[derive(serde::Deserialize)]
struct Time {
    sec: i32,
    nanosec: u32,
}

/// ROS 2 `std_msgs/msg/Header`.
#[derive(serde::Deserialize)]
struct Header {
    stamp: Time,
    _frame_id: String,
}

impl Header {
    fn ms(&self) -> i64 {
        i64::from(self.stamp.sec) * 1000 + i64::from(self.stamp.nanosec / 1_000_000)
    }
}

/// A CDR `sequence<uint8>`, borrowed from the message: only its length is kept (it is the
/// last field of both messages, so its bytes are the last `len` bytes the decoder read).
struct Span(usize);

impl<'de> serde::Deserialize<'de> for Span {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Span, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = Span;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a byte sequence")
            }
            fn visit_bytes<E: serde::de::Error>(self, v: &[u8]) -> Result<Span, E> {
                Ok(Span(v.len()))
            }
        }
        d.deserialize_bytes(V)
    }
}

/// `sensor_msgs/msg/CompressedImage`.
#[derive(serde::Deserialize)]
struct CompressedImage {
    header: Header,
    format: String,
    data: Span,
}

/// `sensor_msgs/msg/Image`.
#[derive(serde::Deserialize)]
struct Image {
    header: Header,
    height: u32,
    width: u32,
    encoding: String,
    _is_bigendian: u8,
    step: u32,
    data: Span,
}

/// A ROS 2 CDR message: the 4-byte encapsulation header (CDR or PL_CDR, either byte order),
/// then the message, aligned from the end of that header. Returns the message and where its
/// trailing byte sequence lies in `data`.
fn from_cdr<'de, T: serde::Deserialize<'de>>(
    data: &'de [u8],
    span: impl Fn(&T) -> usize,
) -> Result<(T, std::ops::Range<usize>), CdrError> {
    if data.len() < 4 {
        return Err(CdrError::Short);
    }
    let body = &data[4..];
    let read = match data[1] {
        0x01 | 0x03 => cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body),
        0x00 | 0x02 => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body),
        k => return Err(CdrError::Encapsulation(k)),
    };
    let (msg, used) = read.map_err(|e| CdrError::Malformed(e.to_string()))?;
    let len = span(&msg);
    let end = 4 + used;
    let start = end.checked_sub(len).ok_or(CdrError::Overlap)?;
    Ok((msg, start..end))
}

/// What listing a message learns of it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Checked {
    /// The header stamp (ms since the Unix epoch; 0 when the stamp is unset).
    pub stamp_ms: i64,
}

/// Decodes the message in place (nothing copied) and checks it against `limits`.
pub fn check(kind: Kind, data: &[u8], limits: &FrameLimits) -> Result<Checked, CdrError> {
    match kind {
        Kind::Compressed => {
            let (m, span) = from_cdr(data, |m: &CompressedImage| m.data.0)?;
            let n = span.len() as u64;
            if n > limits.max_bytes {
                return Err(CdrError::TooManyBytes {
                    bytes: n,
                    max: limits.max_bytes,
                });
            }
            Ok(Checked {
                stamp_ms: m.header.ms(),
            })
        }
        Kind::Raw => {
            let (m, span) = from_cdr(data, |m: &Image| m.data.0)?;
            let (width, height, step) = (m.width, m.height, m.step);
            let pixels = u64::from(width) * u64::from(height);
            if pixels > limits.max_pixels {
                return Err(CdrError::TooManyPixels {
                    width,
                    height,
                    pixels,
                    max: limits.max_pixels,
                });
            }
            let need = u64::from(step) * u64::from(height);
            if need > span.len() as u64 {
                return Err(CdrError::ShortImage {
                    width,
                    height,
                    step,
                    need,
                    has: span.len(),
                });
            }
            Ok(Checked {
                stamp_ms: m.header.ms(),
            })
        }
    }
}

/// The message's payload, its image bytes moved to the front of the message's own buffer
/// (no second copy of a large image).
pub fn into_payload(
    kind: Kind,
    mut data: Vec<u8>,
    limits: &FrameLimits,
) -> Result<Payload, CdrError> {
    check(kind, &data, limits)?;
    match kind {
        Kind::Compressed => {
            let (m, span) = from_cdr(&data, |m: &CompressedImage| m.data.0)?;
            let format = m.format;
            data.copy_within(span.clone(), 0);
            data.truncate(span.len());
            Ok(Payload::Encoded {
                format,
                bytes: data,
            })
        }
        Kind::Raw => {
            let (m, span) = from_cdr(&data, |m: &Image| m.data.0)?;
            let (width, height, step, encoding) = (m.width, m.height, m.step, m.encoding);
            data.copy_within(span.clone(), 0);
            data.truncate(span.len());
            Ok(Payload::Raw {
                width,
                height,
                encoding,
                step,
                data,
            })
        }
    }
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

    const LIMITS: FrameLimits = FrameLimits {
        max_bytes: 1 << 20,
        max_pixels: 1 << 20,
    };

    fn decode(compressed: bool, m: &[u8]) -> Result<Payload, CdrError> {
        let kind = if compressed {
            Kind::Compressed
        } else {
            Kind::Raw
        };
        into_payload(kind, m.to_vec(), &LIMITS)
    }

    /// Valid messages, then every prefix of them, then random mutations and random bytes:
    /// the decoders never panic, and a truncated message is always an error.
    #[test]
    fn cdr_decoders_never_panic_and_refuse_truncation() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(14);
        let mut valid = Vec::new();
        for i in 0..40usize {
            let n = rng.random_range(0..64usize);
            let bytes: Vec<u8> = (0..n).map(|_| rng.random()).collect();
            let id = "c".repeat(i % 7);
            valid.push((
                true,
                encode_compressed_image(i as i64 * 37, &id, "jpeg", &bytes),
            ));
            let (w, h) = (rng.random_range(1..5u32), rng.random_range(1..5u32));
            let px = vec![7u8; (w * h * 3) as usize];
            valid.push((false, encode_image(i as i64, &id, w, h, "rgb8", &px)));
        }
        for (compressed, m) in &valid {
            decode(*compressed, m).expect("a valid message decodes");
            for cut in 0..m.len() {
                assert!(
                    decode(*compressed, &m[..cut]).is_err(),
                    "a message cut at {cut} of {} bytes decoded",
                    m.len()
                );
            }
        }
        for round in 0..20_000 {
            let (compressed, m) = &valid[round % valid.len()];
            let mut m = m.clone();
            match rng.random_range(0..4u8) {
                0 => {
                    for _ in 0..rng.random_range(1..4) {
                        let at = rng.random_range(0..m.len());
                        m[at] = rng.random();
                    }
                }
                1 => {
                    // a length field (or any aligned word) set to something large
                    let at = rng.random_range(0..m.len() / 4) * 4;
                    let v: u32 = if rng.random_bool(0.5) {
                        u32::MAX - rng.random_range(0..8)
                    } else {
                        rng.random_range(0..256)
                    };
                    m[at..at + 4].copy_from_slice(&v.to_le_bytes());
                }
                2 => m.truncate(rng.random_range(0..m.len())),
                _ => {
                    let n = rng.random_range(0..96);
                    m = (0..n).map(|_| rng.random()).collect();
                }
            }
            let _ = decode(*compressed, &m);
        }
    }

    #[test]
    fn cdr_round_trip_and_limits() {
        let msg = encode_compressed_image(1_700_000_000_123, "cam", "jpeg", &[1, 2, 3]);
        let c = check(Kind::Compressed, &msg, &LIMITS).expect("checks");
        assert_eq!(c.stamp_ms, 1_700_000_000_123);
        assert_eq!(
            decode(true, &msg).expect("decodes"),
            Payload::Encoded {
                format: "jpeg".into(),
                bytes: vec![1, 2, 3]
            }
        );
        let raw = encode_image(5, "c", 2, 1, "rgb8", &[1, 2, 3, 4, 5, 6]);
        assert_eq!(
            decode(false, &raw).expect("decodes"),
            Payload::Raw {
                width: 2,
                height: 1,
                encoding: "rgb8".into(),
                step: 6,
                data: vec![1, 2, 3, 4, 5, 6]
            }
        );
        assert!(decode(false, &raw[..raw.len() - 2]).is_err());
        let small = FrameLimits {
            max_bytes: 2,
            max_pixels: 1,
        };
        let e = check(Kind::Compressed, &msg, &small)
            .expect_err("over max_bytes")
            .to_string();
        assert!(e.contains("classifier.frame_limits.max_bytes"), "{e}");
        let e = check(Kind::Raw, &raw, &small)
            .expect_err("over max_pixels")
            .to_string();
        assert!(e.contains("2x1 image (2 pixels)"), "{e}");
        assert!(
            Kind::of("cdr", "std_msgs/msg/String")
                .expect_err("not an image")
                .to_string()
                .contains("std_msgs/msg/String")
        );
    }
}
