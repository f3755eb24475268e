//! Preparing a frame for the model: reading (or taking) its bytes, decoding them and filling
//! the input tensor, with the time each stage took. The engine prepares on its own thread;
//! pipeline workers each hold their own [`Prep`].

use crate::analysis::StageTimings;
use crate::config::{InferenceConfig, Level};
use crate::error::{FrameError, InferError};
use crate::frame::{
    DecodedFrame, FrameDecoder, FrameExif, Limits, ScaleRequest, load_rgb, read_file,
};
use crate::preprocess::Preprocessor;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Milliseconds since `t`.
pub(crate) fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Reading, decoding and preprocessing state (one per thread).
#[derive(Debug)]
pub(crate) struct Prep {
    decoder: FrameDecoder,
    pre: Preprocessor,
    bytes: Vec<u8>,
    pub(crate) frame: DecodedFrame,
}

/// What preparing a frame produced (besides the filled tensor).
#[derive(Debug, Clone)]
pub(crate) struct Prepared {
    /// The frame's name in errors and in the analysis.
    pub(crate) path: PathBuf,
    /// Full-resolution width (after EXIF orientation).
    pub(crate) width: u32,
    /// Full-resolution height (after EXIF orientation).
    pub(crate) height: u32,
    /// JPEG DCT scale denominator it was decoded at.
    pub(crate) scale: u32,
    /// EXIF orientation, GPS, timestamp.
    pub(crate) exif: FrameExif,
    pub(crate) timings: StageTimings,
    /// When work on the frame began (its total time counts from here).
    pub(crate) started: Instant,
}

/// Where a frame's pixels come from.
#[derive(Debug, Clone, Copy)]
pub enum FrameInput<'a> {
    /// Read the file at the frame's path.
    File,
    /// Encoded bytes already in memory (a ROS 2 `CompressedImage`).
    Bytes(&'a [u8]),
    /// Raw interleaved RGB8 pixels (a ROS 2 `Image`).
    Rgb {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
        /// `width * height * 3` bytes.
        rgb: &'a [u8],
    },
}

impl Prep {
    pub(crate) fn new(cfg: &InferenceConfig) -> Self {
        Self {
            decoder: FrameDecoder::new(),
            pre: Preprocessor::new(cfg),
            bytes: Vec::new(),
            frame: DecodedFrame::default(),
        }
    }

    /// Floats of one item of the input tensor (one patch, or the whole image).
    pub(crate) fn item_len(&self) -> usize {
        self.pre.item_len()
    }

    /// Reads the file at `path`, decodes it and fills `input`.
    pub(crate) fn prepare(
        &mut self,
        path: &Path,
        cfg: &InferenceConfig,
        input: &mut [f32],
    ) -> Result<Prepared, InferError> {
        self.prepare_input(path, FrameInput::File, cfg, input)
    }

    /// Reads (or takes) and decodes a frame, then fills `input`. `name` names the frame in
    /// errors and results.
    pub(crate) fn prepare_input(
        &mut self,
        path: &Path,
        src: FrameInput<'_>,
        cfg: &InferenceConfig,
        input: &mut [f32],
    ) -> Result<Prepared, InferError> {
        let started = Instant::now();
        let limits = Limits {
            max_pixels: cfg.max_pixels,
            max_bytes: cfg.max_bytes,
        };
        let t = Instant::now();
        match src {
            FrameInput::File => {
                read_file(path, &limits, &mut self.bytes).map_err(|e| InferError::frame(path, e))?
            }
            FrameInput::Bytes(b) => {
                if b.is_empty() {
                    return Err(InferError::frame(path, FrameError::Empty));
                }
                if b.len() as u64 > limits.max_bytes {
                    return Err(InferError::frame(
                        path,
                        FrameError::TooManyBytes {
                            bytes: b.len() as u64,
                            max: limits.max_bytes,
                        },
                    ));
                }
                self.bytes.clear();
                self.bytes.extend_from_slice(b);
            }
            FrameInput::Rgb { .. } => {}
        }
        let read_ms = ms(t);
        let t = Instant::now();
        let scale = cfg.dct_scaling.then_some(match cfg.level {
            Level::Patch => ScaleRequest {
                rows: cfg.grid_rows,
                cols: cfg.grid_cols,
                min_width: cfg.input_width,
                min_height: cfg.input_height,
            },
            Level::Image => ScaleRequest {
                rows: 1,
                cols: 1,
                min_width: cfg.input_width,
                min_height: cfg.input_height,
            },
        });
        match src {
            FrameInput::Rgb { width, height, rgb } => {
                load_rgb(width, height, rgb, &limits, &mut self.frame)
                    .map_err(|e| InferError::frame(path, e))?;
            }
            _ => self
                .decoder
                .decode(&self.bytes, &limits, scale, &mut self.frame)
                .map_err(|e| InferError::frame(path, e))?,
        }
        let decode_ms = ms(t);
        let t = Instant::now();
        self.pre
            .fill(&self.frame, cfg, input)
            .map_err(|e| InferError::frame(path, e))?;
        let preprocess_ms = ms(t);
        Ok(Prepared {
            path: path.to_path_buf(),
            width: self.frame.full_width,
            height: self.frame.full_height,
            scale: self.frame.scale_denom,
            exif: self.frame.exif.clone(),
            timings: StageTimings {
                read_ms,
                decode_ms,
                preprocess_ms,
                ..StageTimings::default()
            },
            started,
        })
    }
}
