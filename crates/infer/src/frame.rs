//! Frames in: read, bomb limits, header checks, decode to 8-bit RGB (JPEG with zune-jpeg, or
//! at a reduced DCT scale with jpeg-decoder; PNG/TIFF with `image`), EXIF orientation applied,
//! EXIF GPS and timestamp read (by `rgs-exif`, the reader the frame sources use too, from
//! the first `rgs_exif::PREFIX_BYTES` of the frame).

use crate::error::FrameError;
use serde::Serialize;
use std::io::Cursor;
use std::path::Path;

/// Limits checked before a frame is decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Most pixels the header may declare.
    pub max_pixels: u64,
    /// Most bytes the file may have.
    pub max_bytes: u64,
}

/// Image container formats accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// JPEG (baseline or progressive, 8-bit, 1 or 3 components).
    Jpeg,
    /// PNG (8-bit gray, gray+alpha, RGB, RGBA, palette).
    Png,
    /// TIFF (8-bit gray, RGB, RGBA).
    Tiff,
}

pub use rgs_exif::{Exif as FrameExif, Gps as GpsFix};

/// A decoded frame: 8-bit RGB, orientation applied, possibly at a reduced scale.
#[derive(Debug, Default)]
pub struct DecodedFrame {
    /// Width of `rgb` in pixels.
    pub width: u32,
    /// Height of `rgb` in pixels.
    pub height: u32,
    /// Full-resolution width (after orientation).
    pub full_width: u32,
    /// Full-resolution height (after orientation).
    pub full_height: u32,
    /// Interleaved RGB, `width * height * 3` bytes.
    pub rgb: Vec<u8>,
    /// DCT scale denominator used (1: full resolution, 2, 4, 8).
    pub scale_denom: u32,
    /// Container format.
    pub format: Option<Format>,
    /// EXIF data.
    pub exif: FrameExif,
}

/// Reads a frame's bytes, checking `max_bytes` before reading.
pub fn read_file(path: &Path, limits: &Limits, buf: &mut Vec<u8>) -> Result<(), FrameError> {
    use std::io::Read;
    let mut f = std::fs::File::open(path)?;
    let len = f.metadata()?.len();
    if len == 0 {
        return Err(FrameError::Empty);
    }
    if len > limits.max_bytes {
        return Err(FrameError::TooManyBytes {
            bytes: len,
            max: limits.max_bytes,
        });
    }
    buf.clear();
    buf.reserve(len as usize);
    f.read_to_end(buf)?;
    if buf.is_empty() {
        return Err(FrameError::Empty);
    }
    Ok(())
}

/// The frame's format from its magic bytes (`image`'s table); formats other than JPEG,
/// PNG and TIFF are refused.
fn sniff(bytes: &[u8]) -> Result<Format, FrameError> {
    match image::guess_format(bytes) {
        Ok(image::ImageFormat::Jpeg) => Ok(Format::Jpeg),
        Ok(image::ImageFormat::Png) => Ok(Format::Png),
        Ok(image::ImageFormat::Tiff) => Ok(Format::Tiff),
        // The message names the size only: an error record never carries a file's bytes
        // (a link to a system file must not leak its first bytes into a log).
        _ => Err(FrameError::UnknownFormat {
            bytes: bytes.len() as u64,
        }),
    }
}

/// JPEG start-of-frame facts, read by walking the marker segments (no decoding).
#[derive(Debug, Clone, Copy)]
struct JpegHeader {
    width: u32,
    height: u32,
    precision: u8,
    components: u8,
}

