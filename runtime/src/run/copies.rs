//! `outputs.frames`: a copy of what the cameras saw, for analysing a stream survey again
//! like a folder survey. A frame whose pixels are in memory (a stream's, a bag's raw image)
//! is written as `DIR/CAMERA/CAMERA-SEQ.jpg` with its capture time (as the source gave it,
//! before `clock_offset_ms`) in its EXIF `DateTimeOriginal` and `SubSecTimeOriginal`, so a
//! folder source (`rgs run --frames CAMERA=DIR/CAMERA`, `rgs-batch`) orders and matches
//! the copies as the run did. Frames that are files already are not copied.

use image::ImageEncoder;
use rgs_frames::{FrameSet, Payload};
use std::path::{Path, PathBuf};

/// Writes the copies of `set` (frame set `seq`); returns the files written. A copy that
/// cannot be written is a warning: it never stops the run.
pub fn write_copies(dir: &Path, set: &FrameSet, seq: u64, quality: u8) -> Vec<PathBuf> {
    let mut written = Vec::new();
    for f in &set.frames {
        let Payload::Raw {
            width,
            height,
            encoding,
            step,
            data,
        } = &f.payload
        else {
            continue;
        };
        let rgb = match rgs_engine::analyse::raw_to_rgb(*width, *height, encoding, *step, data) {
            Ok(rgb) => rgb,
            Err(e) => {
                tracing::warn!(seq, camera = %f.camera, error = %e, "outputs.frames: frame not copied");
                continue;
            }
        };
        let path = dir
            .join(&f.camera)
            .join(format!("{}-{seq:06}.jpg", f.camera));
        match write_jpeg(&path, &rgb, *width, *height, f.timestamp_ms, quality) {
            Ok(()) => written.push(path),
            Err(e) => {
                tracing::warn!(seq, camera = %f.camera, path = %path.display(), error = %format!("{e:#}"), "outputs.frames: frame not copied")
            }
        }
    }
    written
}

/// The JPEG, written beside its name and renamed into it (a folder watch never sees half a
/// copy).
fn write_jpeg(
    path: &Path,
    rgb: &[u8],
    width: u32,
    height: u32,
    time_ms: Option<i64>,
    quality: u8,
) -> anyhow::Result<()> {
    use anyhow::Context;
    let parent = path.parent().context("no folder")?;
    std::fs::create_dir_all(parent).context("creating its folder")?;
    let mut bytes = Vec::new();
    let mut enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality);
    if let Some(ms) = time_ms {
        enc.set_exif_metadata(rgs_exif::capture_time(ms))
            .context("writing its EXIF time")?;
    }
    enc.write_image(rgb, width, height, image::ExtendedColorType::Rgb8)
        .context("encoding the JPEG")?;
    let part = path.with_extension("jpg.part");
    std::fs::write(&part, &bytes).with_context(|| format!("writing {}", part.display()))?;
    std::fs::rename(&part, path).with_context(|| format!("renaming {}", part.display()))
}
