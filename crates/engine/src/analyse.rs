//! A frame set through the model: each camera's frame read, decoded and analysed; a frame
//! that cannot be is a fault of that camera (logged, and the set goes on without it).

use rgs_frames::{Frame, FrameSet, Payload, Refusal};
use rgs_infer::frame::DecodedFrame;
use rgs_infer::{Engine, FrameInput, FrameJob, FrameLoadError, Loaded};
use rgs_log::{Analysis, CameraAnalysis, StageLatency};
use rgs_profile::Side;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

/// One camera's frame as analysed: what its overlay is drawn from.
#[derive(Debug)]
pub struct CameraFrame {
    /// The camera.
    pub camera: String,
    /// The decoded frame (reduced DCT scale, orientation applied).
    pub frame: DecodedFrame,
    /// Argmax class of each patch, row-major.
    pub argmax: Vec<usize>,
    /// The cells the model saw, `[left, top, width, height]` in pixels of `frame`.
    pub cells: Vec<[u32; 4]>,
}

/// What the model made of a frame set.
#[derive(Debug, Default)]
pub struct Analysed {
    /// The analysis the policies decide on (absent when no camera's frame could be analysed).
    pub analysis: Option<Analysis>,
    /// Cameras without a usable frame in this set: missing from the set, or whose frame
    /// could not be analysed.
    pub missing: Vec<String>,
    /// Why frames could not be analysed, one line per camera (`camera C frame F: why`).
    pub faults: Vec<String>,
    /// The decoded frames, for overlays (only when asked for).
    pub frames: Vec<CameraFrame>,
    /// Per-stage latency of the analysis.
    pub latency: StageLatency,
}

/// One camera's frame as the model saw it: what a record keeps of it.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraResult {
    /// Grid rows (1 at image level).
    pub rows: u32,
    /// Grid columns (1 at image level).
    pub cols: u32,
    /// Probabilities, row-major: patch by patch, class by class.
    pub probs: Vec<f32>,
    /// Read, decode, preprocess and inference times (ms); the other stages are 0.
    pub latency: StageLatency,
}

impl CameraResult {
    /// What a record keeps of an engine's analysis.
    pub fn of(a: &rgs_infer::FrameAnalysis) -> CameraResult {
        let t = &a.timings;
        let mut probs = Vec::new();
        for p in &a.patches {
            probs.extend_from_slice(&p.probabilities);
        }
        CameraResult {
            rows: a.rows,
            cols: a.cols,
            probs,
            latency: StageLatency {
                read: t.read_ms,
                decode: t.decode_ms,
                preprocess: t.preprocess_ms,
                inference: t.inference_ms,
                ..StageLatency::default()
            },
        }
    }
}

/// Why a frame could not be analysed: the set's fault `camera C: ...` in its record. Each
/// names the frame once.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisFault {
    /// The file source refused the frame, or its bytes could not be read.
    #[error("frame {frame}: {reason}")]
    Refused {
        /// The frame's source.
        frame: String,
        /// Why.
        reason: Refusal,
    },
    /// A source's deferred read (a bag's message) failed.
    #[error("frame {frame}: {error}")]
    Read {
        /// The frame's source.
        frame: String,
        /// Why.
        error: rgs_frames::ReadError,
    },
    /// A source's deferred read gave something that is not an image.
    #[error("frame {frame}: not an image message")]
    NotAnImage {
        /// The frame's source.
        frame: String,
    },
    /// A raw image could not be converted to RGB.
    #[error("frame {frame}: {error}")]
    Raw {
        /// The frame's source.
        frame: String,
        /// Why.
        error: RawImageError,
    },
    /// The model could not analyse the frame (the error names the frame).
    #[error(transparent)]
    Model(rgs_infer::InferError),
    /// The decode pipeline could not load or analyse the frame (the error names the frame).
    #[error(transparent)]
    Pipeline(rgs_infer::FrameFault),
    /// The decode pipeline gave another frame's result (an internal error).
    #[error("frame {frame}: the decode pipeline lost its place (internal error)")]
    LostPlace {
        /// The frame's source.
        frame: String,
    },
    /// Analysed elsewhere (`rgs-batch`, the Python package): the worker's own words.
    #[error(transparent)]
    Elsewhere(ReportedFault),
}

/// A frame's fault in the words of whoever analysed it elsewhere (a `rgs-batch` worker).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct ReportedFault(pub String);

/// A ROS raw image that cannot be converted to RGB.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RawImageError {
    /// An encoding the runtime does not convert.
    #[error("raw image encoding `{encoding}` is not supported (rgb8, bgr8, rgba8, bgra8, mono8)")]
    Encoding {
        /// The ROS encoding.
        encoding: String,
    },
    /// Fewer bytes than the size and step say.
    #[error("{encoding} image {width}x{height} with step {step} has {len} bytes")]
    Size {
        /// The ROS encoding.
        encoding: String,
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
        /// Bytes per row.
        step: usize,
        /// Bytes there are.
        len: usize,
    },
}

