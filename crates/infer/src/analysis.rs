//! What the engine makes of a frame: per-patch class probabilities with the frame's size,
//! EXIF and per-stage timings, and the decoded frame beside it where an overlay needs it.

use crate::config::{Level, ProviderKind};
use crate::frame::{DecodedFrame, FrameExif};
use serde::Serialize;
use std::path::PathBuf;

/// Milliseconds spent per stage on one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StageTimings {
    /// Reading the file.
    pub read_ms: f64,
    /// Decoding to RGB (incl. EXIF and orientation).
    pub decode_ms: f64,
    /// Tiling, resizing and normalizing into the input tensor.
    pub preprocess_ms: f64,
    /// `session.run` plus softmax and checks.
    pub inference_ms: f64,
    /// The frame end to end.
    pub total_ms: f64,
}

/// One patch (or the whole image at image level).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PatchResult {
    /// Grid row (0 at image level).
    pub row: u32,
    /// Grid column (0 at image level).
    pub col: u32,
    /// Class probabilities in class order.
    pub probabilities: Vec<f32>,
    /// Index of the most probable class.
    pub argmax: usize,
}

/// The analysis of one frame: per patch, class probabilities.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameAnalysis {
    /// The frame file.
    pub file: PathBuf,
    /// Patch or image level.
    pub level: Level,
    /// Class names, in probability order.
    pub classes: Vec<String>,
    /// Grid rows (1 at image level).
    pub rows: u32,
    /// Grid columns (1 at image level).
    pub cols: u32,
    /// Frame width (after EXIF orientation).
    pub width: u32,
    /// Frame height (after EXIF orientation).
    pub height: u32,
    /// JPEG DCT scale denominator used for decoding (1 = full resolution).
    pub decode_scale: u32,
    /// The execution provider that ran the model.
    pub provider: ProviderKind,
    /// EXIF orientation, GPS, timestamp.
    pub exif: FrameExif,
    /// Row-major patches.
    pub patches: Vec<PatchResult>,
    /// Per-stage timings.
    pub timings: StageTimings,
}

/// A frame's analysis together with the frame it was made from (at its reduced DCT scale,
/// orientation applied): what an overlay of this frame is drawn on.
#[derive(Debug)]
pub struct Analysed {
    /// The analysis.
    pub analysis: FrameAnalysis,
    /// The decoded frame.
    pub frame: DecodedFrame,
}