fn jpeg_header(bytes: &[u8]) -> Result<JpegHeader, FrameError> {
    let bad = |reason: &str| FrameError::Decode {
        format: "JPEG",
        reason: reason.to_string(),
    };
    let mut i = 2usize;
    loop {
        while i < bytes.len() && bytes[i] != 0xFF {
            i += 1;
        }
        while i < bytes.len() && bytes[i] == 0xFF {
            i += 1;
        }
        let Some(&marker) = bytes.get(i) else {
            return Err(bad("no start-of-frame marker before the end of the file"));
        };
        i += 1;
        if matches!(marker, 0xD8 | 0x01 | 0xD0..=0xD7) {
            continue;
        }
        if marker == 0xD9 || marker == 0xDA {
            return Err(bad("no start-of-frame marker before the scan data"));
        }
        let len = match bytes.get(i..i + 2) {
            Some(l) => usize::from(u16::from_be_bytes([l[0], l[1]])),
            None => return Err(bad("truncated marker segment")),
        };
        let is_sof = matches!(marker, 0xC0..=0xCF) && !matches!(marker, 0xC4 | 0xC8 | 0xCC);
        if is_sof {
            let seg = bytes
                .get(i + 2..i + len)
                .ok_or_else(|| bad("truncated start-of-frame segment"))?;
            if seg.len() < 6 {
                return Err(bad("start-of-frame segment too short"));
            }
            return Ok(JpegHeader {
                precision: seg[0],
                height: u32::from(u16::from_be_bytes([seg[1], seg[2]])),
                width: u32::from(u16::from_be_bytes([seg[3], seg[4]])),
                components: seg[5],
            });
        }
        i += len;
    }
}

fn check_pixels(width: u64, height: u64, limits: &Limits) -> Result<(), FrameError> {
    let pixels = width.saturating_mul(height);
    if pixels > limits.max_pixels {
        return Err(FrameError::TooManyPixels {
            width,
            height,
            pixels,
            max: limits.max_pixels,
        });
    }
    if pixels == 0 {
        return Err(FrameError::Unsupported(format!(
            "the header declares a {width} x {height} image"
        )));
    }
    Ok(())
}

/// Decodes frames into reused buffers.
#[derive(Debug, Default)]
pub struct FrameDecoder {}

/// What the caller needs from the decoded frame, to pick a reduced DCT scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScaleRequest {
    /// Grid rows (1 at image level).
    pub rows: u32,
    /// Grid columns (1 at image level).
    pub cols: u32,
    /// Model input width: every cell must stay at least this wide.
    pub min_width: u32,
    /// Model input height.
    pub min_height: u32,
}

impl FrameDecoder {
    /// A decoder with empty buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// Decodes `bytes` into `out` (reusing its buffer). With `scale`, a JPEG is decoded at the
    /// largest DCT reduction (1/2, 1/4, 1/8) that keeps every grid cell at least the model input.
    pub fn decode(
        &mut self,
        bytes: &[u8],
        limits: &Limits,
        scale: Option<ScaleRequest>,
        out: &mut DecodedFrame,
    ) -> Result<(), FrameError> {
        let format = sniff(bytes)?;
        out.format = Some(format);
        out.exif = rgs_exif::parse(bytes);
        let swap = out.exif.orientation >= 5;
        match format {
            Format::Jpeg => self.decode_jpeg(bytes, limits, scale, swap, out)?,
            Format::Png | Format::Tiff => decode_other(bytes, format, limits, out)?,
        }
        if out.exif.orientation != 1 {
            let (w, h) = orient(&mut out.rgb, out.width, out.height, out.exif.orientation);
            out.width = w;
            out.height = h;
            if swap {
                std::mem::swap(&mut out.full_width, &mut out.full_height);
            }
        }
        Ok(())
    }

    fn decode_jpeg(
        &mut self,
        bytes: &[u8],
        limits: &Limits,
        scale: Option<ScaleRequest>,
        swap: bool,
        out: &mut DecodedFrame,
    ) -> Result<(), FrameError> {
        let h = jpeg_header(bytes)?;
        check_pixels(u64::from(h.width), u64::from(h.height), limits)?;
        if h.precision != 8 {
            return Err(FrameError::Unsupported(format!(
                "{}-bit JPEG (only 8-bit is supported)",
                h.precision
            )));
        }
        if h.components == 4 {
            return Err(FrameError::Unsupported(
                "CMYK/YCCK JPEG (4 components); convert the camera output to RGB".into(),
            ));
        }
        if h.components != 1 && h.components != 3 {
            return Err(FrameError::Unsupported(format!(
                "JPEG with {} components",
                h.components
            )));
        }
        out.full_width = h.width;
        out.full_height = h.height;
        let denom = scale.map_or(1, |s| pick_denominator(h.width, h.height, swap, s));
        if denom > 1 {
            return decode_jpeg_scaled(bytes, h, denom, out);
        }
        use zune_core::bytestream::ZCursor;
        use zune_core::colorspace::ColorSpace;
        use zune_core::options::DecoderOptions;
        let opts = DecoderOptions::default()
            .set_strict_mode(true)
            .set_max_width(h.width as usize)
            .set_max_height(h.height as usize)
            .jpeg_set_out_colorspace(ColorSpace::RGB);
        let mut dec = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(bytes), opts);
        let dec_err = |e: zune_jpeg::errors::DecodeErrors| FrameError::Decode {
            format: "JPEG",
            reason: e.to_string(),
        };
        dec.decode_headers().map_err(dec_err)?;
        let (w, hh) = dec.dimensions().ok_or_else(|| FrameError::Decode {
            format: "JPEG",
            reason: "no dimensions after the headers".into(),
        })?;
        let size = w * hh * 3;
        out.rgb.resize(size, 0);
        dec.decode_into(&mut out.rgb).map_err(dec_err)?;
        out.width = w as u32;
        out.height = hh as u32;
        out.scale_denom = 1;
        Ok(())
    }
}