/// A frame set's analysis from each camera's result, in set order: a camera whose frame
/// could not be analysed is missing, and its error is the set's fault `camera C: why`.
pub fn assemble(
    set_missing: &[String],
    results: Vec<(String, Result<CameraResult, AnalysisFault>)>,
    sides: &BTreeMap<String, Side>,
    level: rgs_profile::Level,
    classes: &[String],
    seq: u64,
) -> Analysed {
    let mut out = Analysed {
        missing: set_missing.to_vec(),
        ..Analysed::default()
    };
    let mut cams = Vec::new();
    for (camera, r) in results {
        match r {
            Ok(c) => {
                out.latency.read += c.latency.read;
                out.latency.decode += c.latency.decode;
                out.latency.preprocess += c.latency.preprocess;
                out.latency.inference += c.latency.inference;
                cams.push(CameraAnalysis {
                    side: sides.get(&camera).copied().unwrap_or(Side::Centre),
                    id: camera,
                    rows: c.rows,
                    cols: c.cols,
                    probs: c.probs,
                });
            }
            Err(e) => {
                tracing::error!(seq, camera = %camera, error = %e, "frame could not be analysed");
                out.faults.push(format!("camera {camera}: {e}"));
                out.missing.push(camera);
            }
        }
    }
    out.analysis = (!cams.is_empty()).then(|| Analysis {
        level,
        classes: classes.to_vec(),
        cameras: cams,
    });
    out
}

/// Analyses every frame of a set on the caller's thread; `keep_frames` keeps the decoded
/// frames for overlays.
pub fn analyse_set(
    engine: &mut Engine,
    set: &FrameSet,
    sides: &BTreeMap<String, Side>,
    level: rgs_profile::Level,
    classes: &[String],
    keep_frames: bool,
    seq: u64,
) -> Analysed {
    let mut bytes = Vec::new();
    analyse_set_with(set, sides, level, classes, keep_frames, seq, |f| {
        analyse_frame(engine, f, &mut bytes)
    })
}

/// A frame set's analysis from `analyse`, called once per frame in set order (on the
/// caller's thread, or taking each frame's result from a [`rgs_infer::Pipeline`]).
pub fn analyse_set_with(
    set: &FrameSet,
    sides: &BTreeMap<String, Side>,
    level: rgs_profile::Level,
    classes: &[String],
    keep_frames: bool,
    seq: u64,
    mut analyse: impl FnMut(&Frame) -> Result<rgs_infer::Analysed, AnalysisFault>,
) -> Analysed {
    let mut results = Vec::with_capacity(set.frames.len());
    let mut frames = Vec::new();
    for f in &set.frames {
        let r = analyse(f).map(|a| {
            let c = CameraResult::of(&a.analysis);
            if keep_frames {
                frames.push(CameraFrame {
                    camera: f.camera.clone(),
                    argmax: a.analysis.patches.iter().map(|p| p.argmax).collect(),
                    cells: frame_cells(&a.frame, (c.rows, c.cols), level),
                    frame: a.frame,
                });
            }
            c
        });
        results.push((f.camera.clone(), r));
    }
    let mut out = assemble(&set.missing, results, sides, level, classes, seq);
    out.frames = frames;
    out
}

/// One frame of a frame set, as a [`rgs_infer::Pipeline`] job.
#[derive(Debug, Clone)]
pub struct SetFrame {
    /// The set.
    pub set: Arc<FrameSet>,
    /// The frame's index in the set.
    pub index: usize,
    /// The profile's `max_bytes` (a file is read bounded by it).
    pub max_bytes: u64,
}

impl SetFrame {
    /// Every frame of `sets`, in order.
    pub fn all<'a>(
        sets: impl IntoIterator<Item = &'a Arc<FrameSet>>,
        max_bytes: u64,
    ) -> Vec<SetFrame> {
        sets.into_iter()
            .flat_map(|set| {
                (0..set.frames.len()).map(move |index| SetFrame {
                    set: set.clone(),
                    index,
                    max_bytes,
                })
            })
            .collect()
    }

    /// The frame.
    pub fn frame(&self) -> &Frame {
        &self.set.frames[self.index]
    }
}

impl FrameJob for SetFrame {
    fn load<'a>(&'a self, scratch: &'a mut Vec<u8>) -> Result<Loaded<'a>, FrameLoadError> {
        load_frame(self.frame(), self.max_bytes, scratch).map_err(FrameLoadError::new)
    }
}

