//! Operator feedback (the paper's Fig. 1): the frame rebuilt from its patches, each tinted
//! by its predicted class, the grid drawn, and the decision and its reason written on it.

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

/// The tint of a class: red for no_deploy, yellow for coral, green for deploy, grey else.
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
    /// Deploy or not (banner colour).
    pub deploy: bool,
    /// The banner text (decision, score, reason).
    pub banner: &'a str,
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
    banner(&mut img, spec.banner, spec.deploy);
    Ok(img)
}

/// The banner's font: DejaVu Sans Bold, bundled (`assets/fonts`, Bitstream Vera licence).
pub const FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans-Bold.ttf");

/// The decision written across the top of the overlay, white on green (deploy) or red, in a
/// size readable on the overlay's width (24 px text on a 960 px overlay); text that does not
/// fit is cut with an ellipsis.
fn banner(img: &mut RgbImage, text: &str, deploy: bool) {
    use ab_glyph::{FontRef, PxScale};
    use imageproc::drawing::{draw_text_mut, text_size};
    let (w, h) = img.dimensions();
    let px = (w as f32 / 40.0).clamp(12.0, 64.0);
    let band = ((px * 1.5) as u32).min(h);
    let bg = if deploy { [20, 110, 40] } else { [140, 20, 20] };
    for y in 0..band {
        for x in 0..w {
            img.put_pixel(x, y, Rgb(bg));
        }
    }
    let Ok(font) = FontRef::try_from_slice(FONT) else {
        return;
    };
    let scale = PxScale::from(px);
    let margin = (px / 4.0) as u32;
    let room = w.saturating_sub(2 * margin);
    let mut shown: String = text.chars().filter(|c| !c.is_control()).collect();
    if text_size(scale, &font, &shown).0 > room {
        while !shown.is_empty() && text_size(scale, &font, &format!("{shown}…")).0 > room {
            shown.pop();
        }
        shown.push('…');
    }
    let y = ((band as f32 - px) / 2.0).max(0.0) as i32;
    draw_text_mut(
        img,
        Rgb([255, 255, 255]),
        margin as i32,
        y,
        scale,
        &font,
        &shown,
    );
}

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

#[cfg(test)]
mod tests {
    use super::*;

    /// White text pixels in the banner's band, by column: what was drawn and how far.
    fn text_columns(img: &RgbImage, band: u32) -> Vec<u32> {
        (0..img.width())
            .filter(|&x| (0..band).any(|y| img.get_pixel(x, y).0.iter().all(|&v| v > 200)))
            .collect()
    }

    #[test]
    fn the_banner_is_readable_on_a_960_px_overlay_and_long_text_is_cut() {
        let mut img = RgbImage::new(960, 540);
        banner(&mut img, "#12 port: DEPLOY 0.71", true);
        // 24 px text in a 36 px band: a green band with white glyphs in it.
        assert_eq!(img.get_pixel(959, 35).0, [20, 110, 40]);
        let cols = text_columns(&img, 36);
        assert!(cols.len() > 150, "{} text columns", cols.len());
        assert!(*cols.last().unwrap() < 480, "short text stays short");
        // Glyphs are taller than the 8 px bitmap font's: rows with white pixels.
        let rows = (0..36)
            .filter(|&y| (0..960).any(|x| img.get_pixel(x, y).0.iter().all(|&v| v > 200)))
            .count();
        assert!(rows >= 16, "{rows} rows of text");
        let mut long = RgbImage::new(960, 540);
        banner(
            &mut long,
            &"no deploy, the reason goes on ".repeat(20),
            false,
        );
        let cols = text_columns(&long, 36);
        assert!(*cols.last().unwrap() < 960 - 4, "cut inside the overlay");
        assert!(*cols.last().unwrap() > 800, "but it uses the width");
    }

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
            deploy: true,
            banner: "DEPLOY",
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