/// Largest DCT denominator (1, 2, 4, 8) that keeps each cell >= the model input.
fn pick_denominator(width: u32, height: u32, swap: bool, s: ScaleRequest) -> u32 {
    let (ow, oh) = if swap {
        (height, width)
    } else {
        (width, height)
    };
    let cell_w = ow / s.cols.max(1);
    let cell_h = oh / s.rows.max(1);
    let mut best = 1;
    for d in [2u32, 4, 8] {
        // jpeg-decoder rounds the scaled size up; a cell spans cell/d pixels of it.
        if cell_w / d >= s.min_width && cell_h / d >= s.min_height {
            best = d;
        }
    }
    best
}

fn decode_jpeg_scaled(
    bytes: &[u8],
    h: JpegHeader,
    denom: u32,
    out: &mut DecodedFrame,
) -> Result<(), FrameError> {
    let err = |e: jpeg_decoder::Error| FrameError::Decode {
        format: "JPEG",
        reason: e.to_string(),
    };
    let mut dec = jpeg_decoder::Decoder::new(Cursor::new(bytes));
    dec.read_info().map_err(err)?;
    let req_w = h.width.div_ceil(denom) as u16;
    let req_h = h.height.div_ceil(denom) as u16;
    let (w, hh) = dec.scale(req_w, req_h).map_err(err)?;
    let pixels = dec.decode().map_err(err)?;
    let info = dec.info().ok_or_else(|| FrameError::Decode {
        format: "JPEG",
        reason: "no image info".into(),
    })?;
    let (w, hh) = (u32::from(w), u32::from(hh));
    let n = (w * hh) as usize;
    match info.pixel_format {
        jpeg_decoder::PixelFormat::RGB24 if pixels.len() >= n * 3 => {
            out.rgb.clear();
            out.rgb.extend_from_slice(&pixels[..n * 3]);
        }
        jpeg_decoder::PixelFormat::L8 if pixels.len() >= n => {
            out.rgb.clear();
            out.rgb.extend(pixels[..n].iter().flat_map(|&g| [g, g, g]));
        }
        other => {
            return Err(FrameError::Unsupported(format!(
                "JPEG pixel format {other:?} at reduced scale"
            )));
        }
    }
    out.width = w;
    out.height = hh;
    out.scale_denom = denom;
    Ok(())
}