/// A frame's pixels for the decoder: a file read here, bounded, without following a link
/// swapped in since listing; a raw ROS image converted to RGB. The error names the frame.
pub fn load_frame<'a>(
    f: &'a Frame,
    max_bytes: u64,
    scratch: &'a mut Vec<u8>,
) -> Result<Loaded<'a>, AnalysisFault> {
    let name = Path::new(&f.source);
    match &f.payload {
        Payload::File(p) => {
            rgs_frames::read_frame(p, max_bytes, scratch).map_err(|reason| {
                AnalysisFault::Refused {
                    frame: f.source.clone(),
                    reason,
                }
            })?;
            Ok(Loaded {
                name: p,
                input: FrameInput::Bytes(scratch),
            })
        }
        Payload::Refused { reason } => Err(AnalysisFault::Refused {
            frame: f.source.clone(),
            reason: reason.clone(),
        }),
        // Pixels a source listed (a bag's message), read now: one at a time, never the whole bag.
        Payload::Deferred(m) => match m.read() {
            Ok(Payload::Encoded { bytes, .. }) => {
                *scratch = bytes;
                Ok(Loaded {
                    name,
                    input: FrameInput::Bytes(scratch),
                })
            }
            Ok(Payload::Raw {
                width,
                height,
                encoding,
                step,
                data,
            }) => {
                *scratch = raw_to_rgb(width, height, &encoding, step, &data).map_err(|error| {
                    AnalysisFault::Raw {
                        frame: f.source.clone(),
                        error,
                    }
                })?;
                drop(data);
                Ok(Loaded {
                    name,
                    input: FrameInput::Rgb {
                        width,
                        height,
                        rgb: scratch,
                    },
                })
            }
            Ok(_) => Err(AnalysisFault::NotAnImage {
                frame: f.source.clone(),
            }),
            Err(error) => Err(AnalysisFault::Read {
                frame: f.source.clone(),
                error,
            }),
        },
        Payload::Encoded { bytes, .. } => Ok(Loaded {
            name,
            input: FrameInput::Bytes(bytes),
        }),
        Payload::Raw {
            width,
            height,
            encoding,
            step,
            data,
        } => {
            *scratch = raw_to_rgb(*width, *height, encoding, *step, data).map_err(|error| {
                AnalysisFault::Raw {
                    frame: f.source.clone(),
                    error,
                }
            })?;
            Ok(Loaded {
                name,
                input: FrameInput::Rgb {
                    width: *width,
                    height: *height,
                    rgb: scratch,
                },
            })
        }
    }
}

/// The model's cells on a decoded frame: the research tiling on the full-resolution frame,
/// mapped at exactly the decode's 1/d scale (the whole frame at image level).
fn frame_cells(f: &DecodedFrame, grid: (u32, u32), level: rgs_profile::Level) -> Vec<[u32; 4]> {
    if level == rgs_profile::Level::Image {
        return vec![[0, 0, f.width, f.height]];
    }
    let d = f.scale_denom.max(1);
    rgs_infer::preprocess::grid_cells(f.full_width, f.full_height, grid.0, grid.1)
        .into_iter()
        .map(|(_, _, left, top, w, h)| [left / d, top / d, w / d, h / d])
        .collect()
}

/// One frame through the engine on the caller's thread (loaded by [`load_frame`]). The
/// error names the frame once.
pub fn analyse_frame(
    engine: &mut Engine,
    f: &Frame,
    bytes: &mut Vec<u8>,
) -> Result<rgs_infer::Analysed, AnalysisFault> {
    let t = std::time::Instant::now();
    let max_bytes = engine.config().max_bytes;
    let loaded = load_frame(f, max_bytes, bytes)?;
    let load_ms = t.elapsed().as_secs_f64() * 1e3;
    engine
        .analyze_with_frame(loaded.name, loaded.input)
        .map(|mut a| {
            a.analysis.timings.read_ms += load_ms;
            a
        })
        .map_err(AnalysisFault::Model)
}

/// Converts a ROS raw image to RGB8.
pub fn raw_to_rgb(
    width: u32,
    height: u32,
    encoding: &str,
    step: u32,
    data: &[u8],
) -> Result<Vec<u8>, RawImageError> {
    let (w, h, step) = (width as usize, height as usize, step as usize);
    let bpp = match encoding {
        "rgb8" | "bgr8" => 3,
        "rgba8" | "bgra8" => 4,
        "mono8" => 1,
        other => {
            return Err(RawImageError::Encoding {
                encoding: other.to_string(),
            });
        }
    };
    if step < w * bpp || data.len() < step * h {
        return Err(RawImageError::Size {
            encoding: encoding.to_string(),
            width: w,
            height: h,
            step,
            len: data.len(),
        });
    }
    let swap = encoding.starts_with("bgr");
    let mut out = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        let row = &data[y * step..y * step + w * bpp];
        for px in row.chunks_exact(bpp) {
            match bpp {
                1 => out.extend_from_slice(&[px[0], px[0], px[0]]),
                _ if swap => out.extend_from_slice(&[px[2], px[1], px[0]]),
                _ => out.extend_from_slice(&px[..3]),
            }
        }
    }
    Ok(out)
}

/// Each camera's side, as the profile places it.
pub fn camera_sides(plan: &crate::plan::RunPlan) -> BTreeMap<String, Side> {
    plan.profile
        .cameras
        .iter()
        .map(|c| (c.id.to_string(), c.side))
        .collect()
}
