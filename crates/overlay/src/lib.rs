//! Operator feedback (the paper's Fig. 1): the frame rebuilt from its patches, each tinted
//! by its predicted class, the grid drawn, and a band across the top with the camera's
//! side's decision, what became of that side's drop and the camera's own deploy patches.
//!
//! The words and colours of a drop's fate ([`DropState`]) and the reading of a record side
//! by side ([`sides`]) live here too: the live console, the report and the tracks use them,
//! so every view says the same thing in the same colour.

mod banner;
pub mod sides;
mod state;

pub use banner::{Banner, band_height};
pub use state::{DEPLOY_BG, DropState, NO_DEPLOY_BG, Palette, hex};

use image::{Rgb, RgbImage};

/// Overlay errors.
#[derive(Debug, thiserror::Error)]
pub enum OverlayError {
    /// The pixel buffer does not match its size.
    #[error("overlay: {width}x{height} RGB needs {expected} bytes, got {got}")]
    BadBuffer {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Bytes needed.
        expected: usize,
        /// Bytes given.
        got: usize,
    },
    /// Writing the image failed.
    #[error("overlay {path}: {message}")]
    Write {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
}

/// The tint of a class: red for no_deploy, yellow for coral, green for deploy, grey else
/// (mixed 2 to 3 into the frame's pixels).
pub fn class_colour(name: &str) -> [u8; 3] {
    match name {
        "no_deploy" => [220, 40, 40],
        "coral" => [250, 200, 0],
        "deploy" => [30, 200, 70],
        _ => [150, 150, 150],
    }
}

/// What to draw.
#[derive(Debug, Clone)]
pub struct OverlaySpec<'a> {
    /// The patches' cells, row-major, as `[left, top, width, height]` in pixels of the frame
    /// given to [`render`] (the cells the model saw, e.g. from `rgs_infer::preprocess::grid_cells`).
    pub cells: &'a [[u32; 4]],
    /// Argmax class index of each patch, row-major.
    pub patch_classes: &'a [usize],
    /// Class names.
    pub classes: &'a [String],
    /// The band across the top.
    pub banner: &'a Banner,
}

/// Draws the overlay on a copy of the frame, scaled so that its width is at most `max_width`.
pub fn render(
    rgb: &[u8],
    width: u32,
    height: u32,
    spec: &OverlaySpec<'_>,
    max_width: u32,
) -> Result<RgbImage, OverlayError> {
    let expected = width as usize * height as usize * 3;
    if rgb.len() != expected || width == 0 || height == 0 {
        return Err(OverlayError::BadBuffer {
            width,
            height,
            expected,
            got: rgb.len(),
        });
    }
    let src = RgbImage::from_raw(width, height, rgb.to_vec()).ok_or(OverlayError::BadBuffer {
        width,
        height,
        expected,
        got: rgb.len(),
    })?;
    let mut img = if width > max_width {
        let h = (u64::from(height) * u64::from(max_width) / u64::from(width)).max(1) as u32;
        image::imageops::resize(&src, max_width, h, image::imageops::FilterType::Triangle)
    } else {
        src
    };
    let (w, h) = img.dimensions();
    // Frame pixels to overlay pixels.
    let sx = |x: u32| (u64::from(x) * u64::from(w) / u64::from(width)).min(u64::from(w)) as u32;
    let sy = |y: u32| (u64::from(y) * u64::from(h) / u64::from(height)).min(u64::from(h)) as u32;
    for (k, cell) in spec.cells.iter().enumerate() {
        let class = spec.patch_classes.get(k).copied().unwrap_or(usize::MAX);
        let tint = spec
            .classes
            .get(class)
            .map(|n| class_colour(n))
            .unwrap_or([150, 150, 150]);
        let [left, top, cw, ch] = *cell;
        let (x0, y0) = (sx(left), sy(top));
        let (x1, y1) = (sx(left.saturating_add(cw)), sy(top.saturating_add(ch)));
        for y in y0..y1 {
            for x in x0..x1 {
                let p = img.get_pixel_mut(x, y);
                for (v, t) in p.0.iter_mut().zip(tint) {
                    *v = ((u16::from(*v) * 3 + u16::from(t) * 2) / 5) as u8;
                }
                if x == x0 || y == y0 {
                    *p = Rgb([255, 255, 255]);
                }
            }
        }
    }
    banner::draw(&mut img, spec.banner);
    Ok(img)
}

/// The banner's font: DejaVu Sans Bold, bundled (`assets/fonts`, Bitstream Vera licence).
pub const FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans-Bold.ttf");

/// Writes the overlay as JPEG (quality 85) or PNG, by the path's extension.
pub fn save(img: &RgbImage, path: &std::path::Path) -> Result<(), OverlayError> {
    let err = |message: String| OverlayError::Write {
        path: path.display().to_string(),
        message,
    };
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| err(e.to_string()))?;
    }
    let is_png = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    let file = std::fs::File::create(path).map_err(|e| err(e.to_string()))?;
    let mut w = std::io::BufWriter::new(file);
    if is_png {
        img.write_to(&mut w, image::ImageFormat::Png)
            .map_err(|e| err(e.to_string()))
    } else {
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut w, 85)
            .encode_image(img)
            .map_err(|e| err(e.to_string()))
    }
}

/// Draws the band of an overlay file again (the rest of the image as it is) and saves it in
/// its format.
pub fn redraw_banner(path: &std::path::Path, banner: &Banner) -> Result<(), OverlayError> {
    let mut img = image::open(path)
        .map_err(|e| OverlayError::Write {
            path: path.display().to_string(),
            message: e.to_string(),
        })?
        .to_rgb8();
    banner::draw(&mut img, banner);
    save(&img, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tints_each_cell_by_its_class() {
        let (w, h) = (70u32, 40u32);
        let rgb = vec![128u8; (w * h * 3) as usize];
        let classes = vec![
            "no_deploy".to_string(),
            "coral".to_string(),
            "deploy".to_string(),
        ];
        let pc: Vec<usize> = (0..28).map(|i| i % 3).collect();
        let cells: Vec<[u32; 4]> = (0..28).map(|k| [k % 7 * 10, k / 7 * 10, 10, 10]).collect();
        let spec = OverlaySpec {
            cells: &cells,
            patch_classes: &pc,
            classes: &classes,
            banner: &Banner {
                decision: "DEPLOY".into(),
                short: "DEPLOY".into(),
                deploy: true,
                state: Some(DropState::Dropped),
                detail: String::new(),
            },
        };
        let img = render(&rgb, w, h, &spec, 1000).expect("renders");
        // Cell (3, 6) is patch 27 -> class 0 (no_deploy, red): red dominates there.
        let p = img.get_pixel(6 * 10 + 5, 3 * 10 + 5).0;
        assert!(p[0] > p[1] && p[0] > p[2], "{p:?}");
        // Cell (3, 5) is patch 26 -> class 2 (deploy, green).
        let p = img.get_pixel(5 * 10 + 5, 3 * 10 + 5).0;
        assert!(p[1] > p[0] && p[1] > p[2], "{p:?}");
        assert!(render(&rgb[1..], w, h, &spec, 100).is_err());
    }
}
