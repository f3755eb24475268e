//! Each camera's latest frame, kept decoded and drawn with its patch overlay (the colours of
//! the overlay files) and JPEG-encoded only when a page asks for it, once per frame.

use rgs_log::DecisionRecord;
use rgs_overlay as overlay;
use std::collections::BTreeMap;
use std::sync::{Arc, OnceLock};

/// Widest frame sent to the page.
pub const PAGE_WIDTH: u32 = 960;

/// One camera's frame as analysed, handed over by the loop (its pixels are moved, not
/// copied).
#[derive(Debug, Clone)]
pub struct LiveFrame {
    /// The camera.
    pub camera: String,
    /// Width of `rgb`.
    pub width: u32,
    /// Height of `rgb`.
    pub height: u32,
    /// Interleaved RGB, `width * height * 3` bytes.
    pub rgb: Vec<u8>,
    /// The cells the model saw, `[left, top, width, height]` in pixels of `rgb`.
    pub cells: Vec<[u32; 4]>,
    /// Argmax class of each patch, row-major.
    pub argmax: Vec<usize>,
    /// The band written on the frame (its side's decision, what became of its drop, its own
    /// deploy patches), as on the overlay files.
    pub banner: overlay::Banner,
}

/// A camera's latest frame and, once a page asked, its JPEG.
#[derive(Debug)]
pub(crate) struct Entry {
    pub(crate) seq: u64,
    frame: LiveFrame,
    classes: Vec<String>,
    jpeg: OnceLock<Result<Arc<Vec<u8>>, Arc<JpegError>>>,
}

/// Why a frame could not be drawn for the page.
#[derive(Debug, thiserror::Error)]
pub(crate) enum JpegError {
    /// The overlay could not be drawn on the frame.
    #[error("{0}")]
    Overlay(overlay::OverlayError),
    /// The drawn frame could not be encoded as JPEG.
    #[error("{0}")]
    Encode(image::ImageError),
}

impl Entry {
    /// The overlay as JPEG, drawn and encoded on the first call only (an error, too, is
    /// the same on every call).
    pub(crate) fn jpeg(&self) -> Result<Arc<Vec<u8>>, Arc<JpegError>> {
        self.jpeg
            .get_or_init(|| {
                let f = &self.frame;
                let spec = overlay::OverlaySpec {
                    cells: &f.cells,
                    patch_classes: &f.argmax,
                    classes: &self.classes,
                    banner: &f.banner,
                };
                let img = overlay::render(&f.rgb, f.width, f.height, &spec, PAGE_WIDTH)
                    .map_err(|e| Arc::new(JpegError::Overlay(e)))?;
                let mut out = Vec::with_capacity(128 * 1024);
                image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 80)
                    .encode_image(&img)
                    .map_err(|e| Arc::new(JpegError::Encode(e)))?;
                Ok(Arc::new(out))
            })
            .clone()
    }
}

/// The latest frame of every camera.
#[derive(Debug, Default)]
pub(crate) struct Latest {
    by_camera: BTreeMap<String, Arc<Entry>>,
}

impl Latest {
    /// Replaces the cameras' frames with those of a record.
    pub(crate) fn replace(&mut self, rec: &DecisionRecord, frames: Vec<LiveFrame>) {
        let classes = rec
            .analysis
            .as_ref()
            .map(|a| a.classes.clone())
            .unwrap_or_default();
        for frame in frames {
            self.by_camera.insert(
                frame.camera.clone(),
                Arc::new(Entry {
                    seq: rec.seq,
                    frame,
                    classes: classes.clone(),
                    jpeg: OnceLock::new(),
                }),
            );
        }
    }

    /// A camera's latest frame.
    pub(crate) fn get(&self, camera: &str) -> Option<Arc<Entry>> {
        self.by_camera.get(camera).cloned()
    }
}