fn decode_other(
    bytes: &[u8],
    format: Format,
    limits: &Limits,
    out: &mut DecodedFrame,
) -> Result<(), FrameError> {
    use image::{ColorType, ImageDecoder, ImageReader};
    let fmt_name: &'static str = if format == Format::Png { "PNG" } else { "TIFF" };
    let err = |e: image::ImageError| FrameError::Decode {
        format: fmt_name,
        reason: e.to_string(),
    };
    let mut reader = ImageReader::new(Cursor::new(bytes));
    reader.set_format(if format == Format::Png {
        image::ImageFormat::Png
    } else {
        image::ImageFormat::Tiff
    });
    let mut il = image::Limits::default();
    il.max_alloc = Some(limits.max_pixels.saturating_mul(4).max(1 << 20));
    reader.limits(il);
    let decoder = reader.into_decoder().map_err(err)?;
    let (w, h) = decoder.dimensions();
    check_pixels(u64::from(w), u64::from(h), limits)?;
    let ct = decoder.color_type();
    match ct {
        ColorType::L8 | ColorType::La8 | ColorType::Rgb8 | ColorType::Rgba8 => {}
        ColorType::L16 | ColorType::La16 | ColorType::Rgb16 | ColorType::Rgba16 => {
            return Err(FrameError::Unsupported(format!(
                "16-bit {fmt_name} ({ct:?}); the models take 8-bit RGB: export 8-bit frames"
            )));
        }
        other => {
            return Err(FrameError::Unsupported(format!(
                "{fmt_name} pixel type {other:?} (only 8-bit gray/RGB/RGBA)"
            )));
        }
    }
    let img = image::DynamicImage::from_decoder(decoder).map_err(err)?;
    // Like PIL's convert("RGB"): gray replicated, alpha dropped (not composited).
    let rgb = img.into_rgb8();
    out.width = w;
    out.height = h;
    out.full_width = w;
    out.full_height = h;
    out.rgb.clear();
    out.rgb.extend_from_slice(rgb.as_raw());
    out.scale_denom = 1;
    Ok(())
}

/// Applies EXIF orientation `o` (2..=8) to an RGB buffer in place (`image`'s orientation
/// transforms: flips in place, rotations into one new buffer); returns the new (width, height).
fn orient(rgb: &mut Vec<u8>, w: u32, h: u32, o: u16) -> (u32, u32) {
    let orientation = u8::try_from(o)
        .ok()
        .and_then(image::metadata::Orientation::from_exif)
        .unwrap_or(image::metadata::Orientation::NoTransforms);
    let Some(img) = image::RgbImage::from_raw(w, h, std::mem::take(rgb)) else {
        return (w, h);
    };
    let mut img = image::DynamicImage::ImageRgb8(img);
    img.apply_orientation(orientation);
    let (nw, nh) = (img.width(), img.height());
    *rgb = img.into_rgb8().into_raw();
    (nw, nh)
}

/// Takes raw interleaved RGB8 pixels (a ROS 2 `sensor_msgs/Image` after conversion) as a
/// decoded frame, with the same pixel limit as decoding.
pub fn load_rgb(
    width: u32,
    height: u32,
    rgb: &[u8],
    limits: &Limits,
    out: &mut DecodedFrame,
) -> Result<(), FrameError> {
    check_pixels(u64::from(width), u64::from(height), limits)?;
    let need = width as usize * height as usize * 3;
    if width == 0 || height == 0 || rgb.len() != need {
        return Err(FrameError::Decode {
            format: "raw RGB8",
            reason: format!("{width} x {height} needs {need} bytes, got {}", rgb.len()),
        });
    }
    out.width = width;
    out.height = height;
    out.full_width = width;
    out.full_height = height;
    out.rgb.clear();
    out.rgb.extend_from_slice(rgb);
    out.scale_denom = 1;
    out.format = None;
    out.exif = FrameExif::default();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orientation_maps_corners() {
        // 2x1 image: red, green
        let src = vec![255, 0, 0, 0, 255, 0];
        let mut px = src.clone();
        assert_eq!(orient(&mut px, 2, 1, 2), (2, 1));
        assert_eq!(px, [0, 255, 0, 255, 0, 0]);
        // rotate 90 CW (6): 2x1 -> 1x2, red on top
        let mut px = src.clone();
        assert_eq!(orient(&mut px, 2, 1, 6), (1, 2));
        assert_eq!(px, [255, 0, 0, 0, 255, 0]);
        // rotate 90 CCW (8): green on top
        let mut px = src;
        assert_eq!(orient(&mut px, 2, 1, 8), (1, 2));
        assert_eq!(px, [0, 255, 0, 255, 0, 0]);
    }

    #[test]
    fn denominator_keeps_cells_at_least_input() {
        let s = ScaleRequest {
            rows: 4,
            cols: 7,
            min_width: 256,
            min_height: 256,
        };
        // 5306 x 3040: cells 758 x 760 -> 1/2 gives 379 x 380, 1/4 would give 189
        assert_eq!(pick_denominator(5306, 3040, false, s), 2);
        // 1960 x 1960: cells 280 x 490 -> full resolution
        assert_eq!(pick_denominator(1960, 1960, false, s), 1);
    }
}
