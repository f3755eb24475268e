//! What `analyze`, `analyze_many` and `decode` take as an image: encoded bytes, a path, or
//! an H x W x 3 uint8 RGB numpy array, turned into the runtime's [`Frame`].

use crate::errors::FrameError;
use numpy::{PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::pybacked::PyBackedBytes;
use rgs_frames::{Frame, Payload};
use std::path::PathBuf;

/// What `analyze` was given.
pub enum Image {
    Path(PathBuf),
    Bytes(PyBackedBytes),
    Rgb {
        width: u32,
        height: u32,
        rgb: Vec<u8>,
    },
}

/// `image` as `analyze` takes it. An array is checked from its shape alone (H x W x 3, at
/// most `max_pixels` pixels) before any of its bytes is copied, and read in its logical
/// (C) order whatever its memory order or strides: a C-contiguous array is copied as it
/// lies, any other (Fortran order, negative strides, a slice, a broadcast view) element by
/// element through its strides.
pub fn image_arg(image: &Bound<'_, PyAny>, max_pixels: u64, name: &str) -> PyResult<Image> {
    if let Ok(b) = image.extract::<PyBackedBytes>() {
        return Ok(Image::Bytes(b));
    }
    if let Ok(a) = image.extract::<PyReadonlyArray3<'_, u8>>() {
        let shape = a.shape();
        if shape[2] != 3 {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "an image array must be H x W x 3 uint8 (RGB); this one is {}x{}x{}",
                shape[0], shape[1], shape[2]
            )));
        }
        let (h, w) = (shape[0] as u64, shape[1] as u64);
        let pixels = h.saturating_mul(w);
        if pixels > max_pixels {
            let e = rgs_infer::FrameError::TooManyPixels {
                width: w,
                height: h,
                pixels,
                max: max_pixels,
            };
            return Err(FrameError::new_err(format!("frame {name}: {e}")));
        }
        let dim = |n: u64| {
            u32::try_from(n).map_err(|_| pyo3::exceptions::PyValueError::new_err("image too large"))
        };
        let (width, height) = (dim(w)?, dim(h)?);
        let rgb = if a.is_c_contiguous() {
            a.as_slice()
                .map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))?
                .to_vec()
        } else {
            // ndarray iterates in logical order through the strides (negative ones too).
            a.as_array().iter().copied().collect()
        };
        return Ok(Image::Rgb { width, height, rgb });
    }
    if let Ok(p) = image.extract::<PathBuf>() {
        return Ok(Image::Path(p));
    }
    Err(pyo3::exceptions::PyTypeError::new_err(format!(
        "analyze() takes encoded image bytes, a path, or an H x W x 3 uint8 numpy array, not {}",
        image.get_type().name()?
    )))
}

/// The runtime's frame of an image: a path is read by the frame reader (as `rgs run` reads
/// a listed file), bytes decoded as a bag's compressed image, an array taken as raw RGB8.
/// `name` names bytes and arrays (a path names itself unless `name` is given).
pub fn frame_of(
    image: Image,
    camera: Option<String>,
    name: Option<String>,
    default: &str,
) -> Frame {
    let (source, payload) = match image {
        Image::Path(p) => {
            let source = name.unwrap_or_else(|| p.display().to_string());
            (source, Payload::File(p))
        }
        Image::Bytes(b) => (
            name.unwrap_or_else(|| format!("<bytes{default}>")),
            Payload::Encoded {
                format: String::new(),
                bytes: b.to_vec(),
            },
        ),
        Image::Rgb { width, height, rgb } => (
            name.unwrap_or_else(|| format!("<array{default}>")),
            Payload::Raw {
                width,
                height,
                encoding: "rgb8".to_string(),
                step: width * 3,
                data: rgb,
            },
        ),
    };
    Frame {
        camera: camera.unwrap_or_default(),
        source,
        timestamp_ms: None,
        gps: None,
        capture_basis: None,
        payload,
    }
}

/// `Plan.decode`: the pixels of `image` as the runtime decodes them (see its docstring).
pub fn decode<'py>(
    plan: &rgs_engine::plan::RunPlan,
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    reduced: bool,
) -> PyResult<Bound<'py, PyAny>> {
    use numpy::{PyArray1, PyArrayMethods};
    use rgs_infer::frame::{DecodedFrame, FrameDecoder, Limits, ScaleRequest};
    let cfg = &plan.inference;
    let limits = Limits {
        max_pixels: cfg.max_pixels,
        max_bytes: cfg.max_bytes,
    };
    let image = image_arg(image, cfg.max_pixels, "<array>")?;
    let (source, mut bytes) = match image {
        Image::Rgb { width, height, rgb } => {
            let a = PyArray1::from_vec(py, rgb);
            return Ok(a.reshape([height as usize, width as usize, 3])?.into_any());
        }
        Image::Path(p) => {
            let source = p.display().to_string();
            let mut buf = Vec::new();
            let read = py.detach(|| rgs_frames::read_frame(&p, cfg.max_bytes, &mut buf));
            if let Err(why) = read {
                return Err(crate::archive::frame_error(py, &source, &why));
            }
            (source, buf)
        }
        Image::Bytes(b) => ("<bytes>".to_string(), b.to_vec()),
    };
    if bytes.len() as u64 > cfg.max_bytes {
        let e = rgs_infer::FrameError::TooManyBytes {
            bytes: bytes.len() as u64,
            max: cfg.max_bytes,
        };
        return Err(FrameError::new_err(format!("frame {source}: {e}")));
    }
    let (rows, cols) = match cfg.level {
        rgs_infer::Level::Patch => (cfg.grid_rows, cfg.grid_cols),
        rgs_infer::Level::Image => (1, 1),
    };
    let scale = (reduced && cfg.dct_scaling).then_some(ScaleRequest {
        rows,
        cols,
        min_width: cfg.input_width,
        min_height: cfg.input_height,
    });
    let mut out = DecodedFrame::default();
    py.detach(|| {
        let r = FrameDecoder::new().decode(&bytes, &limits, scale, &mut out);
        bytes = Vec::new();
        r
    })
    .map_err(|e| FrameError::new_err(format!("frame {source}: {e}")))?;
    let (w, h) = (out.width as usize, out.height as usize);
    let a = PyArray1::from_vec(py, std::mem::take(&mut out.rgb));
    Ok(a.reshape([h, w, 3])?.into_any())
}
