//! Tiling, bicubic (Catmull-Rom, as PIL BICUBIC) resize with `fast_image_resize` (SIMD), [0,1]
//! scaling and normalization, written straight into the NCHW float32 input tensor.
//!
//! Grid: the research code's tiling (`img_to_grid` of its `eval/pytorch_patch_deployment_eval.py`),
//! defined once here as [`grid_cells`]: along each axis the cells start where the chunks of
//! `np.array_split(range(W), cols)` start (the first `W % cols` chunks are one pixel longer),
//! and every cell is `floor(W / cols) x floor(H / rows)` pixels from its start, in
//! full-resolution pixels. The training toolkit's copy is `training/rgs_train/grid.py`
//! (`tests/tiling.rs` checks that the two agree). At full resolution the cell is cropped exactly
//! (the filter only sees the cell, as in PIL `crop().resize()`); on a frame decoded at a
//! reduced DCT scale the same full-resolution box is mapped to the reduced image with sub-pixel
//! precision.

use crate::config::{InferenceConfig, Level};
use crate::error::FrameError;
use crate::frame::DecodedFrame;
use fast_image_resize as fir;
use fir::images::{CroppedImage, Image, ImageRef};
use fir::{FilterType, PixelType, ResizeAlg, ResizeOptions, Resizer};

/// Reused resize state and lookup tables.
pub struct Preprocessor {
    resizer: Resizer,
    cell: Image<'static>,
    lut: [[f32; 256]; 3],
    width: u32,
    height: u32,
}

impl std::fmt::Debug for Preprocessor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Preprocessor")
            .field("width", &self.width)
            .field("height", &self.height)
            .finish_non_exhaustive()
    }
}

/// Where each of `n` cells starts along an axis of `length` pixels: the starts of the chunks
/// of `np.array_split(range(length), n)`, whose first `length % n` chunks are one pixel longer
/// (`k * (length / n) + min(k, length % n)`).
pub fn axis_starts(length: u32, n: u32) -> Vec<u32> {
    let n = n.max(1);
    let (q, r) = (length / n, length % n);
    (0..n).map(|k| k * q + k.min(r)).collect()
}

/// The cells of a frame, row-major (the model's batch order): (row, col, left, top, width,
/// height) in full-resolution pixels. Cell (r, c) starts at the `np.array_split` offsets of
/// [`axis_starts`] and is `floor(W / cols) x floor(H / rows)`, as the research code crops it.
pub fn grid_cells(
    full_width: u32,
    full_height: u32,
    rows: u32,
    cols: u32,
) -> Vec<(u32, u32, u32, u32, u32, u32)> {
    let pw = full_width / cols.max(1);
    let ph = full_height / rows.max(1);
    let lefts = axis_starts(full_width, cols);
    let tops = axis_starts(full_height, rows);
    let mut out = Vec::with_capacity(tops.len() * lefts.len());
    for (r, &top) in (0u32..).zip(&tops) {
        for (c, &left) in (0u32..).zip(&lefts) {
            out.push((r, c, left, top, pw, ph));
        }
    }
    out
}

impl Preprocessor {
    /// State for a model input of `cfg.input_width x cfg.input_height`.
    pub fn new(cfg: &InferenceConfig) -> Self {
        let mut lut = [[0.0f32; 256]; 3];
        for (c, table) in lut.iter_mut().enumerate() {
            for (v, slot) in table.iter_mut().enumerate() {
                // the same float32 operations as torchvision ToTensor + Normalize
                *slot = (v as f32 / 255.0 - cfg.mean[c]) / cfg.std[c];
            }
        }
        Self {
            resizer: Resizer::new(),
            cell: Image::new(cfg.input_width, cfg.input_height, PixelType::U8x3),
            lut,
            width: cfg.input_width,
            height: cfg.input_height,
        }
    }

    /// Floats per batch item.
    pub fn item_len(&self) -> usize {
        3 * self.width as usize * self.height as usize
    }

    /// Fills `out` (`batch * 3 * H * W` floats) from the frame.
    pub fn fill(
        &mut self,
        frame: &DecodedFrame,
        cfg: &InferenceConfig,
        out: &mut [f32],
    ) -> Result<(), FrameError> {
        let item = self.item_len();
        let (rows, cols) = match cfg.level {
            Level::Patch => (cfg.grid_rows, cfg.grid_cols),
            Level::Image => (1, 1),
        };
        if out.len() != item * (rows * cols) as usize {
            return Err(FrameError::Unsupported(format!(
                "input buffer holds {} floats, expected {}",
                out.len(),
                item * (rows * cols) as usize
            )));
        }
        if frame.full_width < cols || frame.full_height < rows {
            return Err(FrameError::Unsupported(format!(
                "a {} x {} frame is smaller than the {rows} x {cols} grid",
                frame.full_width, frame.full_height
            )));
        }
        let src = ImageRef::new(frame.width, frame.height, &frame.rgb, PixelType::U8x3)
            .map_err(|e| FrameError::Unsupported(format!("decoded buffer: {e}")))?;
        let cells = grid_cells(frame.full_width, frame.full_height, rows, cols);
        // A JPEG decoded at 1/d scale: reduced pixel i is full pixels [d*i, d*i + d), so a
        // full-resolution coordinate maps to x / d. Not width / full_width: the decoder rounds
        // the reduced size up (5303 px at 1/2 is 2652 px, not 2651.5), and that ratio would
        // shift the cells on the right and bottom by up to half a reduced pixel.
        let (sx, sy) = if frame.scale_denom > 1 {
            let s = 1.0 / f64::from(frame.scale_denom);
            (s, s)
        } else {
            (
                f64::from(frame.width) / f64::from(frame.full_width),
                f64::from(frame.height) / f64::from(frame.full_height),
            )
        };
        let alg = ResizeAlg::Convolution(FilterType::CatmullRom);
        for (n, &(_, _, left, top, w, h)) in cells.iter().enumerate() {
            let result = if frame.scale_denom == 1
                && frame.width == frame.full_width
                && frame.height == frame.full_height
            {
                let view = CroppedImage::new(&src, left, top, w, h)
                    .map_err(|e| FrameError::Unsupported(format!("cell crop: {e}")))?;
                self.resizer
                    .resize(&view, &mut self.cell, &ResizeOptions::new().resize_alg(alg))
            } else {
                // box in reduced-image pixels, and the integer cover the filter may read
                let (l, t) = (f64::from(left) * sx, f64::from(top) * sy);
                // clamp against float rounding at the right/bottom edge
                let bw = (f64::from(w) * sx).min(f64::from(frame.width) - l);
                let bh = (f64::from(h) * sy).min(f64::from(frame.height) - t);
                let il = l.floor() as u32;
                let it = t.floor() as u32;
                let ir = ((l + bw).ceil() as u32).clamp(il + 1, frame.width);
                let ib = ((t + bh).ceil() as u32).clamp(it + 1, frame.height);
                let view = CroppedImage::new(&src, il, it, ir - il, ib - it)
                    .map_err(|e| FrameError::Unsupported(format!("cell crop: {e}")))?;
                let opts = ResizeOptions::new().resize_alg(alg).crop(
                    l - f64::from(il),
                    t - f64::from(it),
                    bw,
                    bh,
                );
                self.resizer.resize(&view, &mut self.cell, &opts)
            };
            result.map_err(|e| FrameError::Unsupported(format!("resize: {e}")))?;
            write_planar(
                self.cell.buffer(),
                &self.lut,
                &mut out[n * item..(n + 1) * item],
            );
        }
        Ok(())
    }
}

/// Interleaved RGB bytes to normalized planar float32 (one batch item).
fn write_planar(rgb: &[u8], lut: &[[f32; 256]; 3], out: &mut [f32]) {
    let plane = out.len() / 3;
    let (r, rest) = out.split_at_mut(plane);
    let (g, b) = rest.split_at_mut(plane);
    for (i, px) in rgb.chunks_exact(3).enumerate() {
        r[i] = lut[0][px[0] as usize];
        g[i] = lut[1][px[1] as usize];
        b[i] = lut[2][px[2] as usize];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_starts_at_array_split_offsets_and_crops_floor_blocks() {
        // sizes that divide evenly: the cells tile the frame
        let cells = grid_cells(5306, 3040, 4, 7);
        assert_eq!(cells.len(), 28);
        assert_eq!(cells[0], (0, 0, 0, 0, 758, 760));
        assert_eq!(cells[27], (3, 6, 6 * 758, 3 * 760, 758, 760));
        assert_eq!(grid_cells(1960, 1960, 4, 7)[8], (1, 1, 280, 490, 280, 490));
        // 1880 = 4 * 269 + 3 * 268: np.array_split chunks start at 0, 269, 538, 807, 1076,
        // 1344, 1612; each cell is 268 wide. 1956 = 4 * 489: rows tile exactly.
        let starts: Vec<u32> = grid_cells(1880, 1956, 4, 7)[..7]
            .iter()
            .map(|c| c.2)
            .collect();
        assert_eq!(starts, [0, 269, 538, 807, 1076, 1344, 1612]);
        assert_eq!(grid_cells(1880, 1956, 4, 7)[7], (1, 0, 0, 489, 268, 489));
        // 1000 x 999 at 4 x 7: 999 = 3 * 250 + 249, 1000 = 6 * 143 + 142
        assert_eq!(axis_starts(999, 4), [0, 250, 500, 750]);
        assert_eq!(axis_starts(1000, 7), [0, 143, 286, 429, 572, 715, 858]);
        assert_eq!(grid_cells(1000, 999, 4, 7)[27], (3, 6, 858, 750, 142, 249));
        // the last cell ends on the last pixel
        for (w, n) in [
            (1880u32, 7u32),
            (7, 7),
            (8, 7),
            (13, 7),
            (999, 4),
            (5305, 7),
        ] {
            let last = *axis_starts(w, n).last().unwrap();
            assert_eq!(last + w / n, w, "{w} / {n}");
        }
    }

    #[test]
    fn planar_normalization() {
        let mut lut = [[0.0f32; 256]; 3];
        for (c, table) in lut.iter_mut().enumerate() {
            for (v, slot) in table.iter_mut().enumerate() {
                *slot = v as f32 + c as f32 * 1000.0;
            }
        }
        let rgb = [1u8, 2, 3, 4, 5, 6];
        let mut out = [0.0f32; 6];
        write_planar(&rgb, &lut, &mut out);
        assert_eq!(out, [1.0, 4.0, 1002.0, 1005.0, 2003.0, 2006.0]);
    }
}
